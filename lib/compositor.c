/*
 * compositor.c - the compositor-only API (pvr/compositor.h): host layers,
 * a host order, any strategy, any root.
 *
 * One run: (1) every rank checks its own arguments and puts what must
 * agree into a fixed 128-byte record (sizes, strategy, flags, root, a hash
 * of its order or its camera, its depth or box, its active rectangle, and whether its own
 * arguments were fine); (2) one allgather of the records, after which
 * every rank holds the same table
 * and so reaches the same verdict: all go on, or all fail with a message
 * naming the rank and the field; (3) the layer becomes the working image
 * (a float layer as it is; an 8-bit one converted into the compositor's
 * own image); (4) pvri_composite_ordered with the explicit or derived
 * order and pvri_gather_image_root to the root; (5) on the root, the
 * background and the output format in one pass (none for float output
 * without a background).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pvri.h"
#include "composite/composite.h" /* includes tags.h */
#include "pvr/compositor.h"
#include "insitui.h" /* pvri_box_order */

#define REC_WORDS 32
#define REC_BYTES (4 * REC_WORDS)
#define REC_MAGIC 0x50564331u /* "PVC1" */

enum {
    R_MAGIC, R_STATUS, R_W, R_H, R_STRAT, R_FLAGS, R_ROOT, R_MODE, R_OHASH_LO, R_OHASH_HI, R_OPROB, R_OIDX, R_OVAL,
    R_DEPTH_LO, R_DEPTH_HI, R_X0, R_Y0, R_X1, R_Y1, R_SPARE, R_BOX /* 12 words: 6 doubles */
};

#define COMP_FLAGS (PVR_COMPOSITE_DENSE | PVR_COMPOSITE_COPY | PVR_COMPOSITE_WIRE_F16 | PVR_COMPOSITE_WIRE_U8)

struct pvr_compositor {
    pvr_transport *t;
    int p, rank, width, height;
    char *strategy;
    uint32_t strat_hash;
    unsigned flags;
    pvr_scratch scratch;
    unsigned char *table; /* p records */
    int *order;           /* the last run's order */
    unsigned char *marks; /* p bytes: the permutation check */
    int have_order;
    double *depth;        /* p depths (depth mode) */
    double (*box)[6];     /* p boxes (bounds mode) */
    pvr_image *work;      /* 8-bit layers, converted */
    pvr_rect dirty;       /* where work may hold non-zero pixels */
    struct pvr_image wrap, owrap; /* float pixel buffers as images (not owned) */
};

static void put32(unsigned char *b, uint32_t u)
{
    b[0] = (unsigned char)u; b[1] = (unsigned char)(u >> 8); b[2] = (unsigned char)(u >> 16); b[3] = (unsigned char)(u >> 24);
}

static uint32_t get32(const unsigned char *b)
{
    return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24;
}

static int geti(const unsigned char *rec, int field)
{
    uint32_t u = get32(rec + 4 * field);
    return u <= 0x7fffffffu ? (int)u : -(int)(~u) - 1;
}

static uint32_t fnv32(const void *data, size_t n)
{
    const unsigned char *b = data;
    uint32_t h = 2166136261u;
    while (n--) h = (h ^ *b++) * 16777619u;
    return h;
}

static pvr_rect rect_norm(pvr_rect r)
{
    if (pvr_rect_empty(r)) r.x0 = r.y0 = r.x1 = r.y1 = 0;
    return r;
}

