/* The full-frame detector, on the same integers as ftedge.tracker.proposals (see proposals.h).
 *
 * Memory for a W x H frame: four uint16 planes (the 3 x 3 sum, two filter planes, the
 * contrast), one byte plane (polarity), two double planes (score and its row maximum) and a
 * few rows: 25 bytes a pixel (8 MB at 640 x 512), allocated when the frame size grows. */
#include "proposals.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

struct ft_proposals {
    size_t capacity;            /* pixels the planes hold */
    int width_capacity;         /* elements the row sums hold */
    size_t scratch_bytes;       /* the filters' padded planes and rows */
    uint16_t *sum3, *plane, *contrast;
    uint8_t *hot;
    double *score;
    void *scratch;              /* two padded planes and two padded rows, of uint16_t or double */
    int64_t *col_s1, *col_s2, *prefix_s1, *prefix_s2;
    struct peak *peaks;
    size_t peak_capacity;
};

struct peak {
    int x, y;
    double score;
    int contrast;
    bool hot, far;
};

ft_proposals *ft_proposals_new(void) { return calloc(1, sizeof(ft_proposals)); }

bool ft_proposals_window_ok(int window)
{
    return window >= FT_PROPOSALS_MIN_WINDOW && window <= FT_PROPOSALS_MAX_WINDOW && window % 2 == 1;
}

static void free_buffers(ft_proposals *p)
{
    free(p->sum3);
    free(p->plane);
    free(p->contrast);
    free(p->hot);
    free(p->score);
    free(p->scratch);
    free(p->col_s1);
    free(p->col_s2);
    free(p->prefix_s1);
    free(p->prefix_s2);
    p->sum3 = p->plane = p->contrast = NULL;
    p->hot = NULL;
    p->score = NULL;
    p->scratch = NULL;
    p->col_s1 = p->col_s2 = p->prefix_s1 = p->prefix_s2 = NULL;
    p->capacity = p->scratch_bytes = 0;
    p->width_capacity = 0;
}

void ft_proposals_free(ft_proposals *p)
{
    if (!p) return;
    free_buffers(p);
    free(p->peaks);
    free(p);
}

/* The filters' scratch for a w x h frame and radius r, in bytes (the double planes are the larger). */
static size_t scratch_size(int w, int h, int r)
{
    size_t rw = (size_t)w + 2 * (size_t)r, plane = (size_t)w * ((size_t)h + 2 * (size_t)r);
    return (2 * plane + 2 * rw) * sizeof(double);
}

/* The planes for a w x h frame at radius r; kept while frames (and windows) are no larger. */
static int reserve(ft_proposals *p, int w, int h, int r)
{
    size_t n = (size_t)w * (size_t)h, bytes = scratch_size(w, h, r), row = (size_t)w;
    if (n <= p->capacity && bytes <= p->scratch_bytes && w <= p->width_capacity) return 0;
    free_buffers(p);
    p->sum3 = malloc(n * sizeof *p->sum3);
    p->plane = malloc(n * sizeof *p->plane);
    p->contrast = malloc(n * sizeof *p->contrast);
    p->hot = malloc(n);
    p->score = malloc(n * sizeof *p->score);
    p->scratch = malloc(bytes);
    p->col_s1 = malloc(row * sizeof *p->col_s1);
    p->col_s2 = malloc(row * sizeof *p->col_s2);
    p->prefix_s1 = malloc((row + 1) * sizeof *p->prefix_s1);
    p->prefix_s2 = malloc((row + 1) * sizeof *p->prefix_s2);
    if (!p->sum3 || !p->plane || !p->contrast || !p->hot || !p->score || !p->scratch || !p->col_s1 || !p->col_s2 ||
        !p->prefix_s1 || !p->prefix_s2) {
        free_buffers(p);
        return -1;
    }
    p->capacity = n;
    p->width_capacity = w;
    p->scratch_bytes = bytes;
    return 0;
}

