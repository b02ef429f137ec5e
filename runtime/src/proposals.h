/* The full-frame detector that re-detection and automatic initialisation share: where a small
 * hot or cold target may be in a whole 8-bit frame. Bit-exact with
 * ftedge.tracker.proposals.propose (the same integers, the same double divisions, the same
 * order), so both rank the same peaks in the same order:
 *   1. s = the 3 x 3 sum of each pixel (edge pixels repeated);
 *   2. white = s - opening(s), black = closing(s) - s with a k x k square whose windows stop at
 *      the frame's edge; contrast = the larger, hot where white >= black;
 *   3. score = t^2 N^2 / max(N S2 - S1^2, N^2) in double, S1/S2 the sums of s and s^2 over the
 *      31 x 31 window clipped to the frame (N its pixels): contrast in units of local clutter;
 *   4. peaks: pixels equal to the k x k maximum of the score (window clipped) with contrast
 *      >= 9 x max(min_contrast, 1); the peaks within `radius` px (Chebyshev, from the pixel
 *      centre x + 0.5, y + 0.5) of `near` first, then the others; within each group score
 *      descending, then y, then x ascending; a peak closer than k px (Chebyshev) to one already
 *      kept in its group is dropped; at most `count`.
 * The min/max filters are separable (k comparisons per pixel and direction on contiguous
 * rows, which the compiler vectorises) and every buffer is allocated once per frame size. */
#ifndef FTEDGE_PROPOSALS_H
#define FTEDGE_PROPOSALS_H

#include <stdbool.h>
#include <stdint.h>

#define FT_PROPOSALS_CLUTTER_WINDOW 31
#define FT_PROPOSALS_MIN_WINDOW 3
#define FT_PROPOSALS_MAX_WINDOW 63

typedef struct {
    int x, y;
    double score;           /* contrast^2 / local clutter variance */
    int contrast;           /* top-hat of the 3 x 3 sum (/9: grey levels) */
    bool hot;
} ft_proposal;

typedef struct ft_proposals ft_proposals;

/* NULL when out of memory. The buffers come with the first frame (and a larger one). */
ft_proposals *ft_proposals_new(void);

/* Whether window is a top-hat window the detector takes (odd, 3..63). */
bool ft_proposals_window_ok(int window);

/* At most count peaks of grey (width x height, tightly packed) into out (room for count), in
 * the order above; near: NULL for no near group. Returns how many, -1 when out of memory,
 * -2 for a bad window or frame size. */
int ft_proposals_find(ft_proposals *detector, const uint8_t *grey, int width, int height, int window,
                      int min_contrast, const double near[2], double radius, int count, ft_proposal *out);

void ft_proposals_free(ft_proposals *detector);

#endif
