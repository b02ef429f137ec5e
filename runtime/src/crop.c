/* Square crops, bit-exact with ftedge.tracker.crop.sample_target (numpy slicing, zero
 * padding, then cv2.resize on 8-bit: INTER_LINEAR_EXACT, or INTER_LINEAR for the official
 * mode). The padded square is never built: a padded source row or two at a time is enough
 * for the separable resize. */
#include "crop.h"

#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Python keeps side an exact int; a double does so (with side * 0.5 and x1 + side exact)
 * only well below 2^53, so larger sides, which the reference could not allocate anyway, are
 * refused like too-small ones. */
#define FT_CROP_MAX_SIDE 4503599627370496.0
#define FT_CROP_MAX_CORNER 4.0e18

int ft_crop_window_for(const double box[4], double factor, double floor_px, ft_crop_window *window)
{
    const double x = box[0], y = box[1], w = box[2], h = box[3];
    /* math.ceil(max(math.sqrt(w * h), floor) * factor); a NaN root stays NaN, as in Python */
    const double root = sqrt(w * h);
    const double side = ceil((root < floor_px ? floor_px : root) * factor);
    if (!(side >= 1.0) || side > FT_CROP_MAX_SIDE) /* also NaN (w*h < 0) and infinities */
        return -1;
    /* Python round() is half to even: nearbyint under the default rounding mode. */
    const double x1 = nearbyint(x + 0.5 * w - side * 0.5);
    const double y1 = nearbyint(y + 0.5 * h - side * 0.5);
    if (!(fabs(x1) <= FT_CROP_MAX_CORNER) || !(fabs(y1) <= FT_CROP_MAX_CORNER))
        return -1;
    window->x1 = (long)x1;
    window->y1 = (long)y1;
    window->side = (long)side;
    return 0;
}

/* Python slice a[start:stop] on a dimension of length dim: bounds clamp to [0, dim]. */
static void numpy_slice(long start, long stop, long dim, long *begin, long *end)
{
    *begin = start < 0 ? 0 : (start > dim ? dim : start);
    *end = stop < 0 ? 0 : (stop > dim ? dim : stop);
    if (*end < *begin)
        *end = *begin;
}

/* Where the frame lands in the padded square along one axis: frame indices [begin, end) go to
 * square indices starting at pad. Returns 0 when the reference would fall back to all zeros. */
static int axis_layout(long origin, long side, long dim, long *pad, long *begin, long *end)
{
    const long stop = origin + side;
    const long pad_before = origin < 0 ? -origin : 0;
    /* The official arithmetic pads one extra column/row whenever the crop covers the frame's
     * last one, so that last column/row is read as zero (a 1-wide frame crops to all zeros). */
    const long pad_after = stop - dim + 1 > 0 ? stop - dim + 1 : 0;
    const long s = origin + pad_before, e = stop - pad_after;
    numpy_slice(s > 0 ? s : 0, e > 0 ? e : 0, dim, begin, end);
    *pad = pad_before;
    /* The reference's test; the size check cannot fail once the slice is non-empty. */
    return *end > *begin && (*end - *begin) + pad_before + pad_after == side;
}

/* INTER_LINEAR_EXACT tables for one axis (the crop is square, so x and y share them):
 * source index and 8-bit fixed-point weights (c0, c1), c0 + c1 = 256. */
static void linear_exact_table(int in, int out, int *offsets, uint16_t *coeffs)
{
    const double inv = (double)out / (double)in;
    const double scale = 1.0 / inv;
    for (int d = 0; d < out; d++) {
        const double f = scale * ((double)d + 0.5) - 0.5;
        const double i = floor(f);
        int offset = 0, c1 = 0;
        if (i >= 0 && in > 1) {
            if (i < (double)(in - 1)) {
                offset = (int)i;
                c1 = (int)nearbyint((f - i) * 256.0); /* round half to even */
            } else {
                offset = in - 1; /* past the last source sample: replicate it */
            }
        }
        offsets[d] = offset;
        coeffs[2 * d] = (uint16_t)(256 - c1);
        coeffs[2 * d + 1] = (uint16_t)c1;
    }
}

/* INTER_LINEAR (8-bit, OpenCV's generic fixed-point path) tables for one axis: the float
 * source coordinate, floor, and weights rounded to 11 bits each (cvRound, half to even).
 * clamp: columns clamp a coordinate outside [0, in-1] to the edge with weights (2048, 0);
 * rows keep the unclamped weights and only clamp the two row indices, which the truncating
 * vertical pass below can tell apart (measured against cv2 5.0, docs/tracker-settings.md). */