pvr_status pvr_compositor_create(pvr_transport *t, int width, int height, const char *strategy,
                                 pvr_compositor **out, pvr_err *err)
{
    pvr_compositor *c;
    size_t n;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "compositor: no output pointer");
    *out = NULL;
    if (width < 1 || height < 1 || width > 65536 || height > 65536)
        return pvr_err_set(err, PVR_EINVAL, "compositor: image %dx%d: sides must be 1..65536", width, height);
    if (!strategy || !pvr_compositor_available(strategy))
        return pvr_err_set(err, PVR_EINVAL, "compositor: unknown strategy '%s' (have %s)", strategy ? strategy : "(null)",
                           pvri_compositor_list());
    if (!(c = calloc(1, sizeof *c))) return pvr_err_set(err, PVR_ENOMEM, "compositor: out of memory");
    c->t = t;
    c->p = t ? pvr_transport_size(t) : 1;
    c->rank = t ? pvr_transport_rank(t) : 0;
    c->width = width;
    c->height = height;
    n = strlen(strategy);
    c->strategy = malloc(n + 1);
    c->table = malloc((size_t)c->p * REC_BYTES);
    c->order = malloc((size_t)c->p * sizeof *c->order);
    c->depth = malloc((size_t)c->p * sizeof *c->depth);
    c->marks = malloc((size_t)c->p);
    c->box = malloc((size_t)c->p * sizeof *c->box);
    if (!c->strategy || !c->table || !c->order || !c->depth || !c->marks || !c->box) {
        pvr_compositor_destroy(c);
        return pvr_err_set(err, PVR_ENOMEM, "compositor: out of memory");
    }
    memcpy(c->strategy, strategy, n + 1);
    c->strat_hash = fnv32(strategy, n);
    *out = c;
    return PVR_OK;
}

void pvr_compositor_destroy(pvr_compositor *c)
{
    if (!c) return;
    pvr_scratch_free(&c->scratch);
    pvr_image_destroy(c->work);
    free(c->strategy);
    free(c->table);
    free(c->order);
    free(c->depth);
    free(c->marks);
    free(c->box);
    free(c);
}

pvr_status pvr_compositor_set_flags(pvr_compositor *c, unsigned flags, pvr_err *err)
{
    if (!c) return pvr_err_set(err, PVR_EINVAL, "compositor: no compositor");
    if (flags & ~COMP_FLAGS)
        return pvr_err_set(err, PVR_EINVAL, "compositor: flags 0x%x: only DENSE, COPY, WIRE_F16, WIRE_U8", flags);
    if ((flags & PVR_COMPOSITE_WIRE_F16) && (flags & PVR_COMPOSITE_WIRE_U8))
        return pvr_err_set(err, PVR_EINVAL, "compositor: two wire formats in the flags");
    c->flags = flags;
    return PVR_OK;
}

pvr_status pvr_compositor_last_order(const pvr_compositor *c, int *order)
{
    if (!c || !order || !c->have_order) return PVR_EINVAL;
    memcpy(order, c->order, (size_t)c->p * sizeof *order);
    return PVR_OK;
}

/* This rank's own arguments; the first problem goes into err. *active
 * gets the layer's rectangle. */
