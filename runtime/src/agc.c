/* Percentile AGC, bit-exact with ftedge.tracker.agc.PercentileAgc (numpy 2 float32 semantics). */
#include "agc.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define FT_AGC_BINS 65536

void ft_agc_config_defaults(ft_agc_config *config)
{
    config->low_percent = 1.0;
    config->high_percent = 99.0;
    config->smoothing = 0.9;
    config->min_span = 32.0;
}

int ft_agc_init(ft_agc *agc, const ft_agc_config *config)
{
    memset(agc, 0, sizeof *agc);
    if (config)
        agc->config = *config;
    else
        ft_agc_config_defaults(&agc->config);
    agc->histogram = calloc(FT_AGC_BINS, sizeof *agc->histogram);
    agc->lut = malloc(FT_AGC_BINS);
    if (!agc->histogram || !agc->lut) {
        ft_agc_free(agc);
        return -1;
    }
    return 0;
}

void ft_agc_reset(ft_agc *agc)
{
    agc->have_limits = false;
    agc->low = agc->high = 0.0;
}

void ft_agc_free(ft_agc *agc)
{
    free(agc->histogram);
    free(agc->lut);
    agc->histogram = NULL;
    agc->lut = NULL;
    agc->have_limits = false;
}

/* Python: target = max(p / 100 * N, 1.0); np.searchsorted(cumsum, target, "left"), i.e. the
 * first bin whose cumulative count reaches the target, compared in double as numpy does.
 * No bin reaching it (p > 100, NaN, empty frame) gives 65536, as searchsorted does. */
static void two_percentiles(const uint32_t *histogram, long first, uint64_t total, double p_low,
                            double p_high, double *low, double *high)
{
    double t_low = p_low / 100.0 * (double)total;
    double t_high = p_high / 100.0 * (double)total;
    if (1.0 > t_low)
        t_low = 1.0;
    if (1.0 > t_high)
        t_high = 1.0;
    long i_low = -1, i_high = -1;
    uint64_t cumulative = 0;
    for (long i = first; i < FT_AGC_BINS && (i_low < 0 || i_high < 0); i++) {
        cumulative += histogram[i];
        if (i_low < 0 && (double)cumulative >= t_low)
            i_low = i;
        if (i_high < 0 && (double)cumulative >= t_high)
            i_high = i;
    }
    *low = (double)(i_low < 0 ? FT_AGC_BINS : i_low);
    *high = (double)(i_high < 0 ? FT_AGC_BINS : i_high);
}

static uint16_t sample16(const uint8_t *row, size_t x)
{
    uint16_t v;
    memcpy(&v, row + 2 * x, sizeof v); /* rows need not be 2-byte aligned */
    return v;
}

void ft_agc_analyse(ft_agc *agc, const ft_frame *frame)
{
    const size_t w = frame->width > 0 ? (size_t)frame->width : 0;
    const size_t h = frame->height > 0 ? (size_t)frame->height : 0;
    if (frame->bits != 16) /* the reference returns 8-bit frames untouched, limits too */
        return;

    /* Only the bins between the frame's extremes are touched (bins below the minimum are
     * empty, so the cumulative scan may start there); they are cleared again afterwards. */
    for (size_t y = 0; y < h; y++) {
        const uint8_t *row = frame->data + y * frame->stride;
        for (size_t x = 0; x < w; x++) agc->histogram[sample16(row, x)]++;
    }
    /* The extremes from the histogram's ends: cheaper than tracking them per pixel, which
     * keeps the pixel loop from vectorising (measured 0.38 ms vs 0.13 ms for 640x512). */
    uint32_t vmin = 0, vmax = FT_AGC_BINS - 1;
    while (vmin < vmax && agc->histogram[vmin] == 0) vmin++;
    while (vmax > vmin && agc->histogram[vmax] == 0) vmax--;
    if (w * h == 0) vmin = vmax = 0;
    const ft_agc_config *cfg = &agc->config;
    double lo, hi;
    two_percentiles(agc->histogram, vmin, (uint64_t)w * h, cfg->low_percent, cfg->high_percent, &lo, &hi);
    memset(agc->histogram + vmin, 0, ((size_t)vmax - vmin + 1) * sizeof *agc->histogram);
    if (agc->have_limits) { /* same operation order as the Python, all in double */
        const double a = cfg->smoothing;
        lo = a * agc->low + (1 - a) * lo;
        hi = a * agc->high + (1 - a) * hi;
    }
    agc->low = lo;
    agc->high = hi;
    agc->have_limits = true;

    double span = hi - lo;
    if (cfg->min_span > span) /* Python's max(span, min_span) keeps span unless min_span > it */
        span = cfg->min_span;
    /* numpy: (float32(v) - float32(lo)) * float32(255/span), then floor(x + 0.5) in float32
     * (the Python 0.5 is a weak scalar under NEP 50) and clip to 0..255. The stretch depends
     * on the value alone: a table over the frame's value range costs (max - min) evaluations
     * instead of one per pixel, with the same float32 arithmetic. */
    const float lo32 = (float)lo;
    const float scale32 = (float)(255.0 / span);
    for (uint32_t value = vmin; value <= vmax; value++) {
        float scaled = ((float)value - lo32) * scale32;
        float v = floorf(scaled + 0.5f);
        agc->lut[value] = v > 0.0f ? (v < 255.0f ? (uint8_t)v : 255) : 0; /* NaN -> 0 like astype */
    }
}

void ft_agc_map(const ft_agc *agc, const ft_frame *frame, int x0, int y0, int x1, int y1, uint8_t *out)
{
    const size_t w = frame->width > 0 ? (size_t)frame->width : 0;
    x0 = x0 < 0 ? 0 : x0;
    y0 = y0 < 0 ? 0 : y0;
    x1 = x1 > frame->width ? frame->width : x1;
    y1 = y1 > frame->height ? frame->height : y1;
    if (x1 <= x0 || y1 <= y0) return;
    for (int y = y0; y < y1; y++) {
        const uint8_t *row = frame->data + (size_t)y * frame->stride;
        uint8_t *dst = out + (size_t)y * w;
        if (frame->bits == 8) {
            memcpy(dst + x0, row + x0, (size_t)(x1 - x0));
        } else if (frame->bits == 16) {
            for (int x = x0; x < x1; x++) dst[x] = agc->lut[sample16(row, (size_t)x)];
        } else { /* the reference refuses other depths; never leave garbage */
            memset(dst + x0, 0, (size_t)(x1 - x0));
        }
    }
}

void ft_agc_apply(ft_agc *agc, const ft_frame *frame, uint8_t *out)
{
    ft_agc_analyse(agc, frame);
    ft_agc_map(agc, frame, 0, 0, frame->width, frame->height, out);
}
