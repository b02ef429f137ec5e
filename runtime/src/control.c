#include "control.h"

#include "box.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include "clock.h"

#define LINE_MAX_BYTES 256
#define DEFAULT_IDLE_MS 60000u

typedef struct {
    int fd;                   /* -1: slot free */
    char line[LINE_MAX_BYTES];
    size_t used;
    bool overlong;            /* discarding the rest of a too-long line */
    uint64_t last_ns;         /* last byte received (idle timeout) */
} client_t;

struct ft_control {
    int listen_fd;            /* UNIX socket, -1 for stdin */
    bool eof;                 /* stdin closed */
    uint64_t idle_ns;
    int current;              /* client the last command came from, -1 if none */
    int next;                 /* round-robin start, so one busy client cannot starve others */
    char path[sizeof(((struct sockaddr_un *)0)->sun_path)];
    client_t clients[FT_CONTROL_MAX_CLIENTS];
};

static const char USAGE[] = "use init X Y W H (or X,Y,W,H), reset, atm on|off|auto or quit";

int ft_control_parse(const char *line, ft_command *cmd, char *err, size_t err_len)
{
    char word[16], extra[2];
    memset(cmd, 0, sizeof *cmd);
    if (sscanf(line, "%15s", word) != 1) {
        snprintf(err, err_len, "empty command; %s", USAGE);
        return -1;
    }
    if (strcmp(word, "init") == 0) {
        double *b = cmd->box;
        const char *rest = strstr(line, word) + strlen(word);  /* the box, in the syntax of --init */
        bool sane = ft_parse_box(rest, b);
        /* nan/inf or astronomic sizes would reach the crop (a failure, or a huge allocation) */
        for (int i = 0; sane && i < 4; i++) sane = isfinite(b[i]) && fabs(b[i]) <= FT_CONTROL_MAX_COORD;
        if (!sane || !(b[2] > 0 && b[3] > 0)) {
            memset(cmd, 0, sizeof *cmd);
            snprintf(err, err_len, "init takes X Y W H (or X,Y,W,H) in pixels: finite numbers, W, H > 0, all within %g",
                     FT_CONTROL_MAX_COORD);
            return -1;
        }
        cmd->kind = FT_CMD_INIT;
        return 0;
    }
    if (strcmp(word, "atm") == 0) {
        char mode[8];
        if (sscanf(line, "%*s %7s %1s", mode, extra) != 1) mode[0] = '\0';
        if (strcmp(mode, "on") == 0) cmd->atm = FT_ATM_ON;
        else if (strcmp(mode, "off") == 0) cmd->atm = FT_ATM_OFF;
        else if (strcmp(mode, "auto") == 0) cmd->atm = FT_ATM_AUTO;
        else {
            snprintf(err, err_len, "atm takes on, off or auto");
            return -1;
        }
        cmd->kind = FT_CMD_ATM;
        return 0;
    }
    bool single = sscanf(line, "%*s %1s", extra) != 1;
    if (strcmp(word, "reset") == 0 && single) cmd->kind = FT_CMD_RESET;
    else if (strcmp(word, "quit") == 0 && single) cmd->kind = FT_CMD_QUIT;
    else {
        /* %.15s: word holds at most 15 characters anyway; keeps the reply one short line */
        snprintf(err, err_len, "unknown command '%.15s'; %s", word, USAGE);
        return -1;
    }
    return 0;
}

static ft_control *control_new(uint64_t idle_ms)
{
    ft_control *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->listen_fd = -1;
    c->current = -1;
    c->idle_ns = idle_ms * 1000000u;
    for (int i = 0; i < FT_CONTROL_MAX_CLIENTS; i++) c->clients[i].fd = -1;
    return c;
}

