/* pixel_tool: exposes agc.c, crop.c and decode.c to the Python tests (tests/test_runtime_pixels.py).
 *
 *   pixel_tool agc [--low P] [--high P] [--smoothing A] [--min-span S] IN.pgm... OUTDIR
 *       one AGC instance over the sequence; writes OUTDIR/NNNN.pgm (8-bit) and prints per frame
 *       "LOW HIGH" (the smoothed limits, %.17g) or "8bit" for a pass-through frame
 *   pixel_tool crop [--resize exact|official] IN.pgm BOXES.txt OUT.raw
 *       8-bit IN; each line "x y w h factor size [floor]": appends the size x size crop to OUT.raw and
 *       prints "x1 y1 side resize_factor" (%.17g), or "error CODE" (nothing appended)
 *   pixel_tool hann N OUT.f32
 *   pixel_tool scores CLAMP LOGITS.f32 MASK.f32|- OUT.f32        prints the max score (%.9g)
 *   pixel_tool decode GRID SCORES.f32 WINDOW.f32|- SIZE.f32 OFFSET.f32   prints cx cy w h
 *   pixel_tool mapback   stdin lines "cx cy w h px py pw ph search_size resize_factor"
 *   pixel_tool clip      stdin lines "x y w h height width margin min_size"
 *   pixel_tool softmax LOGITS.f32 INDEX                           prints softmax[INDEX]
 * .f32 files are raw host-endian float32. Doubles print with %.17g (round-trip exact). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "agc.h"
#include "crop.h"
#include "decode.h"

typedef struct {
    int width, height, bits;
    uint8_t *data; /* 8-bit: bytes; 16-bit: host-endian uint16_t */
} image;

static int pgm_token(FILE *f, long *value)
{
    int c = fgetc(f);
    for (;;) { /* whitespace and # comments */
        while (c == ' ' || c == '\t' || c == '\n' || c == '\r')
            c = fgetc(f);
        if (c != '#')
            break;
        while (c != '\n' && c != EOF)
            c = fgetc(f);
    }
    if (c < '0' || c > '9')
        return -1;
    long v = 0;
    while (c >= '0' && c <= '9') {
        if (v > 1000000000L)
            return -1;
        v = v * 10 + (c - '0');
        c = fgetc(f);
    }
    *value = v; /* c is the single whitespace after the token */
    return 0;
}

static int read_pgm(const char *path, image *img)
{
    memset(img, 0, sizeof *img);
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "pixel_tool: %s: %s\n", path, strerror(errno));
        return -1;
    }
    long w, h, maxval;
    int ok = fgetc(f) == 'P' && fgetc(f) == '5' && pgm_token(f, &w) == 0 &&
             pgm_token(f, &h) == 0 && pgm_token(f, &maxval) == 0 && w > 0 && h > 0 &&
             w <= 100000 && h <= 100000 && maxval > 0 && maxval < 65536;
    if (ok) {
        img->width = (int)w;
        img->height = (int)h;
        img->bits = maxval < 256 ? 8 : 16;
        const size_t n = (size_t)w * (size_t)h, bytes = n * (size_t)(img->bits / 8);
        img->data = malloc(bytes);
        ok = img->data && fread(img->data, 1, bytes, f) == bytes;
        if (ok && img->bits == 16) { /* PGM stores 16-bit samples big-endian */
            uint16_t *px = (uint16_t *)(void *)img->data;
            for (size_t i = 0; i < n; i++) {
                const uint8_t *b = img->data + 2 * i;
                px[i] = (uint16_t)(b[0] << 8 | b[1]);
            }
        }
    }
    fclose(f);
    if (!ok) {
        fprintf(stderr, "pixel_tool: %s: not a readable binary PGM\n", path);
        free(img->data);
        img->data = NULL;
        return -1;
    }
    return 0;
}

