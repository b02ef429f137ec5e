/* When to run the optional ATM graph under a per-frame latency budget.
 *
 * ATM's cost is estimated like TCP's retransmission timer (RFC 6298): a smoothed mean plus
 * four smoothed mean deviations, so a noisy cost is budgeted near its high percentiles. In
 * auto mode ATM runs when the time already spent on the frame (capture to now) plus that
 * estimate fits the budget; once switched off it comes back only with `hysteresis_ms` to
 * spare, so a frame time hovering at the budget does not make it flap. While ATM is off its
 * deviation decays (a stale estimate should not keep it off forever), so it is retried and
 * re-measured after a while, and kept if it fits. */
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

#endif