static void linear_official_table(int in, int out, int clamp, int *first, int *second, uint16_t *coeffs)
{
    const double scale = 1.0 / ((double)out / (double)in);
    for (int d = 0; d < out; d++) {
        float f = (float)(((double)d + 0.5) * scale - 0.5);
        int i = (int)floorf(f);
        f -= (float)i;
        if (clamp && i < 0) {
            f = 0.0f;
            i = 0;
        }
        if (clamp && i >= in - 1) {
            f = 0.0f;
            i = in - 1;
        }
        const int i1 = i + 1;
        first[d] = i < 0 ? 0 : (i > in - 1 ? in - 1 : i);
        if (second)
            second[d] = i1 < 0 ? 0 : (i1 > in - 1 ? in - 1 : i1);
        coeffs[2 * d] = (uint16_t)lrintf((1.0f - f) * 2048.0f);
        coeffs[2 * d + 1] = (uint16_t)lrintf(f * 2048.0f);
    }
}

static int grow(ft_crop_scratch *scratch, size_t side, size_t out)
{
    if (out > scratch->capacity_out) {
        int *offsets = realloc(scratch->offsets, out * sizeof *offsets);
        if (!offsets)
            return -1;
        scratch->offsets = offsets;
        uint16_t *coeffs = realloc(scratch->coeffs, 2 * out * sizeof *coeffs);
        if (!coeffs)
            return -1;
        scratch->coeffs = coeffs;
        int *y_rows = realloc(scratch->y_rows, 2 * out * sizeof *y_rows);
        if (!y_rows)
            return -1;
        scratch->y_rows = y_rows;
        uint16_t *y_coeffs = realloc(scratch->y_coeffs, 2 * out * sizeof *y_coeffs);
        if (!y_coeffs)
            return -1;
        scratch->y_coeffs = y_coeffs;
        uint32_t *rows = realloc(scratch->rows, 2 * out * sizeof *rows);
        if (!rows)
            return -1;
        scratch->rows = rows;
        scratch->capacity_out = out; /* only once all of them hold out entries */
    }
    if (side > scratch->capacity_side) {
        uint8_t *row = realloc(scratch->padded_row, 2 * side); /* two rows for the 2:1 area path */
        if (!row)
            return -1;
        scratch->padded_row = row;
        scratch->capacity_side = side;
    }
    return 0;
}

typedef struct {
    const uint8_t *grey;
    int width;
    long side;
    int inside;                /* 0: the reference's all-zero square (nothing to read) */
    long pad_y, row_begin, row_end, pad_x, col_begin, col_end;
} padded_view;

/* Padded row r of the square into row (side bytes). */
static void padded_source_row(const padded_view *v, long r, uint8_t *row)
{
    const long src_row = r - v->pad_y + v->row_begin;
    if (src_row < v->row_begin || src_row >= v->row_end) {
        memset(row, 0, (size_t)v->side); /* a padding row */
        return;
    }
    const long n = v->col_end - v->col_begin;
    memset(row, 0, (size_t)v->pad_x);
    memcpy(row + v->pad_x, v->grey + (size_t)src_row * (size_t)v->width + v->col_begin, (size_t)n);
    memset(row + v->pad_x + n, 0, (size_t)(v->side - v->pad_x - n));
}

/* Horizontal pass over padded row r into dst (out entries): src[o]*c0 + src[o+1]*c1. */
static void resize_row(const padded_view *v, ft_crop_scratch *s, long r, int out, uint32_t *dst)
{
    uint8_t *row = s->padded_row;
    padded_source_row(v, r, row);
    const int last = (int)v->side - 1;
    for (int d = 0; d < out; d++) {
        const int o = s->offsets[d];
        const int o1 = o < last ? o + 1 : last; /* min(o + 1, in - 1) */
        dst[d] = (uint32_t)row[o] * s->coeffs[2 * d] + (uint32_t)row[o1] * s->coeffs[2 * d + 1];
    }
}

/* cv2.resize INTER_LINEAR at exactly 2:1 is INTER_AREA's fast path: the rounded mean of each
 * 2 x 2 block. */
static void area_half(const padded_view *v, ft_crop_scratch *s, int out, uint8_t *dst)
{
    uint8_t *a = s->padded_row, *b = s->padded_row + v->side;
    for (int dy = 0; dy < out; dy++) {
        padded_source_row(v, 2L * dy, a);
        padded_source_row(v, 2L * dy + 1, b);
        uint8_t *o = dst + (size_t)dy * (size_t)out;
        for (int dx = 0; dx < out; dx++) {
            const unsigned sum = (unsigned)a[2 * dx] + a[2 * dx + 1] + b[2 * dx] + b[2 * dx + 1];
            o[dx] = (uint8_t)((sum + 2u) >> 2);
        }
    }
}