static int write_pgm8(const char *path, const uint8_t *data, int width, int height)
{
    FILE *f = fopen(path, "wb");
    if (!f) {
        fprintf(stderr, "pixel_tool: %s: %s\n", path, strerror(errno));
        return -1;
    }
    const size_t n = (size_t)width * (size_t)height;
    int ok = fprintf(f, "P5\n%d %d\n255\n", width, height) > 0 && fwrite(data, 1, n, f) == n;
    ok = (fclose(f) == 0) && ok;
    return ok ? 0 : -1;
}

/* Whole raw float32 file; *count floats. NULL on error. */
static float *read_f32(const char *path, size_t *count)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "pixel_tool: %s: %s\n", path, strerror(errno));
        return NULL;
    }
    float *data = NULL;
    long size = -1;
    if (fseek(f, 0, SEEK_END) == 0)
        size = ftell(f);
    if (size >= 0 && size % 4 == 0 && fseek(f, 0, SEEK_SET) == 0) {
        *count = (size_t)size / 4;
        data = malloc(size > 0 ? (size_t)size : 1);
        if (data && fread(data, 4, *count, f) != *count) {
            free(data);
            data = NULL;
        }
    }
    fclose(f);
    if (!data)
        fprintf(stderr, "pixel_tool: %s: cannot read float32 data\n", path);
    return data;
}

static int parse_double(const char *s, double *v)
{
    char *end;
    errno = 0;
    *v = strtod(s, &end);
    return end != s && *end == '\0' ? 0 : -1; /* ERANGE is fine: inf/denormals are values */
}

static int parse_int(const char *s, int *v)
{
    char *end;
    errno = 0;
    long x = strtol(s, &end, 10);
    if (end == s || *end != '\0' || errno || x < -2147483647L || x > 2147483647L)
        return -1;
    *v = (int)x;
    return 0;
}

static int cmd_agc(int argc, char **argv)
{
    ft_agc_config cfg;
    ft_agc_config_defaults(&cfg);
    int i = 0;
    for (; i + 1 < argc && strncmp(argv[i], "--", 2) == 0; i += 2) {
        double *target = !strcmp(argv[i], "--low")         ? &cfg.low_percent
                         : !strcmp(argv[i], "--high")      ? &cfg.high_percent
                         : !strcmp(argv[i], "--smoothing") ? &cfg.smoothing
                         : !strcmp(argv[i], "--min-span")  ? &cfg.min_span
                                                           : NULL;
        if (!target || parse_double(argv[i + 1], target) != 0) {
            fprintf(stderr, "pixel_tool agc: bad option %s\n", argv[i]);
            return 2;
        }
    }
    if (argc - i < 2) {
        fprintf(stderr, "pixel_tool agc: need IN.pgm... OUTDIR\n");
        return 2;
    }
    const char *outdir = argv[argc - 1];
    ft_agc agc;
    if (ft_agc_init(&agc, &cfg) != 0) {
        ft_agc_free(&agc);
        return 1;
    }
    int rc = 0;
    for (int k = 0; i < argc - 1 && rc == 0; i++, k++) {
        image img;
        if (read_pgm(argv[i], &img) != 0) {
            rc = 1;
            break;
        }
        uint8_t *out = malloc((size_t)img.width * (size_t)img.height);
        if (!out) {
            free(img.data);
            rc = 1;
            break;
        }
        const ft_frame frame = {.width = img.width, .height = img.height, .bits = img.bits,
                                .stride = (size_t)img.width * (size_t)(img.bits / 8),
                                .data = img.data};
        ft_agc_apply(&agc, &frame, out);
        if (img.bits == 8)
            printf("8bit\n");
        else
            printf("%.17g %.17g\n", agc.low, agc.high);
        char path[4096];
        snprintf(path, sizeof path, "%s/%04d.pgm", outdir, k);
        if (write_pgm8(path, out, img.width, img.height) != 0)
            rc = 1;
        free(out);
        free(img.data);
    }
    ft_agc_free(&agc);
    return rc;
}

