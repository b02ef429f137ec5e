#include "http.h"

#include <stdio.h>
#include <string.h>

#if FT_HAVE_HTTP
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <json-c/json.h>
#include <microhttpd.h>

#include "agc.h"
#include "clock.h"
#include "http_addr.h"
#include "jpeg.h"
#include "web_assets.h"

enum {
    HISTORY = 300,              /* frames in the page's latency/presence plot */
    QUEUE = 8,                  /* commands waiting for the loop */
    BODY_MAX = 256,             /* a command line (the control channel's limit) */
    TOKEN_MIN = 16,
    TOKEN_MAX = 128,
    TIMEOUT_S = 10,             /* an idle or stalled connection is closed after this */
};
#define VIEWER_IDLE_NS 3000000000ull /* no frame request for this long: no frames copied */

typedef struct {
    uint32_t sequence;
    uint64_t t_ns;
    float ms, presence;
    char state;                 /* first letter of the state */
} history_t;

typedef struct {
    ft_view_track t;
    char state[8];              /* t.state points here in copies */
} track_copy;

typedef struct {
    ft_command cmd;
    uint64_t id;
    char text[BODY_MAX];
} queued_t;

struct ft_http {
    struct MHD_Daemon *daemon;
    char url[80];     /* http://[IPv6]:port/ */
    char token[TOKEN_MAX + 1];
    size_t token_len;
    uint64_t min_gap_ns;
    double agc_smoothing;

    /* the mailbox: written by the loop (try-lock), read by the HTTP thread */
    pthread_mutex_t lock;
    uint8_t *pixels;
    size_t pixels_cap;
    int width, height, bits;
    uint64_t frame_id;          /* copies made; 0: none yet */
    track_copy frame_track;     /* the copied frame's track */
    track_copy latest;          /* the last handled frame's, for /status */
    bool have_latest;
    history_t history[HISTORY];
    size_t history_count, history_next;
    uint64_t last_copy_ns;
    _Atomic uint64_t viewer_ns; /* the last frame request (0: never) */

    /* commands: pushed by the HTTP thread, taken by the loop */
    pthread_mutex_t cmd_lock;
    queued_t queue[QUEUE];
    size_t queue_head, queue_count;
    uint64_t next_id;
    queued_t current;           /* loop side: the one being handled */
    struct {
        uint64_t id;
        char text[BODY_MAX], reply[200];
    } last;                     /* under cmd_lock */

    /* the HTTP thread's own */
    uint8_t *raw, *grey;
    size_t raw_cap, grey_cap;
    ft_agc agc;
    uint32_t agc_sequence;
    ft_jpeg *jpeg;
    uint64_t jpeg_id;
    const uint8_t *jpeg_data;
    size_t jpeg_size;
    char jpeg_track[1536];      /* X-Ftedge-Frame: the encoded frame's track as JSON (16 candidates fit) */
    history_t history_copy[HISTORY];
};

typedef struct {
    bool is_post;
    size_t used;
    bool too_long;
    char body[BODY_MAX];
} request_t;

/* ------------------------------------------------------------------------------------------ */
/* The loop's side                                                                            */

static void copy_track(track_copy *dst, const ft_view_track *src)
{
    dst->t = *src;
    snprintf(dst->state, sizeof dst->state, "%s", src->state ? src->state : "wait");
    dst->t.state = dst->state;
}