int ft_crop_sample(ft_crop_scratch *scratch, const uint8_t *grey, int width, int height,
                   const double box[4], double factor, double floor_px, int out_size, ft_resize_mode mode,
                   uint8_t *out, double *resize_factor)
{
    ft_crop_window win;
    if (width < 1 || height < 1 || out_size < 1 || ft_crop_window_for(box, factor, floor_px, &win) != 0)
        return -1; /* invalid arguments are reported like a too-small box */
    if (win.side > INT_MAX) /* the tables index the square with int */
        return -2;

    padded_view v = {.grey = grey, .width = width, .side = win.side};
    const int in_y = axis_layout(win.y1, win.side, height, &v.pad_y, &v.row_begin, &v.row_end);
    const int in_x = axis_layout(win.x1, win.side, width, &v.pad_x, &v.col_begin, &v.col_end);
    v.inside = in_y && in_x;
    const double factor_out = (double)out_size / (double)win.side; /* Python's int / int */
    if (!v.inside) { /* the crop misses the frame: the reference resizes an all-zero square */
        memset(out, 0, (size_t)out_size * (size_t)out_size);
        *resize_factor = factor_out;
        return 0;
    }

    if (grow(scratch, (size_t)win.side, (size_t)out_size) != 0)
        return -2;
    const int in = (int)win.side;
    const int official = mode == FT_RESIZE_OFFICIAL;
    *resize_factor = factor_out;
    if (official && in == 2 * out_size) {
        area_half(&v, scratch, out_size, out);
        return 0;
    }
    if (official) {
        linear_official_table(in, out_size, 1, scratch->offsets, NULL, scratch->coeffs);
        linear_official_table(in, out_size, 0, scratch->y_rows, scratch->y_rows + out_size, scratch->y_coeffs);
    } else {
        linear_exact_table(in, out_size, scratch->offsets, scratch->coeffs);
        for (int d = 0; d < out_size; d++) { /* the square's rows use the column tables */
            const int o = scratch->offsets[d];
            scratch->y_rows[d] = o;
            scratch->y_rows[out_size + d] = o + 1 < in - 1 ? o + 1 : in - 1;
            scratch->y_coeffs[2 * d] = scratch->coeffs[2 * d];
            scratch->y_coeffs[2 * d + 1] = scratch->coeffs[2 * d + 1];
        }
    }

    /* Two cached horizontal rows; consecutive output rows mostly reuse them. */
    uint32_t *slot[2] = {scratch->rows, scratch->rows + out_size};
    long held[2] = {-1, -1};
    for (int dy = 0; dy < out_size; dy++) {
        const long need[2] = {scratch->y_rows[dy], scratch->y_rows[out_size + dy]};
        const uint32_t *h[2];
        for (int k = 0; k < 2; k++) {
            int j = held[0] == need[k] ? 0 : (held[1] == need[k] ? 1 : -1);
            if (j < 0) {
                /* Overwrite a slot that this output row does not still need. */
                if (k == 0)
                    j = held[0] == need[1] ? 1 : 0;
                else
                    j = h[0] == slot[0] ? 1 : 0;
                resize_row(&v, scratch, need[k], out_size, slot[j]);
                held[j] = need[k];
            }
            h[k] = slot[j];
        }
        const uint32_t b0 = scratch->y_coeffs[2 * dy], b1 = scratch->y_coeffs[2 * dy + 1];
        uint8_t *dst = out + (size_t)dy * (size_t)out_size;
        if (official) {
            /* OpenCV's VResizeLinear for 8-bit (its SIMD and scalar code agree): each product
             * on the row value shifted right by 4, truncated by 16 bits, then rounded by 2. */
            for (int dx = 0; dx < out_size; dx++) {
                const uint32_t value = (((b0 * (h[0][dx] >> 4)) >> 16) + ((b1 * (h[1][dx] >> 4)) >> 16) + 2u) >> 2;
                dst[dx] = value > 255u ? 255u : (uint8_t)value;
            }
        } else {
            for (int dx = 0; dx < out_size; dx++) {
                const uint32_t value = (h[0][dx] * b0 + h[1][dx] * b1 + 32768u) >> 16;
                dst[dx] = value > 255u ? 255u : (uint8_t)value;
            }
        }
    }
    return 0;
}

void ft_crop_scratch_free(ft_crop_scratch *scratch)
{
    free(scratch->offsets);
    free(scratch->coeffs);
    free(scratch->y_rows);
    free(scratch->y_coeffs);
    free(scratch->rows);
    free(scratch->padded_row);
    memset(scratch, 0, sizeof *scratch);
}