static int cmd_crop(int argc, char **argv)
{
    ft_resize_mode mode = FT_RESIZE_EXACT;
    if (argc == 5 && !strcmp(argv[0], "--resize") &&
        (!strcmp(argv[1], "exact") || !strcmp(argv[1], "official"))) {
        mode = !strcmp(argv[1], "official") ? FT_RESIZE_OFFICIAL : FT_RESIZE_EXACT;
        argc -= 2;
        argv += 2;
    }
    if (argc != 3) {
        fprintf(stderr, "pixel_tool crop: need [--resize exact|official] IN.pgm BOXES.txt OUT.raw\n");
        return 2;
    }
    image img;
    if (read_pgm(argv[0], &img) != 0)
        return 1;
    if (img.bits != 8) {
        fprintf(stderr, "pixel_tool crop: %s is not 8-bit\n", argv[0]);
        free(img.data);
        return 1;
    }
    FILE *boxes = fopen(argv[1], "r");
    FILE *raw = boxes ? fopen(argv[2], "wb") : NULL;
    if (!raw) {
        fprintf(stderr, "pixel_tool crop: cannot open %s or %s\n", argv[1], argv[2]);
        if (boxes)
            fclose(boxes);
        free(img.data);
        return 1;
    }
    ft_crop_scratch scratch = {0}; /* one scratch for all crops: exercises its growth */
    uint8_t *out = NULL;
    size_t out_capacity = 0;
    int rc = 0;
    char line[1024];
    for (int k = 0; rc == 0 && fgets(line, sizeof line, boxes); k++) {
        double box[4], factor, floor_px = 0.0;
        int size;
        const int fields = sscanf(line, "%lf %lf %lf %lf %lf %d %lf", &box[0], &box[1], &box[2], &box[3],
                                  &factor, &size, &floor_px);
        if (fields < 6 || size < 1 || size > 4096) {
            fprintf(stderr, "pixel_tool crop: bad line %d\n", k + 1);
            rc = 2;
            break;
        }
        if ((size_t)size * (size_t)size > out_capacity) {
            free(out);
            out_capacity = (size_t)size * (size_t)size;
            out = malloc(out_capacity);
            if (!out) {
                rc = 1;
                break;
            }
        }
        ft_crop_window win;
        double resize_factor = 0.0;
        const int err = ft_crop_sample(&scratch, img.data, img.width, img.height, box, factor, floor_px,
                                       size, mode, out, &resize_factor);
        if (err != 0) {
            printf("error %d\n", err);
            continue;
        }
        ft_crop_window_for(box, factor, floor_px, &win);
        printf("%ld %ld %ld %.17g\n", win.x1, win.y1, win.side, resize_factor);
        const size_t bytes = (size_t)size * (size_t)size;
        if (fwrite(out, 1, bytes, raw) != bytes)
            rc = 1;
    }
    free(out);
    ft_crop_scratch_free(&scratch);
    if (fclose(raw) != 0)
        rc = 1;
    fclose(boxes);
    free(img.data);
    return rc;
}

static int write_f32(const char *path, const float *data, size_t count)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        return -1;
    int ok = fwrite(data, sizeof *data, count, f) == count;
    ok = (fclose(f) == 0) && ok;
    return ok ? 0 : -1;
}

static int cmd_hann(int argc, char **argv)
{
    int n;
    if (argc != 2 || parse_int(argv[0], &n) != 0 || n < 1 || n > 4096)
        return 2;
    float *w = malloc((size_t)n * (size_t)n * sizeof *w);
    if (!w)
        return 1;
    ft_hann_window(n, w);
    const int rc = write_f32(argv[1], w, (size_t)n * (size_t)n) == 0 ? 0 : 1;
    free(w);
    return rc;
}

static int cmd_scores(int argc, char **argv)
{
    double clamp;
    if (argc != 4 || parse_double(argv[0], &clamp) != 0)
        return 2;
    size_t n = 0, n_mask = 0;
    float *logits = read_f32(argv[1], &n), *mask = NULL, *scores = NULL;
    int rc = 1;
    if (!logits)
        goto done;
    if (strcmp(argv[2], "-") != 0 && (!(mask = read_f32(argv[2], &n_mask)) || n_mask != n))
        goto done;
    scores = malloc((n ? n : 1) * sizeof *scores);
    if (!scores)
        goto done;
    const float best = ft_score_map(logits, mask, (int)n, (float)clamp, scores);
    printf("%.9g\n", (double)best);
    rc = write_f32(argv[3], scores, n) == 0 ? 0 : 1;
done:
    free(scores);
    free(mask);
    free(logits);
    return rc;
}