void ft_http_offer(ft_http *h, const ft_frame *f, const ft_view_track *t, uint64_t now)
{
    if (!h) return;
    if (pthread_mutex_trylock(&h->lock) != 0) return; /* the server is reading: skip this frame */
    copy_track(&h->latest, t);
    h->have_latest = true;
    h->history[h->history_next] = (history_t){.sequence = t->sequence, .t_ns = now, .ms = (float)t->total_ms,
                                              .presence = (float)t->presence, .state = t->state ? t->state[0] : 'w'};
    h->history_next = (h->history_next + 1) % HISTORY;
    if (h->history_count < HISTORY) h->history_count++;
    uint64_t viewer = atomic_load(&h->viewer_ns);
    if (f && viewer && now - viewer < VIEWER_IDLE_NS && now - h->last_copy_ns >= h->min_gap_ns) {
        size_t bpp = f->bits > 8 ? 2 : 1, row = (size_t)f->width * bpp, need = row * (size_t)f->height;
        if (need > h->pixels_cap) {
            uint8_t *p = realloc(h->pixels, need); /* once, at the first view frame of a size */
            if (p) {
                h->pixels = p;
                h->pixels_cap = need;
            }
        }
        if (need <= h->pixels_cap) {
            for (int y = 0; y < f->height; y++) memcpy(h->pixels + (size_t)y * row, f->data + (size_t)y * f->stride, row);
            h->width = f->width;
            h->height = f->height;
            h->bits = f->bits;
            h->frame_track = h->latest;
            h->frame_track.t.state = h->frame_track.state;
            h->frame_id++;
            h->last_copy_ns = now;
        }
    }
    pthread_mutex_unlock(&h->lock);
}

int ft_http_take_command(ft_http *h, ft_command *cmd)
{
    if (!h || pthread_mutex_trylock(&h->cmd_lock) != 0) return 0;
    int got = 0;
    if (h->queue_count) {
        h->current = h->queue[h->queue_head];
        h->queue_head = (h->queue_head + 1) % QUEUE;
        h->queue_count--;
        *cmd = h->current.cmd;
        got = 1;
    }
    pthread_mutex_unlock(&h->cmd_lock);
    return got;
}

void ft_http_command_done(ft_http *h, const char *reply)
{
    if (!h) return;
    pthread_mutex_lock(&h->cmd_lock); /* held by the server for a copy only */
    h->last.id = h->current.id;
    snprintf(h->last.text, sizeof h->last.text, "%s", h->current.text);
    snprintf(h->last.reply, sizeof h->last.reply, "%s", reply);
    pthread_mutex_unlock(&h->cmd_lock);
}

/* ------------------------------------------------------------------------------------------ */
/* Responses                                                                                  */

static enum MHD_Result respond(struct MHD_Connection *c, unsigned status, const char *type, const void *data,
                               size_t len, const char *name, const char *value)
{
    struct MHD_Response *r = MHD_create_response_from_buffer(len, (void *)data, MHD_RESPMEM_MUST_COPY);
    if (!r) return MHD_NO;
    MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, type);
    MHD_add_response_header(r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-store");
    MHD_add_response_header(r, "X-Content-Type-Options", "nosniff");
    MHD_add_response_header(r, "Referrer-Policy", "no-referrer"); /* the token may be in the URL */
    if (name) MHD_add_response_header(r, name, value);
    enum MHD_Result ok = MHD_queue_response(c, status, r);
    MHD_destroy_response(r);
    return ok;
}

static enum MHD_Result respond_text(struct MHD_Connection *c, unsigned status, const char *msg)
{
    char line[320];
    int n = snprintf(line, sizeof line, "%s\n", msg);
    return respond(c, status, "text/plain; charset=utf-8", line, n > 0 ? (size_t)n : 0, NULL, NULL);
}

static enum MHD_Result respond_json(struct MHD_Connection *c, unsigned status, json_object *o)
{
    size_t len = 0;
    const char *s = json_object_to_json_string_length(o, JSON_C_TO_STRING_PLAIN, &len);
    enum MHD_Result ok = s ? respond(c, status, "application/json", s, len, NULL, NULL) : MHD_NO;
    json_object_put(o);
    return ok;
}

/* A number with 6 significant digits (json-c would print 17), null when not finite. */
static json_object *num(double v)
{
    char text[32];
    if (!isfinite(v)) return NULL;
    snprintf(text, sizeof text, "%.6g", v);
    return json_object_new_double_s(v, text);
}

static void add_num(json_object *o, const char *key, double v) { json_object_object_add(o, key, num(v)); }

