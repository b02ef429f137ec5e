/* proposals_tool: exposes proposals.c and blob.c to the Python tests (tests/test_runtime_redetect.py).
 *
 *   proposals_tool propose W H IN.raw COUNT WINDOW MIN_CONTRAST [NX NY RADIUS]
 *       8-bit W x H frame: one line per proposal "x y score contrast hot" (score %.17g)
 *   proposals_tool autoinit W H IN.raw WINDOW MIN_CONTRAST
 *       the auto-init box "x y w h" (%.17g), or "none"
 *   proposals_tool bench W H IN.raw REPEATS WINDOW
 *       one detector reused over REPEATS passes: "first_ms median_ms min_ms" (the first pass
 *       allocates the buffers)
 * Exit 2 on a usage or input error. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "blob.h"
#include "clock.h"
#include "proposals.h"

static uint8_t *read_raw(const char *path, size_t size)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "proposals_tool: %s: %s\n", path, strerror(errno));
        return NULL;
    }
    uint8_t *data = malloc(size ? size : 1);
    size_t got = data ? fread(data, 1, size, f) : 0;
    fclose(f);
    if (!data || got != size) {
        fprintf(stderr, "proposals_tool: %s: expected %zu bytes\n", path, size);
        free(data);
        return NULL;
    }
    return data;
}

static int compare_doubles(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    if (argc < 7) {
        fprintf(stderr, "usage: proposals_tool propose|autoinit|bench W H IN.raw ...\n");
        return 2;
    }
    const char *cmd = argv[1];
    int w = atoi(argv[2]), h = atoi(argv[3]);
    if (w < 1 || h < 1) {
        fprintf(stderr, "proposals_tool: bad size %dx%d\n", w, h);
        return 2;
    }
    uint8_t *grey = read_raw(argv[4], (size_t)w * (size_t)h);
    ft_proposals *det = ft_proposals_new();
    int status = 2;
    if (!grey || !det) goto out;
    if (strcmp(cmd, "propose") == 0 && (argc == 8 || argc == 11)) {
        int count = atoi(argv[5]);
        double near[2], radius = 0.0;
        if (argc == 11) {
            near[0] = strtod(argv[8], NULL);
            near[1] = strtod(argv[9], NULL);
            radius = strtod(argv[10], NULL);
        }
        ft_proposal *found = malloc((size_t)(count > 0 ? count : 1) * sizeof *found);
        int n = found ? ft_proposals_find(det, grey, w, h, atoi(argv[6]), atoi(argv[7]), argc == 11 ? near : NULL,
                                          radius, count, found)
                      : -1;
        for (int i = 0; i < n; i++)
            printf("%d %d %.17g %d %d\n", found[i].x, found[i].y, found[i].score, found[i].contrast, found[i].hot);
        free(found);
        if (n < 0) fprintf(stderr, "proposals_tool: ft_proposals_find failed (%d)\n", n);
        status = n < 0 ? 2 : 0;
    } else if (strcmp(cmd, "autoinit") == 0 && argc == 7) {
        double box[4];
        int rc = ft_blob_find(det, grey, w, h, atoi(argv[5]), atoi(argv[6]), box);
        if (rc == 0) printf("%.17g %.17g %.17g %.17g\n", box[0], box[1], box[2], box[3]);
        else if (rc == -1) printf("none\n");
        status = rc == -2 ? 2 : 0;
    } else if (strcmp(cmd, "bench") == 0 && argc == 7) {
        int repeats = atoi(argv[5]), window = atoi(argv[6]);
        double *ms = malloc((size_t)(repeats > 0 ? repeats : 1) * sizeof *ms);
        ft_proposal found[8];
        status = ms && repeats > 0 ? 0 : 2;
        for (int i = 0; i < repeats && status == 0; i++) {
            uint64_t t0 = ft_now_ns();
            if (ft_proposals_find(det, grey, w, h, window, 8, NULL, 0.0, 8, found) < 0) status = 2;
            ms[i] = ft_ms_between(t0, ft_now_ns());
        }
        if (status == 0) {
            double first = ms[0];
            qsort(ms, (size_t)repeats, sizeof *ms, compare_doubles);
            printf("%.3f %.3f %.3f\n", first, ms[repeats / 2], ms[0]);
        }
        free(ms);
    } else {
        fprintf(stderr, "proposals_tool: unknown command or wrong arguments: %s\n", cmd);
    }
out:
    ft_proposals_free(det);
    free(grey);
    return status;
}
