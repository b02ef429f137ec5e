/* capture_probe: reads frames from a V4L2 device (a path under /dev/) or a file source and
 * prints one line per frame with checksums, for the tests (tests/test_runtime_capture.py).
 *
 *   capture_probe DEVICE|FILE [--format Y16|GREY|YUYV|auto] [--size WxH] [--fps N]
 *                 [--frames N] [--timeout-ms N] [--sleep-ms N] [--record OUT.y4m]
 *                 [--buffers N] [--reopen-min-ms N] [--reopen-max-ms N] [--deadline-s N]
 *
 * Stops after --frames frames or at the source's frame --frames - 1 (or the file's end).
 * Output: "source <description>", then per frame
 *   frame seq=S bits=B w=W h=H sum=<sum of samples> wsum=<sum of sample * (i % 251 + 1)> ts_ok=0|1
 * ("timeout" / "recovering" per such event), and finally
 *   stats frames=.. superseded=.. error_flagged=.. gaps=.. timeouts=.. restarts=.. reopens=..
 * Exit status: 0 done, 1 capture error, 2 bad usage or open failure, 3 deadline passed. */
#include <errno.h>
#include <getopt.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <time.h>

#include "capture.h"
#include "clock.h"
#include "filesrc.h"
#include "recorder.h"

typedef struct {
    const char *source;
    ft_pixfmt format;
    ft_frame_layout layout;
    int width, height, fps, buffers, reopen_min_ms, reopen_max_ms;
    long frames, timeout_ms, sleep_ms, deadline_s;
    const char *record;
} options;

static void usage(void)
{
    fprintf(stderr,
            "usage: capture_probe DEVICE|FILE [--format Y16|GREY|YUYV|auto] [--p2pro] [--size WxH] [--fps N] [--frames N]\n"
            "                     [--timeout-ms N] [--sleep-ms N] [--record OUT.y4m] [--buffers N]\n"
            "                     [--reopen-min-ms N] [--reopen-max-ms N] [--deadline-s N]\n");
}

static int parse_long(const char *s, long min, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < min) return -1;
    *out = v;
    return 0;
}

static int parse_args(int argc, char **argv, options *o)
{
    static const struct option longs[] = {
        {"format", required_argument, 0, 'f'},        {"size", required_argument, 0, 's'},
        {"fps", required_argument, 0, 'r'},           {"frames", required_argument, 0, 'n'},
        {"timeout-ms", required_argument, 0, 't'},    {"sleep-ms", required_argument, 0, 'z'},
        {"record", required_argument, 0, 'o'},        {"buffers", required_argument, 0, 'b'},
        {"reopen-min-ms", required_argument, 0, 'm'}, {"reopen-max-ms", required_argument, 0, 'M'},
        {"deadline-s", required_argument, 0, 'd'},    {"p2pro", no_argument, 0, 'p'},
        {0, 0, 0, 0}};
    *o = (options){.frames = 30, .timeout_ms = 1000, .deadline_s = 20, .buffers = 4, .reopen_min_ms = 50,
                   .reopen_max_ms = 400};
    int c;
    long v;
    while ((c = getopt_long(argc, argv, "", longs, NULL)) != -1) {
        switch (c) {
        case 'p':
            o->layout = FT_LAYOUT_P2PRO;
            break;
        case 'f':
            if (!strcasecmp(optarg, "auto")) o->format = FT_PIXFMT_AUTO;
            else if (!strcasecmp(optarg, "Y16")) o->format = FT_PIXFMT_Y16;
            else if (!strcasecmp(optarg, "GREY")) o->format = FT_PIXFMT_GREY;
            else if (!strcasecmp(optarg, "YUYV")) o->format = FT_PIXFMT_YUYV;
            else return fprintf(stderr, "capture_probe: --format must be Y16, GREY, YUYV or auto\n"), -1;
            break;
        case 's':
            if (sscanf(optarg, "%dx%d", &o->width, &o->height) != 2 || o->width < 0 || o->height < 0)
                return fprintf(stderr, "capture_probe: --size must be WxH, e.g. 640x512\n"), -1;
            break;
        case 'o': o->record = optarg; break;
        default: {
            long min = c == 'n' || c == 'b' || c == 'd' ? 1 : 0;
            if (c == '?' || parse_long(optarg, min, &v) || v > 1000000000L)
                return fprintf(stderr, "capture_probe: bad value for an option\n"), -1;
            if (c == 'r') o->fps = (int)v;
            else if (c == 'n') o->frames = v;
            else if (c == 't') o->timeout_ms = v;
            else if (c == 'z') o->sleep_ms = v;
            else if (c == 'b') o->buffers = (int)v;
            else if (c == 'm') o->reopen_min_ms = (int)v;
            else if (c == 'M') o->reopen_max_ms = (int)v;
            else if (c == 'd') o->deadline_s = v;
        }
        }
    }
    if (optind != argc - 1) return usage(), -1;
    o->source = argv[optind];
    return 0;
}