static json_object *box_json(const double b[4])
{
    json_object *a = json_object_new_array_ext(4);
    for (int i = 0; i < 4; i++) json_object_array_add(a, num(b[i]));
    return a;
}

static json_object *track_json(const ft_view_track *t)
{
    json_object *o = json_object_new_object();
    json_object_object_add(o, "seq", json_object_new_int64(t->sequence));
    json_object_object_add(o, "index", json_object_new_int64((int64_t)t->index));
    json_object_object_add(o, "state", json_object_new_string(t->state));
    json_object_object_add(o, "box", t->has_box ? box_json(t->box) : NULL);
    json_object_object_add(o, "region", t->has_region ? box_json(t->region) : NULL);
    add_num(o, "presence", t->presence);
    add_num(o, "peak", t->peak);
    add_num(o, "factor", t->factor);
    json_object_object_add(o, "atm", json_object_new_boolean(t->atm_used));
    json_object_object_add(o, "atm_mode", json_object_new_string(ft_atm_mode_name(t->atm_mode)));
    json_object *rd = json_object_new_object(), *list = json_object_new_array_ext(t->n_candidates);
    json_object_object_add(rd, "state", json_object_new_string(t->redetect[0] ? t->redetect : "off"));
    json_object_object_add(rd, "verified", json_object_new_int(t->verified));
    json_object_object_add(rd, "accepted", json_object_new_boolean(t->reacquired));
    for (int i = 0; i < t->n_candidates && i < FT_VIEW_CANDIDATES; i++) {
        json_object *c = json_object_new_array_ext(3);
        json_object_array_add(c, num(t->candidates[i].centre[0]));
        json_object_array_add(c, num(t->candidates[i].centre[1]));
        json_object_array_add(c, json_object_new_boolean(t->candidates[i].passed));
        json_object_array_add(list, c);
    }
    json_object_object_add(rd, "candidates", list);
    json_object_object_add(o, "redetect", rd);
    return o;
}

