/* Y4M recorder (C mono / C mono16, little-endian samples as ffmpeg's gray16le). Writes to
 * <path>.part, renamed on close, so the real name only ever holds a finished recording.
 * Nothing a previous run left is destroyed: a finished <path> is rotated to <path>.1 (up to
 * `keep`, [output] keep), and a <path>.part an unclean shutdown left is kept as <path>.unfinished.
 * A write error (a full disk) cuts the file back to its last whole frame, which is kept. */
#include "errmsg.h"
#include "recorder.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "rotate.h"

struct ft_recorder {
    char path[PATH_MAX];
    char part[PATH_MAX];
    int fd;
    int width, height, bits;
    int keep;             /* rotated recordings kept */
    int failed;           /* a write failed: the file ends at the last whole frame */
    uint64_t frames;
    off_t good_bytes;     /* end of the last whole frame */
    uint8_t *buf;         /* one "FRAME\n" + samples, written in one go */
    size_t frame_bytes;
};

static int host_is_little_endian(void)
{
    const uint16_t one = 1;
    uint8_t first;
    memcpy(&first, &one, 1);
    return first == 1;
}

static int write_all(int fd, const void *data, size_t len)
{
    const uint8_t *p = data;
    while (len > 0) {
        ssize_t n = write(fd, p, len);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            if (n == 0) errno = ENOSPC;
            return -1;
        }
        p += n;
        len -= (size_t)n;
    }
    return 0;
}

/* What an earlier run left under our names is moved aside, never truncated. */
static int keep_previous(ft_recorder *r, char *err, size_t err_len)
{
    char msg[PATH_MAX + 128];
    if (ft_rotate(r->path, r->keep, msg, sizeof msg) < 0) {
        ft_set_err(err, err_len, "recording: %s", msg);
        return -1;
    }
    struct stat st;
    if (lstat(r->part, &st) == 0) {
        char unfinished[PATH_MAX + 16];
        snprintf(unfinished, sizeof unfinished, "%s.unfinished", r->path);
        if (ft_rotate(unfinished, r->keep, msg, sizeof msg) < 0 || rename(r->part, unfinished) != 0) {
            ft_set_err(err, err_len, "recording: cannot keep %s left by an earlier run as %s: %s", r->part,
                       unfinished, strerror(errno));
            return -1;
        }
        fprintf(stderr, "ftedge: recording: %s left by an unclean stop kept as %s\n", r->part, unfinished);
    }
    return 0;
}

ft_recorder *ft_recorder_open(const char *path, int width, int height, int bits, int fps, int keep, char *err,
                              size_t err_len)
{
    if (!path || !path[0] || strlen(path) + 16 > PATH_MAX) {
        ft_set_err(err, err_len, "recording path is empty or too long");
        return NULL;
    }
    if (width <= 0 || height <= 0 || (bits != 8 && bits != 16)) {
        ft_set_err(err, err_len, "cannot record %dx%d %d-bit frames to %s (need 8 or 16 bits)", width, height,
                bits, path);
        return NULL;
    }
    ft_recorder *r = calloc(1, sizeof *r);
    if (!r) {
        ft_set_err(err, err_len, "out of memory opening the recording %s", path);
        return NULL;
    }
    snprintf(r->path, sizeof r->path, "%s", path);
    snprintf(r->part, sizeof r->part, "%s.part", path);
    r->width = width;
    r->height = height;
    r->bits = bits;
    r->keep = keep;
    r->fd = -1;
    r->frame_bytes = 6 + (size_t)width * (size_t)height * (size_t)(bits / 8);
    if (!(r->buf = malloc(r->frame_bytes))) {
        ft_set_err(err, err_len, "out of memory opening the recording %s", path);
        free(r);
        return NULL;
    }
    if (keep_previous(r, err, err_len)) {
        free(r->buf);
        free(r);
        return NULL;
    }
    if ((r->fd = open(r->part, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0640)) < 0) {
        ft_set_err(err, err_len, "cannot create %s: %s (is the folder there and writable?)", r->part,
                strerror(errno));
        free(r->buf);
        free(r);
        return NULL;
    }
    /* Y4M needs a rate; an unknown one is written as 30 (players need something). */
    char header[128];
    int n = snprintf(header, sizeof header, "YUV4MPEG2 W%d H%d F%d:1 Ip A1:1 C%s\n", width, height,
                     fps > 0 ? fps : 30, bits == 16 ? "mono16" : "mono");
    if (write_all(r->fd, header, (size_t)n)) {
        ft_set_err(err, err_len, "writing %s failed: %s", r->part, strerror(errno));
        close(r->fd);
        unlink(r->part);
        free(r->buf);
        free(r);
        return NULL;
    }
    r->good_bytes = n;
    return r;
}