ft_control *ft_control_open_idle(const char *spec, uint64_t idle_ms, char *err, size_t err_len)
{
    if (strcmp(spec, "none") == 0) return NULL;
    ft_control *c = control_new(idle_ms);
    if (!c) {
        snprintf(err, err_len, "out of memory");
        return NULL;
    }
    if (strcmp(spec, "stdin") == 0) {
        c->clients[0].fd = STDIN_FILENO;
        return c;
    }
    if (strncmp(spec, "unix:", 5) != 0 || strlen(spec + 5) == 0 || strlen(spec + 5) >= sizeof c->path) {
        snprintf(err, err_len, "control '%s': use stdin, none or unix:/path/to.sock (path under %zu bytes)",
                 spec, sizeof c->path);
        free(c);
        return NULL;
    }
    strcpy(c->path, spec + 5);
    struct stat st;
    /* A socket left by a previous run that died is stale; anything else there is not ours. */
    if (lstat(c->path, &st) == 0) {
        if (!S_ISSOCK(st.st_mode)) {
            snprintf(err, err_len, "control socket %s: a file that is not a socket is in the way", c->path);
            free(c);
            return NULL;
        }
        unlink(c->path);
    }
    struct sockaddr_un addr = {.sun_family = AF_UNIX};
    strcpy(addr.sun_path, c->path);
    c->listen_fd = socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    /* The mode is set before listen(): until then a connect is refused, so there is no
     * moment in which the umask's mode would let others in. Owner and group only. */
    bool bound = c->listen_fd >= 0 && bind(c->listen_fd, (struct sockaddr *)&addr, sizeof addr) == 0;
    if (!bound || chmod(c->path, 0660) != 0 || listen(c->listen_fd, FT_CONTROL_MAX_CLIENTS) != 0) {
        snprintf(err, err_len, "control socket %s: %s; check that the folder exists and is writable",
                 c->path, strerror(errno));
        if (bound) unlink(c->path);
        if (c->listen_fd >= 0) close(c->listen_fd);
        free(c);
        return NULL;
    }
    return c;
}

ft_control *ft_control_open(const char *spec, char *err, size_t err_len)
{
    return ft_control_open_idle(spec, DEFAULT_IDLE_MS, err, err_len);
}

static void send_line(ft_control *c, int fd, const char *msg)
{
    char buf[LINE_MAX_BYTES + 16];
    int n = snprintf(buf, sizeof buf, "%s\n", msg);
    if (n < 0) return;
    if ((size_t)n >= sizeof buf) {
        n = (int)sizeof buf - 1;
        buf[n - 1] = '\n';
    }
    if (c->listen_fd < 0) {
        fputs(buf, stderr);
        return;
    }
    /* MSG_NOSIGNAL: a client that went away must not kill the runtime with SIGPIPE;
     * MSG_DONTWAIT: one that does not read its replies loses them, the loop never waits */
    if (send(fd, buf, (size_t)n, MSG_NOSIGNAL | MSG_DONTWAIT) < 0) { /* client gone or not reading */ }
}

void ft_control_reply(ft_control *c, const char *msg)
{
    if (!c || c->current < 0 || c->clients[c->current].fd < 0) return;
    send_line(c, c->clients[c->current].fd, msg);
}

static void drop_client(ft_control *c, int i)
{
    client_t *cl = &c->clients[i];
    if (c->listen_fd >= 0 && cl->fd >= 0) close(cl->fd);
    cl->fd = -1;
    cl->used = 0;
    cl->overlong = false;
    if (c->current == i) c->current = -1;
}

int ft_control_clients(const ft_control *c)
{
    int n = 0;
    for (int i = 0; c && i < FT_CONTROL_MAX_CLIENTS; i++) n += c->clients[i].fd >= 0;
    return n;
}

/* Takes one complete line out of the client's buffer; true if there was one. */
static bool take_line(client_t *cl, char *out)
{
    char *nl = memchr(cl->line, '\n', cl->used);
    if (!nl) return false;
    size_t len = (size_t)(nl - cl->line);
    memcpy(out, cl->line, len);
    out[len] = '\0';
    memmove(cl->line, nl + 1, cl->used - len - 1);
    cl->used -= len + 1;
    return true;
}