static int cmp_float(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

/* ------------------------------------------------------------------------------------------ */
/* Endpoints                                                                                  */

static enum MHD_Result serve_frame(ft_http *h, struct MHD_Connection *c)
{
    atomic_store(&h->viewer_ns, ft_now_ns());
    char err[256] = "";
    bool fresh = false;
    pthread_mutex_lock(&h->lock); /* the loop only try-locks: it never waits for this */
    if (h->frame_id != h->jpeg_id) {
        size_t need = h->pixels_cap;
        if (need > h->raw_cap) {
            uint8_t *p = realloc(h->raw, need);
            if (p) {
                h->raw = p;
                h->raw_cap = need;
            }
        }
        if (need <= h->raw_cap) {
            memcpy(h->raw, h->pixels, need);
            fresh = true;
        }
    }
    int width = h->width, height = h->height, bits = h->bits;
    uint64_t id = h->frame_id;
    track_copy track = h->frame_track;
    track.t.state = track.state;
    pthread_mutex_unlock(&h->lock);

    if (fresh) {
        size_t pixels = (size_t)width * (size_t)height;
        if (pixels > h->grey_cap) {
            uint8_t *p = realloc(h->grey, pixels);
            if (!p) return respond_text(c, MHD_HTTP_SERVICE_UNAVAILABLE, "out of memory for the view frame");
            h->grey = p;
            h->grey_cap = pixels;
        }
        ft_frame frame = {.width = width, .height = height, .bits = bits, .data = h->raw,
                          .stride = (size_t)width * (bits > 8 ? 2 : 1)};
        /* The view sees every n-th frame: its AGC smooths with smoothing^n per view frame,
         * so its limits follow the scene at the tracker's pace. */
        uint32_t gap = track.t.sequence > h->agc_sequence ? track.t.sequence - h->agc_sequence : 1;
        h->agc.config.smoothing = pow(h->agc_smoothing, gap < 1000 ? gap : 1000);
        h->agc_sequence = track.t.sequence;
        ft_agc_apply(&h->agc, &frame, h->grey);
        if (ft_jpeg_encode(h->jpeg, h->grey, width, height, &h->jpeg_data, &h->jpeg_size, err, sizeof err))
            return respond_text(c, MHD_HTTP_INTERNAL_SERVER_ERROR, err);
        json_object *o = track_json(&track.t);
        json_object_object_add(o, "width", json_object_new_int(width));
        json_object_object_add(o, "height", json_object_new_int(height));
        snprintf(h->jpeg_track, sizeof h->jpeg_track, "%s", json_object_to_json_string_ext(o, JSON_C_TO_STRING_PLAIN));
        json_object_put(o);
        h->jpeg_id = id;
    }
    if (!h->jpeg_id) {
        static const char msg[] = "no frame yet; retry\n";
        return respond(c, MHD_HTTP_SERVICE_UNAVAILABLE, "text/plain; charset=utf-8", msg, sizeof msg - 1,
                       MHD_HTTP_HEADER_RETRY_AFTER, "1");
    }
    return respond(c, MHD_HTTP_OK, "image/jpeg", h->jpeg_data, h->jpeg_size, "X-Ftedge-Frame", h->jpeg_track);
}

static enum MHD_Result serve_status(ft_http *h, struct MHD_Connection *c)
{
    history_t *hist = h->history_copy;
    pthread_mutex_lock(&h->lock);
    track_copy latest = h->latest;
    latest.t.state = latest.state;
    bool have = h->have_latest;
    size_t n = h->history_count, first = (h->history_next + HISTORY - n) % HISTORY;
    for (size_t i = 0; i < n; i++) hist[i] = h->history[(first + i) % HISTORY];
    int width = h->width, height = h->height;
    pthread_mutex_unlock(&h->lock);

    json_object *o = json_object_new_object();
    json_object_object_add(o, "frame", have ? track_json(&latest.t) : NULL);
    json_object_object_add(o, "width", width ? json_object_new_int(width) : NULL);
    json_object_object_add(o, "height", height ? json_object_new_int(height) : NULL);
    add_num(o, "view_fps", 1e9 / (double)(h->min_gap_ns ? h->min_gap_ns : 1));
    double fps = n > 1 && hist[n - 1].t_ns > hist[0].t_ns ? (double)(n - 1) * 1e9 / (double)(hist[n - 1].t_ns - hist[0].t_ns) : 0.0;
    add_num(o, "fps", fps);
    float sorted[HISTORY];
    size_t m = 0;
    for (size_t i = 0; i < n; i++)
        if (hist[i].state == 't' || hist[i].state == 'l') sorted[m++] = hist[i].ms;
    qsort(sorted, m, sizeof sorted[0], cmp_float);
    add_num(o, "p50_ms", m ? sorted[(m - 1) / 2] : NAN);
    add_num(o, "p95_ms", m ? sorted[(size_t)((double)(m - 1) * 0.95)] : NAN);
    if (have) {
        add_num(o, "budget_ms", latest.t.budget_ms);
        json_object_object_add(o, "dropped", json_object_new_int64((int64_t)latest.t.dropped));
        add_num(o, "atm_duty", latest.t.budget_frames ? (double)latest.t.atm_frames / (double)latest.t.budget_frames : NAN);
    }
    json_object *seqs = json_object_new_array_ext((int)n), *ms = json_object_new_array_ext((int)n),
                *presence = json_object_new_array_ext((int)n), *states = json_object_new_array_ext((int)n);
    for (size_t i = 0; i < n; i++) {
        bool tracked = hist[i].state == 't' || hist[i].state == 'l';
        json_object_array_add(seqs, json_object_new_int64(hist[i].sequence));
        json_object_array_add(ms, num(hist[i].ms));
        json_object_array_add(presence, tracked ? num(hist[i].presence) : NULL);
        char s[2] = {hist[i].state, '\0'};
        json_object_array_add(states, json_object_new_string(s));
    }
    json_object *history = json_object_new_object();
    json_object_object_add(history, "seq", seqs);
    json_object_object_add(history, "ms", ms);
    json_object_object_add(history, "presence", presence);
    json_object_object_add(history, "state", states);
    json_object_object_add(o, "history", history);
    pthread_mutex_lock(&h->cmd_lock);
    if (h->last.id) {
        json_object *last = json_object_new_object();
        json_object_object_add(last, "id", json_object_new_int64((int64_t)h->last.id));
        json_object_object_add(last, "command", json_object_new_string(h->last.text));
        json_object_object_add(last, "reply", json_object_new_string(h->last.reply));
        json_object_object_add(o, "last_command", last);
    }
    pthread_mutex_unlock(&h->cmd_lock);
    return respond_json(c, MHD_HTTP_OK, o);
}

static enum MHD_Result serve_command(ft_http *h, struct MHD_Connection *c, request_t *req)
{
    if (req->too_long) return respond_text(c, MHD_HTTP_CONTENT_TOO_LARGE, "error: a command is one short line");
    req->body[req->used] = '\0';
    size_t len = req->used;
    while (len && (req->body[len - 1] == '\n' || req->body[len - 1] == '\r' || req->body[len - 1] == ' ')) len--;
    req->body[len] = '\0';
    if (memchr(req->body, '\0', len) || strpbrk(req->body, "\r\n"))
        return respond_text(c, MHD_HTTP_BAD_REQUEST, "error: one command per request");
    ft_command cmd;
    char err[200], msg[220];
    if (ft_control_parse(req->body, &cmd, err, sizeof err) != 0) {
        snprintf(msg, sizeof msg, "error: %s", err);
        return respond_text(c, MHD_HTTP_BAD_REQUEST, msg);
    }
    if (cmd.kind == FT_CMD_QUIT)
        return respond_text(c, MHD_HTTP_FORBIDDEN, "error: quit is not accepted from the web view; stop the "
                                                   "service with its manager (systemctl stop)");
    pthread_mutex_lock(&h->cmd_lock);
    uint64_t id = 0;
    if (h->queue_count < QUEUE) {
        queued_t *q = &h->queue[(h->queue_head + h->queue_count) % QUEUE];
        q->cmd = cmd;
        q->id = id = ++h->next_id;
        snprintf(q->text, sizeof q->text, "%s", req->body);
        h->queue_count++;
    }
    pthread_mutex_unlock(&h->cmd_lock);
    if (!id) return respond_text(c, MHD_HTTP_SERVICE_UNAVAILABLE, "error: commands are waiting already; retry");
    json_object *o = json_object_new_object();
    json_object_object_add(o, "queued", json_object_new_int64((int64_t)id));
    return respond_json(c, MHD_HTTP_ACCEPTED, o);
}

/* 0 when the request may go on; else the response was queued (401/403). */
static int check_token(ft_http *h, struct MHD_Connection *c, enum MHD_Result *ret)
{
    if (!h->token_len) return 0;
    const char *auth = MHD_lookup_connection_value(c, MHD_HEADER_KIND, MHD_HTTP_HEADER_AUTHORIZATION);
    const char *given = auth && strncmp(auth, "Bearer ", 7) == 0 ? auth + 7
                                                                 : MHD_lookup_connection_value(c, MHD_GET_ARGUMENT_KIND, "token");
    if (!given) {
        static const char msg[] = "error: this view needs its access token (?token=... in the URL)\n";
        struct MHD_Response *r = MHD_create_response_from_buffer(sizeof msg - 1, (void *)msg, MHD_RESPMEM_PERSISTENT);
        if (!r) return *ret = MHD_NO, 1;
        MHD_add_response_header(r, MHD_HTTP_HEADER_WWW_AUTHENTICATE, "Bearer realm=\"ftedge\"");
        MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, "text/plain; charset=utf-8");
        *ret = MHD_queue_response(c, MHD_HTTP_UNAUTHORIZED, r);
        MHD_destroy_response(r);
        return 1;
    }
    /* constant time over the stored token: the answer's timing says nothing of its prefix */
    size_t len = strlen(given);
    unsigned diff = len != h->token_len;
    for (size_t i = 0; i < h->token_len; i++) diff |= (unsigned char)h->token[i] ^ (unsigned char)(i < len ? given[i] : 0);
    if (diff) {
        *ret = respond_text(c, MHD_HTTP_FORBIDDEN, "error: wrong access token");
        return 1;
    }
    return 0;
}