static int cmd_decode(int argc, char **argv)
{
    int grid;
    if (argc != 5 || parse_int(argv[0], &grid) != 0 || grid < 1 || grid > 4096)
        return 2;
    const size_t cells = (size_t)grid * (size_t)grid;
    size_t n_s = 0, n_w = 0, n_size = 0, n_off = 0;
    float *scores = read_f32(argv[1], &n_s), *window = NULL, *size = NULL, *offset = NULL;
    int rc = 1;
    if (!scores || n_s != cells)
        goto done;
    if (strcmp(argv[2], "-") != 0 && (!(window = read_f32(argv[2], &n_w)) || n_w != cells))
        goto done;
    if (!(size = read_f32(argv[3], &n_size)) || n_size != 2 * cells)
        goto done;
    if (!(offset = read_f32(argv[4], &n_off)) || n_off != 2 * cells)
        goto done;
    double box[4];
    ft_decode_box(scores, window, grid, size, offset, box);
    printf("%.17g %.17g %.17g %.17g\n", box[0], box[1], box[2], box[3]);
    rc = 0;
done:
    free(offset);
    free(size);
    free(window);
    free(scores);
    return rc;
}

static int cmd_mapback(void)
{
    char line[1024];
    while (fgets(line, sizeof line, stdin)) {
        double norm[4], prev[4], resize_factor;
        int search_size;
        if (sscanf(line, "%lf %lf %lf %lf %lf %lf %lf %lf %d %lf", &norm[0], &norm[1], &norm[2],
                   &norm[3], &prev[0], &prev[1], &prev[2], &prev[3], &search_size,
                   &resize_factor) != 10)
            return 2;
        double box[4];
        ft_map_box_back(norm, prev, search_size, resize_factor, box);
        printf("%.17g %.17g %.17g %.17g\n", box[0], box[1], box[2], box[3]);
    }
    return 0;
}

static int cmd_clip(void)
{
    char line[1024];
    while (fgets(line, sizeof line, stdin)) {
        double box[4];
        int height, width, margin, min_size;
        if (sscanf(line, "%lf %lf %lf %lf %d %d %d %d", &box[0], &box[1], &box[2], &box[3], &height,
                   &width, &margin, &min_size) != 8)
            return 2;
        ft_clip_box(box, height, width, margin, min_size);
        printf("%.17g %.17g %.17g %.17g\n", box[0], box[1], box[2], box[3]);
    }
    return 0;
}

static int cmd_softmax(int argc, char **argv)
{
    int index;
    if (argc != 2 || parse_int(argv[1], &index) != 0)
        return 2;
    size_t n = 0;
    float *logits = read_f32(argv[0], &n);
    if (!logits)
        return 1;
    printf("%.17g\n", ft_softmax_at(logits, (int)n, index));
    free(logits);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: pixel_tool agc|crop|hann|scores|decode|mapback|clip|softmax ...\n");
        return 2;
    }
    const char *cmd = argv[1];
    int n = argc - 2;
    char **args = argv + 2;
    if (!strcmp(cmd, "agc"))
        return cmd_agc(n, args);
    if (!strcmp(cmd, "crop"))
        return cmd_crop(n, args);
    if (!strcmp(cmd, "hann"))
        return cmd_hann(n, args);
    if (!strcmp(cmd, "scores"))
        return cmd_scores(n, args);
    if (!strcmp(cmd, "decode"))
        return cmd_decode(n, args);
    if (!strcmp(cmd, "mapback"))
        return cmd_mapback();
    if (!strcmp(cmd, "clip"))
        return cmd_clip();
    if (!strcmp(cmd, "softmax"))
        return cmd_softmax(n, args);
    fprintf(stderr, "pixel_tool: unknown command %s\n", cmd);
    return 2;
}