int ft_recorder_write(ft_recorder *r, const ft_frame *frame, char *err, size_t err_len)
{
    if (r->failed) {
        ft_set_err(err, err_len, "recording %s stopped after an earlier error", r->path);
        return -1;
    }
    if (frame->width != r->width || frame->height != r->height || frame->bits != r->bits) {
        ft_set_err(err, err_len, "cannot record a %dx%d %d-bit frame into %s, which is %dx%d %d-bit",
                frame->width, frame->height, frame->bits, r->path, r->width, r->height, r->bits);
        return -1;
    }
    size_t row_bytes = (size_t)r->width * (size_t)(r->bits / 8);
    uint8_t *out = r->buf;
    memcpy(out, "FRAME\n", 6);
    out += 6;
    bool swap = r->bits == 16 && !host_is_little_endian();
    for (int y = 0; y < r->height; y++, out += row_bytes) {
        const uint8_t *row = frame->data + (size_t)y * frame->stride;
        if (!swap) {
            memcpy(out, row, row_bytes);
            continue;
        }
        for (int x = 0; x < r->width; x++) {
            uint16_t v;
            memcpy(&v, row + 2 * (size_t)x, 2);
            out[2 * x] = (uint8_t)(v & 0xff);
            out[2 * x + 1] = (uint8_t)(v >> 8);
        }
    }
    if (write_all(r->fd, r->buf, r->frame_bytes)) {
        int saved = errno;
        r->failed = 1;
        /* a half frame would end the file in garbage: cut back to the last whole one */
        if (ftruncate(r->fd, r->good_bytes) != 0) { /* the reader stops at the short frame */ }
        ft_set_err(err, err_len, "writing %s failed: %s (disk full?); the %llu frames before are kept",
                   r->part, strerror(saved), (unsigned long long)r->frames);
        return -1;
    }
    r->good_bytes += (off_t)r->frame_bytes;
    r->frames++;
    return 0;
}

int ft_recorder_close(ft_recorder *r, char *err, size_t err_len)
{
    if (!r) return 0;
    int rc = r->failed ? -1 : 0;
    if (r->failed)
        ft_set_err(err, err_len, "recording %s ended early after a write error (%llu frames kept)", r->path,
                   (unsigned long long)r->frames);
    /* fsync: the rename must not publish data that is still only in the page cache */
    int synced = fsync(r->fd);
    int saved = errno;
    if (close(r->fd) != 0 && synced == 0) {
        synced = -1;
        saved = errno;
    }
    if (synced != 0) {
        if (!rc) ft_set_err(err, err_len, "writing %s failed: %s", r->part, strerror(saved));
        rc = -1;
    }
    if (r->frames == 0) {
        unlink(r->part); /* a header alone is no recording */
    } else if (rename(r->part, r->path)) {
        ft_set_err(err, err_len, "cannot rename %s to %s: %s (the frames stay in %s)", r->part, r->path,
                   strerror(errno), r->part);
        rc = -1;
    }
    free(r->buf);
    free(r);
    return rc;
}