/* s = the 3 x 3 sum with the edge pixels repeated (np.pad mode "edge"). */
static void sum3x3(const uint8_t *g, int w, int h, uint16_t *s, uint16_t *column)
{
    for (int y = 0; y < h; y++) {
        const uint8_t *up = g + (size_t)(y > 0 ? y - 1 : 0) * (size_t)w;
        const uint8_t *mid = g + (size_t)y * (size_t)w;
        const uint8_t *down = g + (size_t)(y + 1 < h ? y + 1 : h - 1) * (size_t)w;
        for (int x = 0; x < w; x++) column[x] = (uint16_t)(up[x] + mid[x] + down[x]);
        uint16_t *row = s + (size_t)y * (size_t)w;
        for (int x = 0; x < w; x++) {
            int left = x > 0 ? x - 1 : 0, right = x + 1 < w ? x + 1 : w - 1;
            row[x] = (uint16_t)(column[left] + column[x] + column[right]);
        }
    }
}

/* Min or max filters with a window of k = 2r + 1 that stops at the frame's edge (OpenCV's
 * default border for morphology: the frame is padded with the neutral value). Separable, and in
 * each direction by doubling: after the passes with steps 1, 2, 4, .. < k each element holds the
 * pick of the p (largest power of two <= k) elements from it on, and pick(a[i], a[i + k - p])
 * covers the k. Every pass is an element-wise pick of two contiguous arrays, in blocks of 16
 * that the compiler vectorises even at -O2; so a filter costs log2(k) + 1 passes per direction
 * whatever the window (4 for 15). */
#define MIN_OF(a, b) ((b) < (a) ? (b) : (a))
#define MAX_OF(a, b) ((b) > (a) ? (b) : (a))
#define BLOCK 16
#define DEFINE_FILTER(NAME, T, PICK, NEUTRAL)                                                                \
    static void NAME##_pick(T *restrict dst, const T *restrict a, const T *restrict b, size_t n)            \
    {                                                                                                        \
        size_t i = 0;                                                                                        \
        for (; i + BLOCK <= n; i += BLOCK)                                                                   \
            for (size_t j = 0; j < BLOCK; j++) dst[i + j] = PICK(a[i + j], b[i + j]);                       \
        for (; i < n; i++) dst[i] = PICK(a[i], b[i]);                                                        \
    }                                                                                                        \
    /* The passes of a filter of in (w x h): returns the padded plane whose rows y and y + k - p  \
     * pick to the output's row y (*offset = k - p). scratch: two planes of w x (h + 2r), then two \
     * rows of w + 2r. */                                                                                   \
    static const T *NAME##_passes(const T *in, int w, int h, int r, T *scratch, int *offset)                \
    {                                                                                                        \
        const int k = 2 * r + 1;                                                                             \
        int p = 1;                                                                                           \
        while (2 * p <= k) p *= 2;                                                                           \
        const size_t rw = (size_t)w + 2 * (size_t)r, W = (size_t)w, H = (size_t)h + 2 * (size_t)r;          \
        T *p0 = scratch, *p1 = scratch + W * H, *r0 = scratch + 2 * W * H, *r1 = r0 + rw;                    \
        for (size_t i = 0; i < W * (size_t)r; i++) p0[i] = p0[W * (H - (size_t)r) + i] = (NEUTRAL);          \
        for (int y = 0; y < h; y++) { /* along the row (padded in r0), into p0's row y + r */                 \
            for (int i = 0; i < r; i++) r0[i] = r0[(size_t)r + W + (size_t)i] = (NEUTRAL);                   \
            memcpy(r0 + r, in + (size_t)y * W, W * sizeof(T));                                               \
            T *a = r0, *b = r1;                                                                              \
            size_t len = rw;                                                                                 \
            for (int step = 1; step < p; step *= 2) {                                                        \
                NAME##_pick(b, a, a + step, len - (size_t)step);                                             \
                len -= (size_t)step;                                                                         \
                T *t = a; a = b; b = t;                                                                      \
            }                                                                                                \
            NAME##_pick(p0 + ((size_t)y + (size_t)r) * W, a, a + (k - p), W);                               \
        }                                                                                                    \
        T *a = p0, *b = p1;                                                                                  \
        size_t len = H;                                                                                      \
        for (int step = 1; step < p; step *= 2) { /* along the columns, whole rows at a time */             \
            NAME##_pick(b, a, a + (size_t)step * W, (len - (size_t)step) * W);                              \
            len -= (size_t)step;                                                                             \
            T *t = a; a = b; b = t;                                                                          \
        }                                                                                                    \
        *offset = k - p;                                                                                     \
        return a;                                                                                            \
    }
DEFINE_FILTER(erode16, uint16_t, MIN_OF, UINT16_MAX)
DEFINE_FILTER(dilate16, uint16_t, MAX_OF, 0)
DEFINE_FILTER(dilate64, double, MAX_OF, -INFINITY)

