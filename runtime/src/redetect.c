/* Re-detection's state machine, in the reference's order of operations (redetect.h). */
#include "redetect.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "crop.h"
#include "proposals.h"

typedef struct {
    double x, y;
    int d2, j, i; /* the sort key: distance^2 in grid steps, then row-major */
} cell_t;

struct ft_redetect {
    ft_redetect_settings s;
    double search_floor;
    ft_proposals *detector;       /* borrowed */
    ft_proposal *proposals;       /* this frame's, room for s.peaks */
    int n_proposals;
    bool have_proposals;          /* computed on this frame */
    cell_t *cells;                /* this lost period's coverage order */
    size_t n_cells, cells_capacity;
    ft_verification *verified;    /* this frame's verifications */
    int n_verified, verified_capacity;

    /* carried between frames (the reference's RedetectState) */
    uint64_t lost_run;            /* consecutive frames called lost */
    int rank;                     /* next candidate of the scan: < peaks a detector rank, then a cell */
    uint64_t coverage_next;       /* next cell of the coverage order */
    bool have_pending;
    ft_verification pending;
    int passes;                   /* consecutive frames the pending candidate passed */
    double trusted[4];            /* the last box not called lost */

    /* this frame */
    ft_redetect_state state;
    bool done;                    /* the scan had nothing more to visit */
    bool have_best, accepted_now;
    ft_verification best;

    ft_redetect_totals totals;
};

ft_redetect *ft_redetect_new(const ft_redetect_settings *s, double search_floor, ft_proposals *detector,
                             char *err, size_t err_len)
{
    ft_redetect *rd = calloc(1, sizeof *rd);
    if (!rd) goto oom;
    rd->s = *s;
    rd->search_floor = search_floor;
    rd->detector = detector;
    /* the grid's extent is fixed by the radius: (2 reach + 1)^2 cells at most */
    size_t side = 2 * (size_t)floor(s->radius * 2 + 1e-9) + 1;
    rd->cells_capacity = side * side;
    rd->cells = malloc(rd->cells_capacity * sizeof *rd->cells);
    rd->proposals = malloc((size_t)(s->peaks > 0 ? s->peaks : 1) * sizeof *rd->proposals);
    rd->verified_capacity = s->per_frame > 0 ? s->per_frame : 8;
    rd->verified = malloc((size_t)rd->verified_capacity * sizeof *rd->verified);
    if (!rd->detector || !rd->cells || !rd->proposals || !rd->verified) goto oom;
    rd->state = FT_RD_STATE_IDLE;
    return rd;
oom:
    snprintf(err, err_len, "out of memory for re-detection");
    ft_redetect_free(rd);
    return NULL;
}

void ft_redetect_free(ft_redetect *rd)
{
    if (!rd) return;
    free(rd->cells);
    free(rd->proposals);
    free(rd->verified);
    free(rd);
}

void ft_redetect_start(ft_redetect *rd, const double box[4])
{
    rd->lost_run = 0;
    rd->rank = 0;
    rd->coverage_next = 0;
    rd->have_pending = false;
    rd->passes = 0;
    memcpy(rd->trusted, box, sizeof rd->trusted);
    rd->n_cells = 0;
    rd->n_verified = 0;
    rd->state = FT_RD_STATE_IDLE;
    rd->accepted_now = false;
}

bool ft_redetect_scanning(const ft_redetect *rd) { return rd->lost_run >= (uint64_t)rd->s.trigger; }

static void centre_of(const double box[4], double centre[2])
{
    centre[0] = box[0] + 0.5 * box[2];
    centre[1] = box[1] + 0.5 * box[3];
}

/* verification_side: the crop side at factor of the trusted box (its floor applied). */
static double verification_side(const ft_redetect *rd)
{
    ft_crop_window win;
    if (ft_crop_window_for(rd->trusted, rd->s.factor, rd->search_floor, &win)) return 1.0; /* never: w, h >= 1 */
    return (double)win.side;
}

static int cell_order(const void *pa, const void *pb)
{
    const cell_t *a = pa, *b = pb;
    if (a->d2 != b->d2) return a->d2 < b->d2 ? -1 : 1;
    if (a->j != b->j) return a->j < b->j ? -1 : 1;
    return (a->i > b->i) - (a->i < b->i);
}

/* coverage_cells: every half crop side from the trusted centre, those inside the frame and
 * within radius sides (Chebyshev), nearest first, ties row-major; the centre always counts. */