static const char CSP[] = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob:; "
                          "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'";

static enum MHD_Result serve_asset(struct MHD_Connection *c, const char *type, const unsigned char *start,
                                   const unsigned char *end)
{
    return respond(c, MHD_HTTP_OK, type, start, (size_t)(end - start), "Content-Security-Policy", CSP);
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url, const char *method,
                                  const char *version, const char *upload, size_t *upload_size, void **con_cls)
{
    ft_http *h = cls;
    (void)version;
    request_t *req = *con_cls;
    if (!req) { /* first call: headers only */
        req = calloc(1, sizeof *req);
        if (!req) return MHD_NO;
        *con_cls = req;
        req->is_post = strcmp(method, MHD_HTTP_METHOD_POST) == 0;
        bool get = strcmp(method, MHD_HTTP_METHOD_GET) == 0 || strcmp(method, MHD_HTTP_METHOD_HEAD) == 0;
        if (!get && !req->is_post) {
            static const char msg[] = "error: the view answers GET, HEAD and POST\n";
            struct MHD_Response *r = MHD_create_response_from_buffer(sizeof msg - 1, (void *)msg, MHD_RESPMEM_PERSISTENT);
            if (!r) return MHD_NO;
            MHD_add_response_header(r, MHD_HTTP_HEADER_ALLOW, "GET, HEAD, POST");
            enum MHD_Result ok = MHD_queue_response(c, MHD_HTTP_METHOD_NOT_ALLOWED, r);
            MHD_destroy_response(r);
            return ok;
        }
        enum MHD_Result ret;
        if (check_token(h, c, &ret)) return ret;
        if (req->is_post && strcmp(url, "/command") != 0)
            return respond_text(c, MHD_HTTP_NOT_FOUND, "error: POST goes to /command");
        /* A custom header: a cross-site form or fetch cannot send it without a preflight,
         * which the view never grants, so another page cannot post commands to it. */
        if (req->is_post && !MHD_lookup_connection_value(c, MHD_HEADER_KIND, "X-Ftedge"))
            return respond_text(c, MHD_HTTP_FORBIDDEN, "error: commands need the X-Ftedge header (the page sends it)");
        if (req->is_post) return MHD_YES; /* the body follows */
        if (strcmp(url, "/") == 0 || strcmp(url, "/index.html") == 0)
            return serve_asset(c, "text/html; charset=utf-8", ft_web_index_html, ft_web_index_html_end);
        if (strcmp(url, "/app.js") == 0)
            return serve_asset(c, "text/javascript; charset=utf-8", ft_web_app_js, ft_web_app_js_end);
        if (strcmp(url, "/app.css") == 0)
            return serve_asset(c, "text/css; charset=utf-8", ft_web_app_css, ft_web_app_css_end);
        if (strcmp(url, "/frame.jpg") == 0) return serve_frame(h, c);
        if (strcmp(url, "/status") == 0) return serve_status(h, c);
        return respond_text(c, MHD_HTTP_NOT_FOUND,
                            "error: not found; the view serves /, /frame.jpg, /status and POST /command");
    }
    if (!req->is_post) return MHD_YES;
    if (*upload_size) {
        size_t room = sizeof req->body - 1 - req->used;
        if (*upload_size > room) req->too_long = true;
        else memcpy(req->body + req->used, upload, *upload_size), req->used += *upload_size;
        *upload_size = 0;
        return MHD_YES;
    }
    return serve_command(h, c, req);
}

