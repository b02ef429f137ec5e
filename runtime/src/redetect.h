/* Re-detection: getting the target back after SRA has lost it, decision for decision as
 * ftedge.tracker.core.ReferenceTracker.after_frame / _next_candidate / verify (docs/runtime.md,
 * "Re-detection"; docs/tracker-settings.md).
 *
 * The frame on which SRA's run of frames called lost reaches `trigger`, and every lost frame
 * after it, is a scan frame (trigger 2: the second lost frame in a row scans). A scan visits, one verification at a time, the ranks 0..peaks-1 of the full-frame
 * detector's proposals (proposals.h, near the last trusted box first, recomputed on each scan
 * frame that needs one), then `coverage` cells of a grid around the last trusted box (computed
 * once per lost period), then the next scan starts. A verification is an SRA run on a crop
 * centred on the candidate at `factor` of the last trusted size, Hann window off, no ATM mask
 * (ft_tracker_verify). A pass (presence >= accept_presence, peak >= accept_peak, size within
 * size_ratio of the trusted box) is pending until it passed `confirm` frames in a row (re-verified
 * at its own box, as the frame's first verification); among a frame's passes the highest peak
 * wins. An accepted candidate becomes the frame's result and tracking resumes from it.
 *
 * A frame in three calls, so the caller decides how many verifications fit (budget.h):
 * ft_redetect_begin after ft_tracker_finish, ft_redetect_step per verification, ft_redetect_end. */
#ifndef FTEDGE_REDETECT_H
#define FTEDGE_REDETECT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "proposals.h"
#include "redetect_settings.h"
#include "tracker.h"

typedef enum {
    FT_RD_STATE_OFF,   /* re-detection disabled */
    FT_RD_STATE_IDLE,  /* not lost (or no target) */
    FT_RD_STATE_WAIT,  /* lost, fewer than trigger frames in a row */
    FT_RD_STATE_SCAN   /* a scan frame: re-detection had the frame (verified may still be 0 under a budget) */
} ft_redetect_state;

typedef struct {
    double centre[2];       /* where the crop was centred */
    char kind;              /* 'p' a detector peak, 'c' a coverage cell, 'f' confirming the pending one */
    double presence;
    float peak;
    double box[4];          /* the decoded, clipped box */
    bool passed;
} ft_verification;

/* What a frame did, for the report and the view (valid until the next ft_redetect_begin). */
typedef struct {
    ft_redetect_state state;
    int verified;
    bool accepted;
    const ft_verification *verifications;  /* verified of them, in order */
} ft_redetect_frame;

typedef struct {
    uint64_t scans;          /* scans started (the reference's RedetectState.scans, over the run) */
    uint64_t accepted;
    uint64_t scan_frames;
    uint64_t verifications;
} ft_redetect_totals;

typedef struct ft_redetect ft_redetect;

/* settings: checked (ft_redetect_settings_check) and enabled. search_floor: the manifest's
 * input.search.floor (crops and the coverage grid's spacing). detector: the full-frame detector
 * automatic initialisation uses too (borrowed: freed by the caller, after this). NULL + message
 * when out of memory. */
ft_redetect *ft_redetect_new(const ft_redetect_settings *settings, double search_floor, ft_proposals *detector,
                             char *err, size_t err_len);

/* A new target: box is the last trusted one; the scan state starts afresh (totals are kept). */
void ft_redetect_start(ft_redetect *rd, const double box[4]);

/* Whether a scan is under way as the next frame starts (lost for at least trigger frames): on
 * such a frame ATM is not run. */
bool ft_redetect_scanning(const ft_redetect *rd);

/* After ft_tracker_finish: counts the lost run; true when this is a scan frame. */
bool ft_redetect_begin(ft_redetect *rd, const ft_track_result *result, int width, int height);

/* Whether the next ft_redetect_step needs this frame's detector pass first (the scan is at a
 * detector rank and the frame's proposals are not computed yet), so a budget can count its cost;
 * ft_redetect_detect runs it (0, or -1 out of memory); a step runs it itself when needed. */
bool ft_redetect_needs_detector(const ft_redetect *rd);
int ft_redetect_detect(ft_redetect *rd, ft_tracker *tracker, char *err, size_t err_len);

/* One verification on a scan frame: 1 when one ran, 0 when the scan has nothing (more) to visit
 * this frame, -1 on an error (err set). */
int ft_redetect_step(ft_redetect *rd, ft_tracker *tracker, char *err, size_t err_len);

/* Ends a scan frame: accepts a candidate when one qualifies, in which case result becomes its
 * box, presence and peak (absent false) and the tracker resumes from it. */
void ft_redetect_end(ft_redetect *rd, ft_tracker *tracker, ft_track_result *result);

void ft_redetect_frame_info(const ft_redetect *rd, ft_redetect_frame *frame);
void ft_redetect_get_totals(const ft_redetect *rd, ft_redetect_totals *totals);
const char *ft_redetect_state_name(ft_redetect_state state);

void ft_redetect_free(ft_redetect *rd);

#endif
