#include "lcam_loader.h"

#include <dlfcn.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "errmsg.h"

/* The running binary's folder, or "" when /proc/self/exe cannot be read. */
static void exe_dir(char *out, size_t len)
{
    char path[PATH_MAX];
    ssize_t n = readlink("/proc/self/exe", path, sizeof path - 1);
    out[0] = 0;
    if (n <= 0) return;
    path[n] = 0;
    char *slash = strrchr(path, '/');
    if (!slash) return;
    *slash = 0;
    snprintf(out, len, "%s", path);
}

const ft_lcam_backend *ft_lcam_load(void **handle, char *err, size_t err_len)
{
    char dir[PATH_MAX], tried[3][PATH_MAX + 64];
    const char *env = getenv("FTEDGE_LIBCAMERA_MODULE");
    int n = 0;
    if (env && env[0]) {
        snprintf(tried[n++], sizeof tried[0], "%s", env);
    } else {
        exe_dir(dir, sizeof dir);
        if (dir[0]) {
            snprintf(tried[n++], sizeof tried[0], "%s/%s", dir, FT_LCAM_MODULE);
            snprintf(tried[n++], sizeof tried[0], "%s/../lib/ftedge/%s", dir, FT_LCAM_MODULE);
        }
        snprintf(tried[n++], sizeof tried[0], "%s", FT_LCAM_MODULE);
    }
    char why[512] = "";
    for (int i = 0; i < n; i++) {
        void *h = dlopen(tried[i], RTLD_NOW | RTLD_LOCAL);
        if (!h) {
            const char *e = dlerror();
            /* a module that exists but cannot load (libcamera missing or another version)
             * says more than "not found" */
            if (e && (!strstr(e, tried[i]) || !strstr(e, "No such file"))) snprintf(why, sizeof why, "%s", e);
            continue;
        }
        const ft_lcam_backend *b = (const ft_lcam_backend *)dlsym(h, FT_LCAM_SYMBOL);
        if (!b || b->abi != FT_LCAM_ABI) {
            ft_set_err(err, err_len, "%s is not this runtime's libcamera backend (%s); rebuild it with the runtime "
                       "(make -C runtime libcamera)", tried[i], b ? "another interface version" : "no " FT_LCAM_SYMBOL);
            dlclose(h);
            return NULL;
        }
        *handle = h;
        return b;
    }
    if (!why[0])
        snprintf(why, sizeof why, "not found %s", env && env[0] ? env : "beside the binary, in ../lib/ftedge or on the library path");
    ft_set_err(err, err_len, "libcamera sources need the backend module %s, which did not load (%s); "
               "install libcamera 0.3 or newer and build the module against it (make -C runtime libcamera), "
               "or use a /dev/videoN source", FT_LCAM_MODULE, why);
    return NULL;
}

void ft_lcam_unload(void *handle)
{
    if (handle) dlclose(handle);
}