static void on_completed(void *cls, struct MHD_Connection *c, void **con_cls, enum MHD_RequestTerminationCode why)
{
    (void)cls;
    (void)c;
    (void)why;
    free(*con_cls);
    *con_cls = NULL;
}

/* ------------------------------------------------------------------------------------------ */
/* Start and stop                                                                             */

static int read_token(ft_http *h, const char *path, char *err, size_t err_len)
{
    int fd = open(path, O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
    struct stat st;
    if (fd < 0 || fstat(fd, &st) != 0) {
        snprintf(err, err_len, "[http] token_file %s: %s; write the access token into it (chmod 600)", path,
                 strerror(errno));
        if (fd >= 0) close(fd);
        return -1;
    }
    char buf[TOKEN_MAX + 2];
    ssize_t n = S_ISREG(st.st_mode) ? read(fd, buf, sizeof buf - 1) : -1;
    close(fd);
    if (!S_ISREG(st.st_mode) || (st.st_mode & 0007)) {
        snprintf(err, err_len, "[http] token_file %s: %s; use a regular file only its owner (and group) can read "
                 "(chmod 600)", path, S_ISREG(st.st_mode) ? "readable by anyone" : "not a regular file");
        return -1;
    }
    size_t len = n > 0 ? (size_t)n : 0;
    while (len && (buf[len - 1] == '\n' || buf[len - 1] == '\r' || buf[len - 1] == ' ')) len--;
    bool ok = len >= TOKEN_MIN && len <= TOKEN_MAX;
    for (size_t i = 0; ok && i < len; i++)
        ok = (buf[i] >= '0' && buf[i] <= '9') || (buf[i] >= 'a' && buf[i] <= 'z') || (buf[i] >= 'A' && buf[i] <= 'Z') ||
             strchr("-._~+/=", buf[i]) != NULL;
    if (!ok) {
        snprintf(err, err_len, "[http] token_file %s: the token must be %d to %d characters of A-Z a-z 0-9 -._~+/= "
                 "(e.g. head -c 24 /dev/urandom | base64 > %s)", path, TOKEN_MIN, TOKEN_MAX, path);
        return -1;
    }
    memcpy(h->token, buf, len);
    h->token[len] = '\0';
    h->token_len = len;
    return 0;
}

ft_http *ft_http_open(const ft_config *cfg, char *err, size_t err_len)
{
    if (!cfg->http_listen[0]) return NULL;
    ft_listen_addr addr;
    if (!ft_listen_parse(cfg->http_listen, &addr)) { /* config.c checked it; a caller may not have */
        snprintf(err, err_len, "[http] listen '%s' is not PORT, IPV4:PORT or [IPV6]:PORT", cfg->http_listen);
        return NULL;
    }
    if (!addr.loopback && !cfg->http_token_file[0]) {
        snprintf(err, err_len, "[http] listen = %s is off loopback: set [http] token_file (--http-token-file) to a "
                 "file with the access token, or listen on 127.0.0.1", cfg->http_listen);
        return NULL;
    }
    ft_http *h = calloc(1, sizeof *h);
    if (!h) {
        snprintf(err, err_len, "out of memory for the web view");
        return NULL;
    }
    pthread_mutex_init(&h->lock, NULL);
    pthread_mutex_init(&h->cmd_lock, NULL);
    h->min_gap_ns = 1000000000ull / (uint64_t)(cfg->http_fps > 0 ? cfg->http_fps : 10);
    h->agc_smoothing = cfg->agc_smoothing;
    ft_agc_config agc = {cfg->agc_low_percent, cfg->agc_high_percent, cfg->agc_smoothing, cfg->agc_min_span};
    int fd = -1;
    if (cfg->http_token_file[0] && read_token(h, cfg->http_token_file, err, err_len)) goto fail;
    if (ft_agc_init(&h->agc, &agc)) {
        snprintf(err, err_len, "out of memory for the web view");
        goto fail;
    }
    if (!(h->jpeg = ft_jpeg_new(cfg->http_quality, err, err_len))) goto fail;
    /* Our own listening socket: a bind error is reported with its reason (MHD would only fail). */
    struct sockaddr_storage sa = addr.sa;
    socklen_t sa_len = addr.sa_len;
    int one = 1, zero = 0;
    fd = socket(sa.ss_family, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0 || setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) != 0 ||
        /* [::] serves IPv4 too (dual stack), whatever the system's bindv6only says */
        (sa.ss_family == AF_INET6 && setsockopt(fd, IPPROTO_IPV6, IPV6_V6ONLY, &zero, sizeof zero) != 0) ||
        bind(fd, (struct sockaddr *)&sa, addr.sa_len) != 0 || listen(fd, 16) != 0 ||
        getsockname(fd, (struct sockaddr *)&sa, &sa_len) != 0) {
        snprintf(err, err_len, "[http] listen = %s: %s; choose a free port (or another address)", cfg->http_listen,
                 strerror(errno));
        goto fail;
    }
    char host[INET6_ADDRSTRLEN];
    if (sa.ss_family == AF_INET6) {
        const struct sockaddr_in6 *a6 = (const struct sockaddr_in6 *)&sa;
        inet_ntop(AF_INET6, &a6->sin6_addr, host, sizeof host);
        snprintf(h->url, sizeof h->url, "http://[%s]:%u/", host, (unsigned)ntohs(a6->sin6_port));
    } else {
        const struct sockaddr_in *a4 = (const struct sockaddr_in *)&sa;
        inet_ntop(AF_INET, &a4->sin_addr, host, sizeof host);
        snprintf(h->url, sizeof h->url, "http://%s:%u/", host, (unsigned)ntohs(a4->sin_port));
    }
    unsigned clients = (unsigned)cfg->http_max_clients;
    h->daemon = MHD_start_daemon(MHD_USE_AUTO_INTERNAL_THREAD, 0, NULL, NULL, on_request, h,
                                 MHD_OPTION_LISTEN_SOCKET, fd,
                                 MHD_OPTION_CONNECTION_LIMIT, clients,
                                 MHD_OPTION_PER_IP_CONNECTION_LIMIT, clients,
                                 MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)TIMEOUT_S,
                                 MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)16384,
                                 MHD_OPTION_STRICT_FOR_CLIENT, 1,
                                 MHD_OPTION_NOTIFY_COMPLETED, on_completed, NULL,
                                 MHD_OPTION_END);
    if (!h->daemon) {
        snprintf(err, err_len, "[http] listen = %s: libmicrohttpd could not start its server", cfg->http_listen);
        goto fail;
    }
    return h;
