/* Automatic gain control, 16-bit counts -> 8-bit, identical to ftedge.tracker.agc.PercentileAgc:
 * percentiles read off the exact 16-bit histogram, limits smoothed over time. */
#ifndef FTEDGE_AGC_H
#define FTEDGE_AGC_H

#include <stdbool.h>
#include <stdint.h>

#include "frame.h"

typedef struct {
    double low_percent, high_percent; /* default 1, 99 */
    double smoothing;                 /* weight of the previous limits, default 0.9 */
    double min_span;                  /* counts, default 32 */
} ft_agc_config;

typedef struct {
    ft_agc_config config;
    bool have_limits;
    double low, high;                 /* the smoothed limits of the last frame */
    uint32_t *histogram;              /* 65536 bins, allocated once, all zero between frames */
    uint8_t *lut;                     /* 65536 entries: the stretch per 16-bit value */
} ft_agc;

void ft_agc_config_defaults(ft_agc_config *config);
int ft_agc_init(ft_agc *agc, const ft_agc_config *config); /* 0, or -1 out of memory */
void ft_agc_reset(ft_agc *agc);                                /* forget the limits */
/* frame (8 or 16 bits) -> out (width*height bytes, tightly packed). 8-bit frames are copied. */
void ft_agc_apply(ft_agc *agc, const ft_frame *frame, uint8_t *out);
/* The same in two steps, so only the pixels a crop reads need mapping: the frame's histogram,
 * limits and value table, then the rectangle [x0, x1) x [y0, y1) into out (frame-sized,
 * tightly packed; the rest of out is left alone). */
void ft_agc_analyse(ft_agc *agc, const ft_frame *frame);
void ft_agc_map(const ft_agc *agc, const ft_frame *frame, int x0, int y0, int x1, int y1, uint8_t *out);
void ft_agc_free(ft_agc *agc);

#endif
