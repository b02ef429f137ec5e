/* Re-detection's settings: the manifest's `redetect` section (ftedge.tracker.redetect.RedetectConfig;
 * absent in older manifests: off), each key overridable in the INI's [redetect] section and
 * `enabled` by --redetect on|off. Plain data, so config.c, manifest.c and redetect.c share it;
 * which keys a source gave travels beside it as a mask of FT_RD_* bits. */
#ifndef FTEDGE_REDETECT_SETTINGS_H
#define FTEDGE_REDETECT_SETTINGS_H

#include <stdbool.h>

typedef struct {
    bool enabled;
    int trigger;            /* the lost frame in a row that scans first */
    int per_frame;          /* verifications per scan frame (fixed mode; the most under a budget; 0: budget only) */
    int peaks;              /* detector ranks visited per scan */
    int coverage;           /* coverage cells visited per scan */
    int tophat;             /* detector window, px (odd, 3..63) */
    int min_contrast;       /* grey levels for a detector peak */
    double factor;          /* verification crop, of the last trusted size */
    double radius;          /* near area, in verification crop sides */
    double accept_presence, accept_peak;
    double size_ratio;      /* the verified box's sqrt(w h) within this factor of the trusted one */
    int confirm;            /* frames in a row a candidate must pass */
} ft_redetect_settings;

/* One bit per key, in the manifest's key order: which ones an INI file or a flag set. */
enum {
    FT_RD_ENABLED, FT_RD_TRIGGER, FT_RD_PER_FRAME, FT_RD_PEAKS, FT_RD_COVERAGE, FT_RD_TOPHAT,
    FT_RD_MIN_CONTRAST, FT_RD_FACTOR, FT_RD_RADIUS, FT_RD_ACCEPT_PRESENCE, FT_RD_ACCEPT_PEAK,
    FT_RD_SIZE_RATIO, FT_RD_CONFIRM, FT_RD_KEYS
};
#define FT_RD_ALL ((1u << FT_RD_KEYS) - 1u)

/* The detector's window and contrast where neither the manifest nor the configuration gives
 * them (automatic initialisation on an export older than re-detection): the defaults of
 * ftedge.tracker.proposals.propose. Re-detection itself has no built-in values: every key it
 * uses comes from the manifest (exports write them all) or the configuration. */
#define FT_DETECTOR_DEFAULT_WINDOW 15
#define FT_DETECTOR_DEFAULT_MIN_CONTRAST 8

/* The "redetect.<key>" names, by bit. */
static inline const char *ft_redetect_key_name(int bit)
{
    static const char *const NAMES[FT_RD_KEYS] = {
        "redetect.enabled", "redetect.trigger", "redetect.per_frame", "redetect.peaks", "redetect.coverage",
        "redetect.tophat", "redetect.min_contrast", "redetect.factor", "redetect.radius",
        "redetect.accept_presence", "redetect.accept_peak", "redetect.size_ratio", "redetect.confirm"};
    return bit >= 0 && bit < FT_RD_KEYS ? NAMES[bit] : "redetect.?";
}

/* The runtime's own limits on top of the reference's rules, so a typo cannot ask for a huge
 * allocation: more is refused with the key named. */
#define FT_RD_MAX_PER_FRAME 1000
#define FT_RD_MAX_PEAKS 10000
#define FT_RD_MAX_COVERAGE 1000000
#define FT_RD_MAX_FACTOR 100.0
#define FT_RD_MAX_RADIUS 100.0

/* dst's keys whose bit is set in given, from src. */
static inline void ft_redetect_settings_override(ft_redetect_settings *dst, const ft_redetect_settings *src,
                                                 unsigned given)
{
#define FT_RD_TAKE(bit, field) \
    if (given & (1u << (bit))) dst->field = src->field
    FT_RD_TAKE(FT_RD_ENABLED, enabled);
    FT_RD_TAKE(FT_RD_TRIGGER, trigger);
    FT_RD_TAKE(FT_RD_PER_FRAME, per_frame);
    FT_RD_TAKE(FT_RD_PEAKS, peaks);
    FT_RD_TAKE(FT_RD_COVERAGE, coverage);
    FT_RD_TAKE(FT_RD_TOPHAT, tophat);
    FT_RD_TAKE(FT_RD_MIN_CONTRAST, min_contrast);
    FT_RD_TAKE(FT_RD_FACTOR, factor);
    FT_RD_TAKE(FT_RD_RADIUS, radius);
    FT_RD_TAKE(FT_RD_ACCEPT_PRESENCE, accept_presence);
    FT_RD_TAKE(FT_RD_ACCEPT_PEAK, accept_peak);
    FT_RD_TAKE(FT_RD_SIZE_RATIO, size_ratio);
    FT_RD_TAKE(FT_RD_CONFIRM, confirm);
#undef FT_RD_TAKE
}

#endif