/* out = the 2-D filter of in (w x h; out distinct from in and the scratch). */
static void erode16(const uint16_t *in, uint16_t *out, int w, int h, int r, uint16_t *scratch)
{
    int offset;
    const uint16_t *a = erode16_passes(in, w, h, r, scratch, &offset);
    erode16_pick(out, a, a + (size_t)offset * (size_t)w, (size_t)h * (size_t)w);
}

static void dilate16(const uint16_t *in, uint16_t *out, int w, int h, int r, uint16_t *scratch)
{
    int offset;
    const uint16_t *a = dilate16_passes(in, w, h, r, scratch, &offset);
    dilate16_pick(out, a, a + (size_t)offset * (size_t)w, (size_t)h * (size_t)w);
}

/* c (white on entry) = max(white, black), hot = white >= black, black = closing - s with the
 * closing the pick of rows y and y + offset (in blocks, as the picks). */
static void combine(uint16_t *restrict c, uint8_t *restrict hot, const uint16_t *restrict closing,
                    const uint16_t *restrict below, const uint16_t *restrict s, size_t n)
{
    size_t i = 0;
    for (; i + BLOCK <= n; i += BLOCK)
        for (size_t j = 0; j < BLOCK; j++) {
            uint16_t white = c[i + j], black = (uint16_t)(MIN_OF(closing[i + j], below[i + j]) - s[i + j]);
            hot[i + j] = (uint8_t)(white >= black);
            c[i + j] = MAX_OF(black, white);
        }
    for (; i < n; i++) {
        uint16_t white = c[i], black = (uint16_t)(MIN_OF(closing[i], below[i]) - s[i]);
        hot[i] = (uint8_t)(white >= black);
        c[i] = MAX_OF(black, white);
    }
}

/* contrast = max(white, black) top-hat of s, hot = white >= black. */
static void top_hats(ft_proposals *p, int w, int h, int r)
{
    const size_t n = (size_t)w * (size_t)h;
    uint16_t *s = p->sum3, *a = p->plane, *c = p->contrast, *scratch = p->scratch;
    erode16(s, a, w, h, r, scratch);  /* a = erode(s) */
    dilate16(a, c, w, h, r, scratch); /* c = opening(s) */
    for (size_t i = 0; i < n; i++) c[i] = (uint16_t)(s[i] - c[i]); /* white, >= 0 */
    dilate16(s, a, w, h, r, scratch); /* a = dilate(s) */
    int offset;                       /* closing(s) = the pick of rows y and y + offset */
    const uint16_t *closing = erode16_passes(a, w, h, r, scratch, &offset);
    const uint16_t *below = closing + (size_t)offset * (size_t)w;
    combine(c, p->hot, closing, below, s, n);
}

/* score = t^2 N^2 / max(N S2 - S1^2, N^2) over the clipped 31 x 31 window, from exact int64 sums
 * (the window's column sums slide down the frame, a prefix sum along each row). */
static void scores(ft_proposals *p, int w, int h)
{
    const int r = FT_PROPOSALS_CLUTTER_WINDOW / 2;
    const uint16_t *s = p->sum3;
    int64_t *c1 = p->col_s1, *c2 = p->col_s2, *p1 = p->prefix_s1, *p2 = p->prefix_s2;
    memset(c1, 0, (size_t)w * sizeof *c1);
    memset(c2, 0, (size_t)w * sizeof *c2);
    for (int y = 0; y <= r && y < h; y++)
        for (int x = 0; x < w; x++) {
            int64_t v = s[(size_t)y * (size_t)w + (size_t)x];
            c1[x] += v;
            c2[x] += v * v;
        }
    for (int y = 0; y < h; y++) {
        const int enter = y + r, leave = y - r - 1; /* the window of row y: rows y - r .. y + r, clipped */
        if (y > 0 && enter < h) {
            const uint16_t *row = s + (size_t)enter * (size_t)w;
            for (int x = 0; x < w; x++) {
                int64_t v = row[x];
                c1[x] += v;
                c2[x] += v * v;
            }
        }
        if (y > 0 && leave >= 0) {
            const uint16_t *row = s + (size_t)leave * (size_t)w;
            for (int x = 0; x < w; x++) {
                int64_t v = row[x];
                c1[x] -= v;
                c2[x] -= v * v;
            }
        }
        p1[0] = p2[0] = 0;
        for (int x = 0; x < w; x++) {
            p1[x + 1] = p1[x] + c1[x];
            p2[x + 1] = p2[x] + c2[x];
        }
        const int64_t rows = (int64_t)((y + r + 1 < h ? y + r + 1 : h) - (y - r > 0 ? y - r : 0));
        const uint16_t *t = p->contrast + (size_t)y * (size_t)w;
        double *out = p->score + (size_t)y * (size_t)w;
        for (int x = 0; x < w; x++) {
            int64_t ct = (int64_t)t[x];
            if (ct == 0) { /* 0 / anything: skip the division (a flat top-hat is common) */
                out[x] = 0.0;
                continue;
            }
            int x0 = x - r > 0 ? x - r : 0, x1 = x + r + 1 < w ? x + r + 1 : w;
            int64_t n = rows * (int64_t)(x1 - x0);
            int64_t s1 = p1[x1] - p1[x0], s2 = p2[x1] - p2[x0];
            int64_t variance_n2 = n * s2 - s1 * s1;
            if (variance_n2 < n * n) variance_n2 = n * n;
            out[x] = (double)(ct * ct * n * n) / (double)variance_n2;
        }
    }
}