static pvr_status check_local(pvr_compositor *c, const pvr_layer *l, const pvr_output *o, pvr_rect *active,
                              pvr_err *err)
{
    pvr_rect full = {0, 0, c->width, c->height};
    active->x0 = active->y0 = active->x1 = active->y1 = 0;
    if (!l) return pvr_err_set(err, PVR_EINVAL, "compositor: rank %d passed no layer", c->rank);
    if (!o) return pvr_err_set(err, PVR_EINVAL, "compositor: rank %d passed no output", c->rank);
    if (l->format < PVR_PIXELS_F32 || l->format > PVR_PIXELS_RGBA8_STRAIGHT)
        return pvr_err_set(err, PVR_EINVAL, "compositor: layer format %d (want PVR_PIXELS_F32, _RGBA8 or _RGBA8_STRAIGHT)",
                           l->format);
    if (l->image && l->format != PVR_PIXELS_F32)
        return pvr_err_set(err, PVR_EINVAL, "compositor: a layer pvr_image is float: its format must be PVR_PIXELS_F32");
    if (!l->image && !l->pixels) return pvr_err_set(err, PVR_EINVAL, "compositor: the layer has neither image nor pixels");
    if (l->image && (l->image->width != c->width || l->image->height != c->height))
        return pvr_err_set(err, PVR_EINVAL, "compositor: the layer image is %dx%d, the compositor's %dx%d",
                           l->image->width, l->image->height, c->width, c->height);
    if (l->active) {
        pvr_rect r = *l->active;
        if (!pvr_rect_empty(r) && (r.x0 < 0 || r.y0 < 0 || r.x1 > c->width || r.y1 > c->height))
            return pvr_err_set(err, PVR_EINVAL, "compositor: active rectangle [%d,%d)x[%d,%d) leaves the %dx%d image",
                               r.x0, r.x1, r.y0, r.y1, c->width, c->height);
        *active = rect_norm(r);
    } else {
        *active = l->image ? rect_norm(pvr_rect_intersect(l->image->active, full)) : full;
    }
    if (o->root < 0 || o->root >= c->p)
        return pvr_err_set(err, PVR_EINVAL, "compositor: root %d is not a rank of %d", o->root, c->p);
    if (c->rank == o->root) {
        if (o->format < PVR_PIXELS_F32 || o->format > PVR_PIXELS_RGBA8_STRAIGHT)
            return pvr_err_set(err, PVR_EINVAL, "compositor: output format %d (want PVR_PIXELS_F32, _RGBA8 or _RGBA8_STRAIGHT)",
                               o->format);
        if (o->image && o->format != PVR_PIXELS_F32)
            return pvr_err_set(err, PVR_EINVAL, "compositor: an output pvr_image is float: its format must be PVR_PIXELS_F32");
        if (!o->image && !o->pixels)
            return pvr_err_set(err, PVR_EINVAL, "compositor: the root (rank %d) has no output image or pixels", c->rank);
        if (o->image && (o->image->width != c->width || o->image->height != c->height))
            return pvr_err_set(err, PVR_EINVAL, "compositor: the output image is %dx%d, the compositor's %dx%d",
                               o->image->width, o->image->height, c->width, c->height);
        if (o->background)
            for (int i = 0; i < 4; i++)
                if (!(o->background[i] >= 0.0f && o->background[i] <= 1.0f))
                    return pvr_err_set(err, PVR_EINVAL, "compositor: background channel %d is %g, not in [0, 1]", i,
                                       (double)o->background[i]);
    }
    return PVR_OK;
}

/* The allgather of the records into c->table. Up to CHECK_DIRECT_P ranks
 * every rank sends its record straight to every other one, p - 1 shifted
 * sendrecv rounds (one message latency each: at p = 2 a third of the
 * gatherv + bcast below, measured on shm); above, pvr_gatherv to rank 0
 * and pvr_bcast of the table, O(log p) steps. A record that arrives with
 * the wrong length is zeroed, which fails its check (on that rank). */
#define CHECK_DIRECT_P 8
static pvr_status exchange_records(pvr_compositor *c, const unsigned char *rec)
{
    pvr_status s = PVR_OK;
    int r;
    memcpy(c->table + (size_t)c->rank * REC_BYTES, rec, REC_BYTES);
    if (c->p <= CHECK_DIRECT_P) {
        for (int k = 1; k < c->p && !s; k++) {
            int dst = (c->rank + k) % c->p, src = (c->rank - k + c->p) % c->p;
            size_t len = 0;
            unsigned char *into = c->table + (size_t)src * REC_BYTES;
            s = pvr_sendrecv(c->t, dst, PVRI_TAG_CHECK, rec, REC_BYTES, src, PVRI_TAG_CHECK, into, REC_BYTES, &len);
            if (!s && len != REC_BYTES) memset(into, 0, REC_BYTES);
        }
        return s;
    }
    {
        unsigned char *gathered = NULL;
        size_t *lens = c->rank == 0 ? calloc((size_t)c->p, sizeof *lens) : NULL;
        if (c->rank == 0 && !lens) return PVR_ENOMEM;
        s = pvr_gatherv(c->t, 0, rec, REC_BYTES, c->rank == 0 ? (void **)&gathered : NULL, lens);
        if (!s && c->rank == 0) {
            for (r = 0; r < c->p; r++)
                if (lens[r] != REC_BYTES) break;
            if (r == c->p) memcpy(c->table, gathered, (size_t)c->p * REC_BYTES);
            else memset(c->table, 0, (size_t)c->p * REC_BYTES); /* damaged: every rank sees it */
        }
        free(gathered);
        free(lens);
        if (!s) s = pvr_bcast(c->t, 0, c->table, (size_t)c->p * REC_BYTES);
    }
    return s;
}