static void print_frame(const ft_frame *f)
{
    uint64_t sum = 0, wsum = 0, i = 0;
    for (int y = 0; y < f->height; y++) {
        const uint8_t *row = f->data + (size_t)y * f->stride;
        for (int x = 0; x < f->width; x++, i++) {
            uint64_t v;
            if (f->bits == 16) {
                uint16_t s;
                memcpy(&s, row + 2 * (size_t)x, 2);
                v = s;
            } else {
                v = row[x];
            }
            sum += v;
            wsum += v * (i % 251 + 1);
        }
    }
    uint64_t now = ft_now_ns();
    int ts_ok = f->timestamp_ns <= now && now - f->timestamp_ns < 1000000000u;
    printf("frame seq=%" PRIu32 " bits=%d w=%d h=%d sum=%" PRIu64 " wsum=%" PRIu64 " ts_ok=%d\n", f->sequence,
           f->bits, f->width, f->height, sum, wsum, ts_ok);
}

static void nap_ms(long ms)
{
    struct timespec ts = {ms / 1000, ms % 1000 * 1000000L};
    while (nanosleep(&ts, &ts) && errno == EINTR) {
    }
}

int main(int argc, char **argv)
{
    options o;
    if (parse_args(argc, argv, &o)) return 2;
    setvbuf(stdout, NULL, _IOLBF, 0);
    char err[1024] = "";
    int live = !strncmp(o.source, "/dev/", 5);
    ft_capture *cap = NULL;
    ft_filesrc *file = NULL;
    if (live) {
        ft_capture_config cc = {o.source, o.format, o.width, o.height, o.fps, o.buffers, o.reopen_min_ms,
                                o.reopen_max_ms, o.layout};
        if (!(cap = ft_capture_open(&cc, err, sizeof err))) return fprintf(stderr, "%s\n", err), 2;
        printf("source %s\n", ft_capture_describe(cap));
    } else {
        if (!(file = ft_filesrc_open(o.source, err, sizeof err))) return fprintf(stderr, "%s\n", err), 2;
        printf("source file fps=%g\n", ft_filesrc_fps(file));
    }
    ft_recorder *rec = NULL;
    uint64_t deadline = ft_now_ns() + (uint64_t)o.deadline_s * 1000000000u;
    long seen = 0;
    int rc = 0;
    ft_capture_stats file_stats = {0};
    while (seen < o.frames) {
        if (ft_now_ns() > deadline) {
            fprintf(stderr, "capture_probe: deadline of %ld s passed after %ld frames\n", o.deadline_s, seen);
            rc = 3;
            break;
        }
        ft_frame f;
        int got = 0;
        if (live) {
            ft_capture_status st = ft_capture_next(cap, &f, (int)o.timeout_ms, err, sizeof err);
            if (st == FT_CAPTURE_FRAME) got = 1;
            else if (st == FT_CAPTURE_TIMEOUT) printf("timeout\n");
            else if (st == FT_CAPTURE_RECOVERING) printf("recovering\n");
            else {
                fprintf(stderr, "%s\n", err);
                rc = 1;
                break;
            }
        } else {
            ft_filesrc_status st = ft_filesrc_next(file, &f, err, sizeof err);
            if (st == FT_FILESRC_END) break;
            if (st == FT_FILESRC_ERROR) {
                fprintf(stderr, "%s\n", err);
                rc = 1;
                break;
            }
            got = 1;
            file_stats.frames++;
        }
        if (!got) continue;
        print_frame(&f);
        seen++;
        if (o.record) {
            if (!rec) {
                double fps = live ? ft_capture_fps(cap) : ft_filesrc_fps(file);
                rec = ft_recorder_open(o.record, f.width, f.height, f.bits, (int)(fps + 0.5), 10, err, sizeof err);
                if (!rec) {
                    fprintf(stderr, "%s\n", err);
                    rc = 1;
                    break;
                }
            }
            if (ft_recorder_write(rec, &f, err, sizeof err)) {
                fprintf(stderr, "%s\n", err);
                rc = 1;
                break;
            }
        }
        if ((long)f.sequence >= o.frames - 1) break;
        if (o.sleep_ms) nap_ms(o.sleep_ms);
    }
    if (rec && ft_recorder_close(rec, err, sizeof err)) {
        fprintf(stderr, "%s\n", err);
        if (!rc) rc = 1;
    }
    const ft_capture_stats *s = live ? ft_capture_get_stats(cap) : &file_stats;
    printf("stats frames=%" PRIu64 " superseded=%" PRIu64 " error_flagged=%" PRIu64 " gaps=%" PRIu64
           " timeouts=%" PRIu64 " restarts=%" PRIu64 " reopens=%" PRIu64 "\n",
           s->frames, s->superseded, s->error_flagged, s->sequence_gaps, s->timeouts, s->stream_restarts,
           s->reopens);
    ft_capture_close(cap);
    ft_filesrc_close(file);
    return rc;
}