static int peak_order(const void *pa, const void *pb)
{
    const struct peak *a = pa, *b = pb;
    if (a->far != b->far) return a->far ? 1 : -1;
    if (a->score != b->score) return a->score > b->score ? -1 : 1;
    if (a->y != b->y) return a->y < b->y ? -1 : 1;
    return (a->x > b->x) - (a->x < b->x);
}

static int add_peak(ft_proposals *p, size_t *n, const struct peak *k)
{
    if (*n == p->peak_capacity) {
        size_t grown = p->peak_capacity ? 2 * p->peak_capacity : 256;
        struct peak *q = realloc(p->peaks, grown * sizeof *q);
        if (!q) return -1;
        p->peaks = q;
        p->peak_capacity = grown;
    }
    p->peaks[(*n)++] = *k;
    return 0;
}

int ft_proposals_find(ft_proposals *p, const uint8_t *grey, int w, int h, int window, int min_contrast,
                      const double near[2], double radius, int count, ft_proposal *out)
{
    if (!ft_proposals_window_ok(window) || w < 1 || h < 1) return -2;
    const int r = window / 2;
    if (reserve(p, w, h, r)) return -1;
    sum3x3(grey, w, h, p->sum3, p->plane);
    top_hats(p, w, h, r);
    scores(p, w, h);

    /* peaks: score equal to its k x k maximum, contrast >= 9 x min_contrast */
    const int threshold = 9 * (min_contrast > 1 ? min_contrast : 1);
    int offset;
    const double *maxima = dilate64_passes(p->score, w, h, r, p->scratch, &offset);
    const double *below = maxima + (size_t)offset * (size_t)w;
    size_t n = 0;
    for (size_t i = 0; i < (size_t)w * (size_t)h; i++) {
        if (p->contrast[i] < threshold || p->score[i] != MAX_OF(maxima[i], below[i])) continue;
        int x = (int)(i % (size_t)w), y = (int)(i / (size_t)w);
        struct peak k = {x, y, p->score[i], p->contrast[i], p->hot[i] != 0, false};
        if (near) {
            double dx = fabs((double)x + 0.5 - near[0]), dy = fabs((double)y + 0.5 - near[1]);
            k.far = (dx > dy ? dx : dy) > radius;
        }
        if (add_peak(p, &n, &k)) return -1;
    }
    if (count <= 0 || n == 0) return 0;
    qsort(p->peaks, n, sizeof *p->peaks, peak_order);

    /* greedy suppression within each group, so a near peak is never lost to a far one */
    int taken = 0, group_start = 0;
    for (size_t i = 0; i < n && taken < count; i++) {
        const struct peak *k = &p->peaks[i];
        if (i > 0 && k->far != p->peaks[i - 1].far) group_start = taken;
        bool close = false;
        for (int j = group_start; j < taken && !close; j++) {
            int dx = abs(k->x - out[j].x), dy = abs(k->y - out[j].y);
            close = (dx > dy ? dx : dy) < window;
        }
        if (close) continue;
        out[taken++] = (ft_proposal){k->x, k->y, k->score, k->contrast, k->hot};
    }
    return taken;
}