static void coverage_cells(ft_redetect *rd, int width, int height)
{
    double centre[2];
    centre_of(rd->trusted, centre);
    const double step = 0.5 * verification_side(rd);
    const int reach = (int)floor(rd->s.radius * 2 + 1e-9);
    rd->n_cells = 0;
    for (int j = -reach; j <= reach; j++)
        for (int i = -reach; i <= reach; i++) {
            double x = centre[0] + (double)i * step, y = centre[1] + (double)j * step;
            if ((i == 0 && j == 0) || (0 <= x && x < (double)width && 0 <= y && y < (double)height))
                rd->cells[rd->n_cells++] = (cell_t){x, y, i * i + j * j, j, i};
        }
    qsort(rd->cells, rd->n_cells, sizeof *rd->cells, cell_order);
}

bool ft_redetect_begin(ft_redetect *rd, const ft_track_result *r, int width, int height)
{
    rd->n_verified = 0;
    rd->have_proposals = false;
    rd->have_best = false;
    rd->accepted_now = false;
    rd->done = false;
    if (!r->absent) {
        rd->lost_run = 0;
        rd->rank = 0;
        rd->have_pending = false;
        rd->passes = 0;
        memcpy(rd->trusted, r->box, sizeof rd->trusted);
        rd->state = FT_RD_STATE_IDLE;
        return false;
    }
    rd->lost_run++;
    if (rd->lost_run < (uint64_t)rd->s.trigger) {
        rd->state = FT_RD_STATE_WAIT;
        return false;
    }
    if (rd->lost_run == (uint64_t)rd->s.trigger) { /* a new lost period: coverage from the trusted box */
        rd->rank = 0;
        rd->coverage_next = 0;
        coverage_cells(rd, width, height);
    }
    rd->state = FT_RD_STATE_SCAN;
    rd->totals.scan_frames++;
    return true;
}

/* This frame's proposals, near the trusted box first (once a frame). */
static int detect(ft_redetect *rd, ft_tracker *t)
{
    const ft_redetect_settings *s = &rd->s;
    int w, h;
    const uint8_t *grey = ft_tracker_full_grey(t, &w, &h);
    double near[2];
    centre_of(rd->trusted, near);
    int n = ft_proposals_find(rd->detector, grey, w, h, s->tophat, s->min_contrast, near,
                              s->radius * verification_side(rd), s->peaks, rd->proposals);
    if (n == -1) return -1;
    rd->n_proposals = n < 0 ? 0 : n;
    rd->have_proposals = true;
    return 0;
}

bool ft_redetect_needs_detector(const ft_redetect *rd)
{
    if (rd->state != FT_RD_STATE_SCAN || rd->done || rd->have_proposals) return false;
    if (rd->n_verified == 0 && rd->have_pending) return false; /* the confirmation comes first */
    return rd->rank < rd->s.peaks; /* a rank of the scan (a wrap lands on rank 0, also one) */
}

int ft_redetect_detect(ft_redetect *rd, ft_tracker *t, char *err, size_t err_len)
{
    if (rd->have_proposals) return 0;
    if (detect(rd, t) == 0) return 0;
    snprintf(err, err_len, "out of memory for the re-detection proposals");
    return -1;
}

/* The scan's next candidate (_next_candidate): 1 with centre and kind, 0 when there is none,
 * -1 when the detector ran out of memory. */
static int next_candidate(ft_redetect *rd, ft_tracker *t, double centre[2], char *kind)
{
    const ft_redetect_settings *s = &rd->s;
    for (int wrap = 0; wrap < 2; wrap++) { /* at most one wrap to a new scan */
        if (rd->rank == 0) rd->totals.scans++;
        if (rd->rank < s->peaks) {
            if (!rd->have_proposals && detect(rd, t)) return -1;
            if (rd->rank < rd->n_proposals) {
                const ft_proposal *p = &rd->proposals[rd->rank++];
                centre[0] = (double)p->x + 0.5;
                centre[1] = (double)p->y + 0.5;
                *kind = 'p';
                return 1;
            }
            rd->rank = s->peaks; /* fewer peaks than ranks: on to the cells */
        }
        if (rd->rank < s->peaks + s->coverage && rd->n_cells > 0) { /* cells: computed when the scan began */
            const cell_t *cell = &rd->cells[rd->coverage_next % rd->n_cells];
            rd->coverage_next++;
            rd->rank++;
            if (rd->rank >= s->peaks + s->coverage) rd->rank = 0;
            centre[0] = cell->x;
            centre[1] = cell->y;
            *kind = 'c';
            return 1;
        }
        rd->rank = 0;
    }
    return 0;
}