/* Fills this rank's record. */
static void make_record(pvr_compositor *c, unsigned char *rec, pvr_status local, const pvr_layer *l,
                        const int *order, const pvr_output *o, pvr_rect active)
{
    uint32_t w[REC_WORDS];
    uint64_t dbits = 0, oh = 0;
    memset(w, 0, sizeof w);
    w[R_MAGIC] = REC_MAGIC;
    w[R_STATUS] = local ? 1u : 0u;
    w[R_W] = (uint32_t)c->width;
    w[R_H] = (uint32_t)c->height;
    w[R_STRAT] = c->strat_hash;
    w[R_FLAGS] = c->flags;
    w[R_ROOT] = o ? (uint32_t)o->root : 0u;
    w[R_MODE] = order ? 0u : l && l->bounds ? 2u : 1u;
    if (order) {
        /* a permutation? */
        int i;
        oh = 1469598103934665603ull;
        memset(c->marks, 0, (size_t)c->p);
        for (i = 0; i < c->p; i++) {
            int v = order[i];
            oh = (oh ^ (uint32_t)v) * 1099511628211ull;
            if (w[R_OPROB]) continue;
            if (v < 0 || v >= c->p) w[R_OPROB] = 1;
            else if (c->marks[v]) w[R_OPROB] = 2;
            else c->marks[v] = 1;
            if (w[R_OPROB]) {
                w[R_OIDX] = (uint32_t)i;
                w[R_OVAL] = (uint32_t)v;
            }
        }
    } else if (l && l->bounds) {
        const double *b = l->bounds;
        int i;
        for (i = 0; i < 3; i++)
            if (!isfinite(b[i]) || !isfinite(b[3 + i]) || b[i] > b[3 + i]) w[R_OPROB] = 4;
        if (!l->camera) {
            w[R_OPROB] = 5;
        } else { /* every rank must pass the same view */
            const pvr_camera *cm = l->camera;
            double v[7] = {cm->eye[0], cm->eye[1], cm->eye[2], cm->fwd[0], cm->fwd[1], cm->fwd[2], (double)cm->ortho};
            oh = 1469598103934665603ull;
            for (i = 0; i < (int)sizeof v; i++) oh = (oh ^ ((const unsigned char *)v)[i]) * 1099511628211ull;
        }
        for (i = 0; i < 6; i++) {
            uint64_t bits;
            memcpy(&bits, &b[i], sizeof bits);
            w[R_BOX + 2 * i] = (uint32_t)bits;
            w[R_BOX + 2 * i + 1] = (uint32_t)(bits >> 32);
        }
    } else if (l) {
        double d = l->depth;
        if (!isfinite(d)) w[R_OPROB] = 3;
        memcpy(&dbits, &d, sizeof dbits);
    }
    w[R_OHASH_LO] = (uint32_t)oh;
    w[R_OHASH_HI] = (uint32_t)(oh >> 32);
    w[R_DEPTH_LO] = (uint32_t)dbits;
    w[R_DEPTH_HI] = (uint32_t)(dbits >> 32);
    w[R_X0] = (uint32_t)active.x0;
    w[R_Y0] = (uint32_t)active.y0;
    w[R_X1] = (uint32_t)active.x1;
    w[R_Y1] = (uint32_t)active.y1;
    for (int i = 0; i < REC_WORDS; i++) put32(rec + 4 * i, w[i]);
}

static const char *const field_names[REC_WORDS] = {
    "record format", "arguments", "image width", "image height", "strategy", "flags", "root", "order mode",
    "order", "order", NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL,
    NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL};

