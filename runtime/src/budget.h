/* When to run the optional ATM graph under a per-frame latency budget.
 *
 * ATM's cost is estimated like TCP's retransmission timer (RFC 6298): a smoothed mean plus
 * four smoothed mean deviations, so a noisy cost is budgeted near its high percentiles. In
 * auto mode ATM runs when the time already spent on the frame (capture to now) plus that
 * estimate fits the budget; once switched off it comes back only with `hysteresis_ms` to
 * spare, so a frame time hovering at the budget does not make it flap. While ATM is off its
 * deviation decays (a stale estimate should not keep it off forever), so it is retried and
 * re-measured after a while, and kept if it fits.
 *
 * Re-detection (redetect.h) on a scan frame: ATM is not run, and in auto mode the frame's spare
 * time goes to verifications, one at a time, each only while the time spent on the frame plus
 * the estimate of one verification (the same estimator, seeded by the warm-up's SRA time) — and
 * of the frame's detector pass when that verification needs it (seeded by a pass on the first
 * frame) — fits the budget; a scan frame that could fit none lets both deviations decay as
 * ATM's does. Outside auto mode (no budget in force) a scan frame runs exactly the
 * manifest's per_frame. */
#ifndef FTEDGE_BUDGET_H
#define FTEDGE_BUDGET_H

#include <stdbool.h>
#include <stdint.h>

#include "modes.h"

typedef struct {
    ft_atm_mode mode;
    double budget_ms, hysteresis_ms;
    bool have_estimate;
    double mean_ms, deviation_ms;   /* smoothed ATM cost and its mean deviation */
    bool last_on;                   /* the previous decision (for the hysteresis) */
    double last_need_ms;            /* what the last auto decision needed to fit; NaN otherwise */
    uint64_t frames, atm_frames, misses, switches;
    /* re-detection's verifications and its full-frame detector pass (auto mode) */
    bool have_verify_estimate, have_detect_estimate;
    double verify_mean_ms, verify_deviation_ms, detect_mean_ms, detect_deviation_ms;
    double last_verify_need_ms;     /* what the frame's last verification decision needed; NaN: none */
} ft_budget;

void ft_budget_init(ft_budget *budget, ft_atm_mode mode, double budget_ms, double hysteresis_ms);
/* Starts the estimate from a measured warm-up run (instead of learning on the first frame). */
void ft_budget_seed(ft_budget *budget, double atm_ms);
/* The running estimate of ATM's cost (0 until measured once). */
double ft_budget_estimate_ms(const ft_budget *budget);
/* Decide for this frame, given the milliseconds already spent on it. */
bool ft_budget_decide(ft_budget *budget, double elapsed_ms);
/* After the frame: whether ATM ran and what it cost, and the frame's capture-to-result time. */
void ft_budget_record(ft_budget *budget, bool atm_ran, double atm_ms, double frame_ms);

/* Whether a budget decides the verifications of a scan frame (auto mode), else per_frame does. */
bool ft_budget_limits_verifications(const ft_budget *budget);
/* Seeds the verification estimate from the warm-up's SRA time (a verification is an SRA run),
 * the detector's from a measured pass. */
void ft_budget_seed_verify(ft_budget *budget, double sra_ms);
void ft_budget_seed_detect(ft_budget *budget, double detect_ms);
double ft_budget_verify_estimate_ms(const ft_budget *budget);
double ft_budget_detect_estimate_ms(const ft_budget *budget);
/* Auto mode: whether one more verification (with the detector pass first when with_detector)
 * fits after elapsed_ms (capture to now); sets last_verify_need_ms. Other modes: true. */
bool ft_budget_verify_fits(ft_budget *budget, double elapsed_ms, bool with_detector);
/* A verification, a detector pass took ms. */
void ft_budget_record_verify(ft_budget *budget, double ms);
void ft_budget_record_detect(ft_budget *budget, double ms);
/* A scan frame on which no verification fitted: the deviations decay (a stale estimate is retried). */
void ft_budget_verify_idle(ft_budget *budget);

#endif
