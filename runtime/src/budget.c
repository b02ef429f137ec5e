#include "budget.h"

#include <math.h>

/* RFC 6298's gains: 1/8 for the mean, 1/4 for the deviation; K = 4. */
#define GAIN_MEAN 0.125
#define GAIN_DEVIATION 0.25
#define DEVIATIONS 4.0
/* Per frame with ATM off, the deviation shrinks by 2 %: about 35 frames halve it. */
#define IDLE_DECAY 0.98
/* A warm-up run is one sample: start the deviation at a tenth of it. */
#define SEED_DEVIATION 0.1

void ft_budget_init(ft_budget *b, ft_atm_mode mode, double budget_ms, double hysteresis_ms)
{
    *b = (ft_budget){.mode = mode, .budget_ms = budget_ms, .hysteresis_ms = hysteresis_ms,
                     .last_on = true, .last_need_ms = NAN, .last_verify_need_ms = NAN};
}

void ft_budget_seed(ft_budget *b, double atm_ms)
{
    b->mean_ms = atm_ms;
    b->deviation_ms = SEED_DEVIATION * atm_ms;
    b->have_estimate = true;
}

double ft_budget_estimate_ms(const ft_budget *b)
{
    return b->have_estimate ? b->mean_ms + DEVIATIONS * b->deviation_ms : 0.0;
}

bool ft_budget_decide(ft_budget *b, double elapsed_ms)
{
    bool on;
    b->last_need_ms = NAN;
    switch (b->mode) {
    case FT_ATM_OFF: on = false; break;
    case FT_ATM_ON: on = true; break;
    default: {
        /* Unmeasured, ATM is tried once: the only way to learn its cost on this board. */
        double need = elapsed_ms + ft_budget_estimate_ms(b) + (b->last_on ? 0.0 : b->hysteresis_ms);
        on = need <= b->budget_ms;
        b->last_need_ms = need;
    }
    }
    if (!on && b->mode == FT_ATM_AUTO) b->deviation_ms *= IDLE_DECAY;
    if (on != b->last_on) b->switches++;
    b->last_on = on;
    return on;
}

void ft_budget_record(ft_budget *b, bool atm_ran, double atm_ms, double frame_ms)
{
    b->frames++;
    if (frame_ms > b->budget_ms) b->misses++;
    if (!atm_ran) return;
    b->atm_frames++;
    if (!b->have_estimate) {
        b->mean_ms = atm_ms;
        b->deviation_ms = atm_ms / 2.0;
        b->have_estimate = true;
        return;
    }
    b->deviation_ms += GAIN_DEVIATION * (fabs(atm_ms - b->mean_ms) - b->deviation_ms);
    b->mean_ms += GAIN_MEAN * (atm_ms - b->mean_ms);
}

bool ft_budget_limits_verifications(const ft_budget *b) { return b->mode == FT_ATM_AUTO; }

/* The RFC 6298 estimator of a cost (mean + 4 mean deviations), as ATM's. */
static void seed(bool *have, double *mean, double *deviation, double ms)
{
    *mean = ms;
    *deviation = SEED_DEVIATION * ms;
    *have = true;
}

static double estimate(bool have, double mean, double deviation)
{
    return have ? mean + DEVIATIONS * deviation : 0.0;
}

static void learn(bool *have, double *mean, double *deviation, double ms)
{
    if (!*have) { /* unmeasured: the first measurement, with a wide deviation */
        *mean = ms;
        *deviation = ms / 2.0;
        *have = true;
        return;
    }
    *deviation += GAIN_DEVIATION * (fabs(ms - *mean) - *deviation);
    *mean += GAIN_MEAN * (ms - *mean);
}

void ft_budget_seed_verify(ft_budget *b, double sra_ms)
{
    seed(&b->have_verify_estimate, &b->verify_mean_ms, &b->verify_deviation_ms, sra_ms);
}

void ft_budget_seed_detect(ft_budget *b, double detect_ms)
{
    seed(&b->have_detect_estimate, &b->detect_mean_ms, &b->detect_deviation_ms, detect_ms);
}

double ft_budget_verify_estimate_ms(const ft_budget *b)
{
    return estimate(b->have_verify_estimate, b->verify_mean_ms, b->verify_deviation_ms);
}

double ft_budget_detect_estimate_ms(const ft_budget *b)
{
    return estimate(b->have_detect_estimate, b->detect_mean_ms, b->detect_deviation_ms);
}

bool ft_budget_verify_fits(ft_budget *b, double elapsed_ms, bool with_detector)
{
    if (!ft_budget_limits_verifications(b)) return true;
    b->last_verify_need_ms = elapsed_ms + ft_budget_verify_estimate_ms(b) +
                             (with_detector ? ft_budget_detect_estimate_ms(b) : 0.0);
    return b->last_verify_need_ms <= b->budget_ms;
}

void ft_budget_record_verify(ft_budget *b, double ms)
{
    learn(&b->have_verify_estimate, &b->verify_mean_ms, &b->verify_deviation_ms, ms);
}

void ft_budget_record_detect(ft_budget *b, double ms)
{
    learn(&b->have_detect_estimate, &b->detect_mean_ms, &b->detect_deviation_ms, ms);
}

void ft_budget_verify_idle(ft_budget *b)
{
    b->verify_deviation_ms *= IDLE_DECAY;
    b->detect_deviation_ms *= IDLE_DECAY;
}