static bool box_size_ok(const double box[4], const double trusted[4], double ratio)
{
    double size = sqrt(box[2] * box[3]), ref = sqrt(trusted[2] * trusted[3]);
    return ref / ratio <= size && size <= ref * ratio;
}

/* verify: SRA on the crop centred on centre at factor of the trusted size, Hann off. */
static int verify(ft_redetect *rd, ft_tracker *t, const double centre[2], char kind, ft_verification *v, char *err,
                  size_t err_len)
{
    const ft_redetect_settings *s = &rd->s;
    const double w = rd->trusted[2], h = rd->trusted[3];
    const double around[4] = {centre[0] - 0.5 * w, centre[1] - 0.5 * h, w, h};
    memset(v, 0, sizeof *v);
    if (ft_tracker_verify(t, around, s->factor, v->box, &v->presence, &v->peak, err, err_len)) return -1;
    v->centre[0] = centre[0];
    v->centre[1] = centre[1];
    v->kind = kind;
    v->passed = v->presence >= s->accept_presence && (double)v->peak >= s->accept_peak &&
                box_size_ok(v->box, rd->trusted, s->size_ratio);
    return 0;
}

int ft_redetect_step(ft_redetect *rd, ft_tracker *t, char *err, size_t err_len)
{
    if (rd->state != FT_RD_STATE_SCAN || rd->done) return 0;
    if (rd->n_verified == rd->verified_capacity) { /* budget-only (per_frame 0): grows while it runs */
        int grown = 2 * rd->verified_capacity;
        ft_verification *p = realloc(rd->verified, (size_t)grown * sizeof *p);
        if (!p) {
            snprintf(err, err_len, "out of memory for re-detection");
            return -1;
        }
        rd->verified = p;
        rd->verified_capacity = grown;
    }
    ft_verification *v = &rd->verified[rd->n_verified];
    if (rd->n_verified == 0 && rd->have_pending) { /* the pending candidate again, at its own box */
        double centre[2];
        centre_of(rd->pending.box, centre);
        if (verify(rd, t, centre, 'f', v, err, err_len)) return -1;
        if (v->passed) {
            rd->pending = *v;
            rd->passes++;
        } else {
            rd->have_pending = false;
            rd->passes = 0;
        }
    } else {
        double centre[2];
        char kind;
        int found = next_candidate(rd, t, centre, &kind);
        if (found < 0) {
            snprintf(err, err_len, "out of memory for the re-detection proposals");
            return -1;
        }
        if (found == 0) {
            rd->done = true;
            return 0;
        }
        if (verify(rd, t, centre, kind, v, err, err_len)) return -1;
        if (v->passed && (!rd->have_best || v->peak > rd->best.peak)) {
            rd->best = *v;
            rd->have_best = true;
        }
    }
    rd->n_verified++;
    rd->totals.verifications++;
    return 1;
}

void ft_redetect_end(ft_redetect *rd, ft_tracker *t, ft_track_result *r)
{
    if (rd->state != FT_RD_STATE_SCAN) return;
    ft_verification accept;
    bool have = false;
    if (rd->have_pending && rd->passes >= rd->s.confirm) {
        accept = rd->pending;
        have = true;
    } else if (rd->have_best && !rd->have_pending) {
        rd->pending = rd->best;
        rd->have_pending = true;
        rd->passes = 1;
        if (rd->s.confirm <= 1) {
            accept = rd->best;
            have = true;
        }
    }
    if (!have) return;
    ft_tracker_resume(t, accept.box);
    rd->lost_run = 0;
    rd->rank = 0;
    rd->have_pending = false;
    rd->passes = 0;
    memcpy(rd->trusted, accept.box, sizeof rd->trusted);
    rd->totals.accepted++;
    rd->accepted_now = true;
    memcpy(r->box, accept.box, sizeof r->box);
    r->presence = accept.presence;
    r->peak_score = accept.peak;
    r->absent = false;
}

void ft_redetect_frame_info(const ft_redetect *rd, ft_redetect_frame *f)
{
    *f = (ft_redetect_frame){.state = rd->state, .verified = rd->n_verified, .accepted = rd->accepted_now,
                             .verifications = rd->verified};
}

void ft_redetect_get_totals(const ft_redetect *rd, ft_redetect_totals *totals) { *totals = rd->totals; }

const char *ft_redetect_state_name(ft_redetect_state state)
{
    switch (state) {
    case FT_RD_STATE_IDLE: return "idle";
    case FT_RD_STATE_WAIT: return "wait";
    case FT_RD_STATE_SCAN: return "scan";
    default: return "off";
    }
}