fail:
    if (fd >= 0) close(fd);
    h->daemon = NULL;
    ft_http_close(h);
    return NULL;
}

const char *ft_http_url(const ft_http *h) { return h ? h->url : ""; }

void ft_http_close(ft_http *h)
{
    if (!h) return;
    if (h->daemon) MHD_stop_daemon(h->daemon); /* joins its thread; closes the listening socket */
    ft_jpeg_free(h->jpeg);
    ft_agc_free(&h->agc);
    free(h->pixels);
    free(h->raw);
    free(h->grey);
    pthread_mutex_destroy(&h->lock);
    pthread_mutex_destroy(&h->cmd_lock);
    free(h);
}

#else /* built without libmicrohttpd / libturbojpeg */

ft_http *ft_http_open(const ft_config *cfg, char *err, size_t err_len)
{
    if (cfg->http_listen[0])
        snprintf(err, err_len, "[http] listen = %s: this ftedge-runtime was built without the web view "
                 "(libmicrohttpd and libturbojpeg were not found); run without --http, or rebuild after "
                 "scripts/setup.sh", cfg->http_listen);
    return NULL;
}

const char *ft_http_url(const ft_http *h) { (void)h; return ""; }
void ft_http_offer(ft_http *h, const ft_frame *f, const ft_view_track *t, uint64_t now)
{
    (void)h, (void)f, (void)t, (void)now;
}
int ft_http_take_command(ft_http *h, ft_command *cmd) { (void)h, (void)cmd; return 0; }
void ft_http_command_done(ft_http *h, const char *reply) { (void)h, (void)reply; }
void ft_http_close(ft_http *h) { (void)h; }
#endif