/* The verdict from the table, the same on every rank. */
static pvr_status check_table(pvr_compositor *c, pvr_err *err)
{
    const unsigned char *t0 = c->table;
    int r, f;
    if (get32(c->table + (size_t)c->rank * REC_BYTES + 4 * R_STATUS)) return PVR_EINVAL; /* err says why */
    for (r = 0; r < c->p; r++) {
        const unsigned char *rec = c->table + (size_t)r * REC_BYTES;
        if (get32(rec + 4 * R_MAGIC) != REC_MAGIC)
            return pvr_err_set(err, PVR_EPROTO, "compositor: rank %d's check record is damaged", r);
        if (get32(rec + 4 * R_STATUS))
            return pvr_err_set(err, PVR_EINVAL, "compositor: rank %d refused its own arguments (see its error)", r);
    }
    for (r = 0; r < c->p; r++) {
        const unsigned char *rec = c->table + (size_t)r * REC_BYTES;
        int prob = geti(rec, R_OPROB);
        if (prob == 1 || prob == 2)
            return pvr_err_set(err, PVR_EINVAL,
                               "compositor: rank %d's order is not a permutation of the ranks 0..%d: entry %d is %d (%s)",
                               r, c->p - 1, geti(rec, R_OIDX), geti(rec, R_OVAL),
                               prob == 1 ? "no such rank" : "a repeat");
        if (prob == 3) return pvr_err_set(err, PVR_EINVAL, "compositor: rank %d's layer depth is not finite", r);
        if (prob == 4)
            return pvr_err_set(err, PVR_EINVAL, "compositor: rank %d's layer bounds are not a box (finite, lo <= hi)", r);
        if (prob == 5) return pvr_err_set(err, PVR_EINVAL, "compositor: rank %d passed layer bounds without a camera", r);
    }
    for (r = 1; r < c->p; r++) {
        const unsigned char *rec = c->table + (size_t)r * REC_BYTES;
        for (f = R_W; f <= R_OHASH_HI; f++) {
            if (get32(rec + 4 * f) == get32(t0 + 4 * f)) continue;
            if (f == R_MODE) {
                static const char *const mode[3] = {"an explicit order", "no order and a depth", "no order and bounds"};
                return pvr_err_set(err, PVR_EINVAL,
                                   "compositor: rank %d passed %s, rank 0 %s (all ranks an order, or all NULL and a "
                                   "depth, or all NULL and bounds)",
                                   r, mode[geti(rec, R_MODE)], mode[geti(t0, R_MODE)]);
            }
            if ((f == R_OHASH_LO || f == R_OHASH_HI) && geti(t0, R_MODE) == 2)
                return pvr_err_set(err, PVR_EINVAL, "compositor: rank %d's camera differs from rank 0's", r);
            return pvr_err_set(err, PVR_EINVAL, "compositor: rank %d's %s differs from rank 0's (%d, not %d)", r,
                               field_names[f], geti(rec, f), geti(t0, f));
        }
    }
    return PVR_OK;
}

/* Bounds mode: the boxes from the table, ordered by separating planes. */
static pvr_status order_by_bounds(pvr_compositor *c, const pvr_camera *cam, pvr_err *err)
{
    int i, k, nbad = 0;
    pvr_status s;
    for (i = 0; i < c->p; i++) {
        const unsigned char *rec = c->table + (size_t)i * REC_BYTES;
        for (k = 0; k < 6; k++) {
            uint64_t bits = (uint64_t)get32(rec + 4 * (R_BOX + 2 * k)) |
                            (uint64_t)get32(rec + 4 * (R_BOX + 2 * k + 1)) << 32;
            memcpy(&c->box[i][k], &bits, sizeof bits);
        }
    }
    s = pvri_box_order(c->p, (const double(*)[6])c->box, cam, c->order, &nbad);
    if (s == PVR_EINVAL) {
        char list[160];
        size_t n = 0;
        for (i = 0; i < nbad && n < sizeof list - 16; i++)
            n += (size_t)snprintf(list + n, sizeof list - n, "%s%d", i ? ", " : "", c->order[i]);
        if (i < nbad) snprintf(list + n, sizeof list - n, ", ...");
        for (i = 0; i < c->p; i++) c->order[i] = i;
        return pvr_err_set(err, PVR_EINVAL,
                           "compositor: no axis-aligned plane separates the layer bounds of ranks %s (the boxes overlap "
                           "or interlock): give an explicit order",
                           list);
    }
    if (s) return pvr_err_set(err, s, "compositor: out of memory");
    return PVR_OK;
}