static void accept_clients(ft_control *c, uint64_t now)
{
    for (;;) {
        int fd = accept4(c->listen_fd, NULL, NULL, SOCK_NONBLOCK | SOCK_CLOEXEC);
        if (fd < 0) return;
        int slot = -1;
        for (int i = 0; i < FT_CONTROL_MAX_CLIENTS && slot < 0; i++)
            if (c->clients[i].fd < 0) slot = i;
        if (slot < 0) {
            char msg[96];
            snprintf(msg, sizeof msg, "error: %d control clients are connected already; try again later",
                     FT_CONTROL_MAX_CLIENTS);
            send_line(c, fd, msg);
            close(fd);
            continue;
        }
        c->clients[slot] = (client_t){.fd = fd, .last_ns = now};
    }
}

/* One client: its next complete line as a command (1), or 0 when it has none. *budget counts
 * the lines handled in this poll; at most one read per call. */
static int poll_client(ft_control *c, int i, ft_command *cmd, int *budget, uint64_t now)
{
    client_t *cl = &c->clients[i];
    char line[LINE_MAX_BYTES], err[LINE_MAX_BYTES], msg[LINE_MAX_BYTES + 8];
    bool did_read = false;
    while (*budget > 0) {
        if (take_line(cl, line)) {
            (*budget)--;
            bool skip = cl->overlong;
            cl->overlong = false;
            if (skip) continue;
            char *cr = strchr(line, '\r');
            if (cr) *cr = '\0';
            c->current = i;
            if (ft_control_parse(line, cmd, err, sizeof err) != 0) {
                snprintf(msg, sizeof msg, "error: %s", err);
                ft_control_reply(c, msg);
                continue;
            }
            if (cmd->kind == FT_CMD_QUIT && c->listen_fd >= 0) {
                ft_control_reply(c, "error: quit is accepted on stdin only; stop the service with its manager "
                                    "(systemctl stop)");
                continue;
            }
            return 1;
        }
        if (cl->used == sizeof cl->line) { /* no newline in a full buffer: drop the line */
            cl->used = 0;
            cl->overlong = true;
            c->current = i;
            ft_control_reply(c, "error: line too long");
        }
        if (did_read || (c->listen_fd < 0 && c->eof)) break;
        did_read = true;
        struct pollfd p = {.fd = cl->fd, .events = POLLIN};
        if (poll(&p, 1, 0) <= 0) break;
        ssize_t n = read(cl->fd, cl->line + cl->used, sizeof cl->line - cl->used);
        if (n > 0) {
            cl->used += (size_t)n;
            cl->last_ns = now;
            continue;
        }
        if (n < 0 && (errno == EAGAIN || errno == EINTR)) break;
        /* end of input (or a reset connection): stdin stays closed, a socket slot is freed */
        if (c->listen_fd >= 0) drop_client(c, i);
        else c->eof = true;
        return 0;
    }
    if (c->listen_fd >= 0 && c->idle_ns && now - cl->last_ns > c->idle_ns) {
        c->current = i;
        snprintf(msg, sizeof msg, "error: idle for %llu s; disconnecting",
                 (unsigned long long)(c->idle_ns / 1000000000u));
        ft_control_reply(c, msg);
        drop_client(c, i);
    }
    return 0;
}

int ft_control_poll(ft_control *c, ft_command *cmd)
{
    if (!c) return 0;
    uint64_t now = ft_now_ns();
    if (c->listen_fd >= 0) accept_clients(c, now);
    int budget = FT_CONTROL_LINES_PER_POLL;
    for (int k = 0; k < FT_CONTROL_MAX_CLIENTS && budget > 0; k++) {
        int i = (c->next + k) % FT_CONTROL_MAX_CLIENTS;
        if (c->clients[i].fd < 0) continue;
        if (poll_client(c, i, cmd, &budget, now)) {
            c->next = (i + 1) % FT_CONTROL_MAX_CLIENTS;
            return 1;
        }
    }
    return 0;
}

void ft_control_close(ft_control *c)
{
    if (!c) return;
    if (c->listen_fd >= 0) {
        for (int i = 0; i < FT_CONTROL_MAX_CLIENTS; i++) drop_client(c, i);
        close(c->listen_fd);
        unlink(c->path);
    }
    free(c);
}
