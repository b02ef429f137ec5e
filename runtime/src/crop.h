/* Square crops around the target, identical to ftedge.tracker.crop.sample_target: the
 * official window arithmetic and zero padding, then OpenCV's INTER_LINEAR_EXACT resize, or
 * for the official mode OpenCV's INTER_LINEAR (8-bit, as cv2 5.0 on x86-64 computes it). */
#ifndef FTEDGE_CROP_H
#define FTEDGE_CROP_H

#include <stddef.h>
#include <stdint.h>

typedef struct {
    long x1, y1, side;
} ft_crop_window;

/* The manifest's input.resize. */
typedef enum { FT_RESIZE_EXACT, FT_RESIZE_OFFICIAL } ft_resize_mode;

/* Scratch space reused across frames (grows only when a larger crop needs it). */
typedef struct {
    int *offsets;            /* per output column: source index */
    uint16_t *coeffs;        /* per output column: two fixed-point weights */
    int *y_rows;             /* per output row: first source row [0..out), second [out..2 out) */
    uint16_t *y_coeffs;      /* per output row: two fixed-point weights */
    uint32_t *rows;          /* two horizontally resized rows */
    uint8_t *padded_row;     /* two padded source rows */
    size_t capacity_side, capacity_out;
} ft_crop_scratch;

/* (x1, y1, side) for box [x, y, w, h] at factor, cut as if sqrt(w h) were at least floor_px
 * (the manifest's input.search.floor; 0: the official crop); -1 when the side would be < 1. */
int ft_crop_window_for(const double box[4], double factor, double floor_px, ft_crop_window *window);

/* grey: width x height 8-bit image (tightly packed). out: out_size x out_size bytes.
 * *resize_factor = out_size / side. Returns 0, -1 for a too-small box, -2 out of memory. */
int ft_crop_sample(ft_crop_scratch *scratch, const uint8_t *grey, int width, int height,
                   const double box[4], double factor, double floor_px, int out_size, ft_resize_mode mode,
                   uint8_t *out, double *resize_factor);

void ft_crop_scratch_free(ft_crop_scratch *scratch);

#endif