/* Depth mode: ranks by (depth, rank), from the table. */
static void order_by_depth(pvr_compositor *c)
{
    int i, j;
    for (i = 0; i < c->p; i++) {
        const unsigned char *rec = c->table + (size_t)i * REC_BYTES;
        uint64_t bits = (uint64_t)get32(rec + 4 * R_DEPTH_LO) | (uint64_t)get32(rec + 4 * R_DEPTH_HI) << 32;
        memcpy(&c->depth[i], &bits, sizeof bits);
    }
    for (i = 0; i < c->p; i++) { /* insertion: stable, so ties stay in rank order */
        int r = i;
        for (j = i; j > 0 && c->depth[c->order[j - 1]] > c->depth[r]; j--) c->order[j] = c->order[j - 1];
        c->order[j] = r;
    }
}

static void zero_rect(pvr_image *img, pvr_rect r)
{
    r = pvr_rect_intersect(r, (pvr_rect){0, 0, img->width, img->height});
    if (pvr_rect_empty(r)) return;
    for (int y = r.y0; y < r.y1; y++)
        memset(img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0), 0,
               (size_t)(r.x1 - r.x0) * 4 * sizeof(float));
}

/* Zeroes what of r lies outside keep (at most four bands). */
static void zero_outside(pvr_image *img, pvr_rect r, pvr_rect keep)
{
    pvr_rect k = pvr_rect_intersect(r, keep), band;
    if (pvr_rect_empty(r)) return;
    if (pvr_rect_empty(k)) {
        zero_rect(img, r);
        return;
    }
    band = r; band.y1 = k.y0; zero_rect(img, band);        /* above */
    band = r; band.y0 = k.y1; zero_rect(img, band);        /* below */
    band = k; band.x0 = r.x0; band.x1 = k.x0; zero_rect(img, band); /* left */
    band = k; band.x0 = k.x1; band.x1 = r.x1; zero_rect(img, band); /* right */
}

/* 8-bit layer pixels inside r into img (premultiplied float). */
static void convert_in(pvr_image *img, const unsigned char *src, pvr_rect r, int straight)
{
    const float k = 1.0f / 255.0f;
    for (int y = r.y0; y < r.y1; y++) {
        const size_t o = 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0);
        const unsigned char *s = src + o;
        float *d = img->px + o;
        for (int x = r.x0; x < r.x1; x++, s += 4, d += 4) {
            float a = (float)s[3] * k;
            if (straight) {
                d[0] = (float)s[0] * k * a;
                d[1] = (float)s[1] * k * a;
                d[2] = (float)s[2] * k * a;
            } else {
                d[0] = (float)s[0] * k;
                d[1] = (float)s[1] * k;
                d[2] = (float)s[2] * k;
            }
            d[3] = a;
        }
    }
}

static unsigned char to_u8(float f)
{
    float v = f * 255.0f + 0.5f;
    return !(v > 0.0f) ? 0 : v >= 255.0f ? 255 : (unsigned char)v;
}

/* The root's result (img, zero outside its active rectangle) over the
 * background into the output format: one pass, or none for float without
 * a background (dst == img then). */
static void deliver(pvr_image *img, const pvr_output *o)
{
    const size_t n = (size_t)img->width * (size_t)img->height;
    float bg[4] = {0, 0, 0, 0};
    const float *s = img->px;
    size_t i;
    if (o->background) {
        bg[3] = o->background[3];
        for (i = 0; i < 3; i++) bg[i] = o->background[i] * bg[3];
    }
    if (o->format == PVR_PIXELS_F32) {
        if (!o->background) return;
        float *d = img->px;
        for (i = 0; i < n; i++, d += 4) {
            float t = 1.0f - d[3];
            d[0] += t * bg[0];
            d[1] += t * bg[1];
            d[2] += t * bg[2];
            d[3] += t * bg[3];
        }
        img->active = (pvr_rect){0, 0, img->width, img->height};
        return;
    }
    unsigned char *d = o->pixels;
    for (i = 0; i < n; i++, s += 4, d += 4) {
        float t = 1.0f - s[3], r = s[0] + t * bg[0], g = s[1] + t * bg[1], b = s[2] + t * bg[2], a = s[3] + t * bg[3];
        if (o->format == PVR_PIXELS_RGBA8_STRAIGHT) {
            if (a > 0.0f) {
                float inv = 1.0f / a;
                r *= inv;
                g *= inv;
                b *= inv;
            } else {
                r = g = b = 0.0f;
            }
        }
        d[0] = to_u8(r);
        d[1] = to_u8(g);
        d[2] = to_u8(b);
        d[3] = to_u8(a);
    }
}

