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
                     .last_on = true, .last_need_ms = NAN};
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