pvr_status pvr_compositor_run(pvr_compositor *c, const pvr_layer *layer, const int *order, const pvr_output *out,
                              pvr_composite_stats *stats, pvr_err *err)
{
    unsigned char rec[REC_BYTES];
    pvr_rect active, piece, all = {0, 0, 0, 0};
    pvr_composite_job job;
    pvr_image *img, *gout = NULL;
    pvr_status s, local;
    int r, root;
    if (!c) return pvr_err_set(err, PVR_EINVAL, "compositor: no compositor");
    local = check_local(c, layer, out, &active, err);
    if (!local && layer->format != PVR_PIXELS_F32 && !c->work)
        local = pvr_image_create_err(c->width, c->height, &c->work, err);
    make_record(c, rec, local, layer, order, out, active);
    /* (2) the allgather of the records */
    if (c->p > 1) {
        s = exchange_records(c, rec);
        if (s)
            return pvr_err_set(err, s, "compositor: checking the ranks' arguments on rank %d: %s", c->rank,
                               s != PVR_ENOMEM && pvr_transport_errmsg(c->t)[0] ? pvr_transport_errmsg(c->t)
                                                                               : pvr_strerror(s));
    } else {
        memcpy(c->table, rec, REC_BYTES);
    }
    if ((s = check_table(c, err))) return s;
    if (order) memcpy(c->order, order, (size_t)c->p * sizeof *c->order);
    else if (layer->bounds) {
        if ((s = order_by_bounds(c, layer->camera, err))) {
            c->have_order = 0; /* c->order is no run's order now */
            return s;
        }
    } else order_by_depth(c);
    c->have_order = 1;
    for (r = 0; r < c->p; r++) {
        const unsigned char *q = c->table + (size_t)r * REC_BYTES;
        pvr_rect a = {geti(q, R_X0), geti(q, R_Y0), geti(q, R_X1), geti(q, R_Y1)};
        all = pvr_rect_union(all, a);
    }
    root = out->root;
    /* (3) the working image */
    if (layer->format == PVR_PIXELS_F32) {
        if (layer->image) {
            img = layer->image;
        } else {
            c->wrap.width = c->width;
            c->wrap.height = c->height;
            c->wrap.px = layer->pixels;
            c->wrap.shared = NULL;
            img = &c->wrap;
        }
        img->active = active;
    } else {
        img = c->work;
        zero_outside(img, c->dirty, active); /* the rest is overwritten now */
        convert_in(img, layer->pixels, active, layer->format == PVR_PIXELS_RGBA8_STRAIGHT);
        img->active = active;
        c->dirty = pvr_rect_union(active, all);
    }
    /* (4) composite and deliver */
    memset(&job, 0, sizeof job);
    job.t = c->t;
    job.flags = c->flags;
    job.scratch = &c->scratch;
    s = pvri_composite_ordered(c->strategy, &job, c->order, img, &piece, stats, err);
    if (s) return s;
    if (c->rank == root) {
        if (out->format != PVR_PIXELS_F32) {
            gout = img;
        } else if (out->image) {
            gout = out->image;
        } else if (out->pixels == (void *)img->px) {
            gout = img;
        } else {
            c->owrap.width = c->width;
            c->owrap.height = c->height;
            c->owrap.px = out->pixels;
            c->owrap.shared = NULL;
            gout = &c->owrap;
        }
    }
    s = pvri_gather_image_root(&job, img, piece, root, gout, stats, err);
    if (s) return s;
    if (c->rank == root) deliver(gout, out);
    return PVR_OK;
}
