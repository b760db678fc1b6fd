/*
 * frame.c - the context and its frame loop: distribute once, then update /
 * render / composite / gather per frame.
 *
 * Wire formats (all broadcast or sent through the transport wrappers):
 *   distribute: a header of 13 doubles from rank 0 (status, dims, spacing,
 *     origin, range, voxel type), then each rank's stored box in the
 *     volume's own voxel type (host byte order), sent point to point by
 *     rank 0, which extracts and frees one box at a time and makes its own
 *     brick straight from the volume;
 *   update: a header of 40 doubles (status, compositor, camera, render
 *     settings, TF point counts, the TF's unit distance, show-bricks,
 *     jitter, balance, refine by times), then
 *     the TF points as doubles.
 * Receivers validate every count and value they get.
 */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <sys/resource.h>
#include "pvri.h"
#include "pvr/frame.h"
#include "composite/composite.h" /* pvri_compositor_code */
#include "insitui.h"                /* the in-situ path's hooks (lib/insitu.c) */
#include "balance.h"

#define FRAME_TAG_BRICK PVRI_TAG_FRAME_BRICK /* lib/tags.h */
#define FRAME_MAX_TF_POINTS PVR_TF_MAX_POINTS /* pvr/tf.h: a TF that parses always fits */

struct pvr_ctx {
    pvr_transport *t;
    int rank, p;
    int compositor; /* index into pvr_compositor_names() */
    int threads;
    unsigned comp_flags; /* PVR_COMPOSITE_* for pvr_composite and the gather */
    pvr_scratch scratch;  /* compositing buffers kept across frames */
    int gdims[3];
    double spacing[3], origin[3], range[2];
    pvr_decomp *decomp;
    pvr_brick *brick;
    pvr_image *img;
    int distributed;
    int show_bricks; /* rank 0's is broadcast: tint each rank's partial image */
    int mismatch;    /* this frame: the update field (upd_fields) where this
                        rank's own arguments differ from rank 0's, -1 none */
    double mismatch_mine, mismatch_theirs;
    pvri_insitu *insitu; /* the host's layout (pvr_ctx_set_block), or NULL */
    int balance;     /* pvr_balance; rank 0's is broadcast */
    int balanced;    /* the bricks were balanced for the TF of key bal_key */
    uint64_t upd_key, bal_key; /* the update's TF (and table size), hashed */
    int fb_want;     /* the update's: refine the bricks by the last frame's times */
    int fb_have, fb_rounds; /* rank 0: fb_time holds the current bricks' times; refinements so far */
    double *fb_time; /* rank 0: each rank's render CPU seconds in the last frame */
    float *wgrid;    /* rank 0: the macrocell weights (lib/balance.c) */
};

#define CTX_FB_ROUNDS 4   /* refinements by measured time after a TF's balance */
#define CTX_FB_RATIO 1.1  /* ... while the slowest rank takes this much more than the mean */

static double frame_cpu(void)
{
    struct timespec ts;
    if (clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts) != 0) return 0;
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double frame_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int comp_index(const char *name) { return pvri_compositor_code(name ? name : "binary-swap"); }

/* The first word of the distribute and frame headers, and their common
 * length in doubles (see "update" below): pvr_ctx_abort cancels either. */
#define CTX_OP_ABORT 0
#define CTX_OP_DISTRIBUTE 1
#define CTX_OP_FRAME 2
#define CTX_HDR_N 64

/* What the header's first word says to a rank that expected `want`. */
static pvr_status ctx_op_check(double op, double want, const char *what, pvr_err *err)
{
    if (op == want) return PVR_OK;
    if (op == CTX_OP_ABORT) return pvr_err_set(err, PVR_ECANCELED, "%s: rank 0 aborted the job", what);
    if (op == CTX_OP_DISTRIBUTE || op == CTX_OP_FRAME)
        return pvr_err_set(err, PVR_EPROTO, "%s: rank 0 called pvr_ctx_%s while this rank called pvr_ctx_%s", what,
                           op == CTX_OP_FRAME ? "frame" : "distribute", want == CTX_OP_FRAME ? "frame" : "distribute");
    return pvr_err_set(err, PVR_EPROTO, "%s: bad header from rank 0", what);
}


pvr_status pvr_ctx_create(pvr_transport *t, const char *compositor, pvr_ctx **out, pvr_err *err)
{
    pvr_ctx *c;
    int ci = comp_index(compositor);
    if (!out) return pvr_err_set(err, PVR_EINVAL, "ctx: no output pointer");
    *out = NULL;
    if (ci < 0)
        return pvr_err_set(err, PVR_EINVAL, "unknown compositor '%s' (have %s; radix-k:AxB... not in a context)",
                           compositor ? compositor : "(null)", pvri_compositor_list());
    c = calloc(1, sizeof *c);
    if (!c) return pvr_err_set(err, PVR_ENOMEM, "ctx: out of memory");
    c->t = t;
    c->rank = t ? pvr_transport_rank(t) : 0;
    c->p = t ? pvr_transport_size(t) : 1;
    c->compositor = ci;
    *out = c;
    return PVR_OK;
}

void pvr_ctx_destroy(pvr_ctx *c)
{
    if (!c) return;
    pvri_insitu_free(c->insitu);
    pvr_decomp_destroy(c->decomp);
    pvr_brick_destroy(c->brick);
    pvr_image_destroy(c->img);
    pvr_scratch_free(&c->scratch);
    free(c->fb_time);
    free(c->wgrid);
    free(c);
}

/* NULL contexts are harmless: rank and size 0, setters do nothing, boxes
 * come back zeroed (as they do before pvr_ctx_distribute). */
int pvr_ctx_rank(const pvr_ctx *c) { return c ? c->rank : 0; }
int pvr_ctx_size(const pvr_ctx *c) { return c ? c->p : 0; }
void pvr_ctx_set_threads(pvr_ctx *c, int threads)
{
    if (c) c->threads = threads < 0 ? 0 : threads;
}
int pvr_ctx_threads(const pvr_ctx *c)
{
    if (!c) return 0;
    return c->threads > 0 ? c->threads : pvr_threads_default(c->t);
}
void pvr_ctx_set_composite_flags(pvr_ctx *c, unsigned flags) { if (c) c->comp_flags = flags; }
void pvr_ctx_set_show_bricks(pvr_ctx *c, int on) { if (c) c->show_bricks = on != 0; }
void pvr_ctx_set_balance(pvr_ctx *c, pvr_balance mode)
{
    if (c) c->balance = mode == PVR_BALANCE_COST || mode == PVR_BALANCE_TIME ? (int)mode : 0;
}

/* Rank 0: whether the next frame should refine the bricks by the times
 * measured on them (PVR_BALANCE_TIME; the frame skips it if the TF
 * changed). */
static int ctx_want_feedback(const pvr_ctx *c)
{
    double mx = 0, sum = 0;
    int r;
    if (c->balance != PVR_BALANCE_TIME || c->p < 2 || !c->balanced || !c->fb_have || c->fb_rounds >= CTX_FB_ROUNDS)
        return 0;
    for (r = 0; r < c->p; r++) {
        if (c->fb_time[r] > mx) mx = c->fb_time[r];
        sum += c->fb_time[r];
    }
    return sum > 0 && mx > CTX_FB_RATIO * sum / c->p;
}

/* FNV-1a over bytes, to notice a changed TF */
static uint64_t ctx_hash(uint64_t h, const void *p, size_t n)
{
    const unsigned char *b = p;
    size_t i;
    for (i = 0; i < n; i++) h = (h ^ b[i]) * 1099511628211ull;
    return h;
}

/* --show-bricks: this rank's pixels in its own tint (colour scaled, alpha
 * kept, so the image stays premultiplied). */
static void ctx_tint(pvr_image *img, int rank)
{
    static const float pal[8][3] = {{1, .3f, .3f}, {.3f, 1, .3f}, {.35f, .5f, 1}, {1, 1, .25f},
                                    {1, .35f, 1},  {.25f, 1, 1}, {1, .6f, .25f}, {.65f, .45f, 1}};
    pvr_rect r = img->active;
    int x, y, k;
    for (y = r.y0; y < r.y1; y++)
        for (x = r.x0; x < r.x1; x++)
            for (k = 0; k < 3; k++) img->px[4 * ((size_t)y * (size_t)img->width + (size_t)x) + (size_t)k] *= pal[rank % 8][k];
}

pvr_status pvr_ctx_set_compositor(pvr_ctx *c, const char *compositor)
{
    int ci = comp_index(compositor);
    if (!c || ci < 0) return PVR_EINVAL;
    c->compositor = ci;
    return PVR_OK;
}

void pvr_ctx_volume_box(const pvr_ctx *c, double lo[3], double hi[3])
{
    int a;
    if (!lo || !hi) return;
    for (a = 0; a < 3; a++) {
        if (!c || c->gdims[a] < 1) { /* nothing distributed yet */
            lo[a] = hi[a] = 0;
            continue;
        }
        lo[a] = c->origin[a];
        hi[a] = c->origin[a] + (c->gdims[a] - 1) * c->spacing[a];
    }
}

void pvr_ctx_brick_box(const pvr_ctx *c, int lo[3], int hi[3])
{
    if (!lo || !hi) return;
    if (c && c->brick) pvr_brick_owned(c->brick, lo, hi);
    else memset(lo, 0, 3 * sizeof(int)), memset(hi, 0, 3 * sizeof(int));
}

static pvr_status ctx_bcast(pvr_ctx *c, void *buf, size_t len, pvr_err *err, const char *what)
{
    pvr_status s;
    if (c->p == 1) return PVR_OK;
    s = pvr_bcast(c->t, 0, buf, len);
    if (s)
        return pvr_err_set(err, s, "%s: broadcast failed on rank %d: %s", what, c->rank,
                           pvr_transport_errmsg(c->t)[0] ? pvr_transport_errmsg(c->t) : pvr_strerror(s));
    return PVR_OK;
}

/* Copies the stored box of an owned box out of a volume, in its type. */
static void *ctx_extract(const pvr_volume *v, const int lo[3], const int hi[3], size_t *bytes)
{
    int slo[3], shi[3], j, k;
    size_t es = pvr_voxel_size(v->type), row, m = 0;
    char *d;
    pvr_brick_stored_box(lo, hi, v->dims, slo, shi);
    row = (size_t)(shi[0] - slo[0] + 1) * es;
    *bytes = row * (size_t)(shi[1] - slo[1] + 1) * (size_t)(shi[2] - slo[2] + 1);
    d = malloc(*bytes);
    if (!d) return NULL;
    for (k = slo[2]; k <= shi[2]; k++)
        for (j = slo[1]; j <= shi[1]; j++, m += row)
            memcpy(d + m,
                   (const char *)v->data + ((size_t)slo[0] + (size_t)v->dims[0] * ((size_t)j + (size_t)v->dims[1] * (size_t)k)) * es,
                   row);
    return d;
}

pvr_status pvr_ctx_distribute(pvr_ctx *c, const pvr_volume *vol, const double range_in[2], pvr_err *err)
{
    double hdr[CTX_HDR_N]; /* [0] CTX_OP_*, then 12 values */
    pvr_status s;
    pvr_voxel_type type;
    int a, r, lo[3], hi[3];
    if (!c) return pvr_err_set(err, PVR_EINVAL, "distribute: no context");
    memset(hdr, 0, sizeof hdr);
    if (c->rank == 0 && vol) {
        double range[2];
        if (range_in) { range[0] = range_in[0]; range[1] = range_in[1]; }
        else pvr_volume_range(vol, range);
        hdr[0] = CTX_OP_DISTRIBUTE;
        for (a = 0; a < 3; a++) {
            hdr[1 + a] = vol->dims[a];
            hdr[4 + a] = vol->spacing[a];
            hdr[7 + a] = vol->origin[a];
        }
        hdr[10] = range[0];
        hdr[11] = range[1];
        hdr[12] = (double)vol->type;
    }
    if ((s = ctx_bcast(c, hdr, sizeof hdr, err, "distribute"))) return s;
    if (c->rank == 0 && hdr[0] == CTX_OP_ABORT)
        return pvr_err_set(err, PVR_ECANCELED, "distribute: rank 0 had no volume; job aborted");
    if ((s = ctx_op_check(hdr[0], CTX_OP_DISTRIBUTE, "distribute", err))) return s;
    for (a = 0; a < 3; a++) {
        if (!(hdr[1 + a] >= 2 && hdr[1 + a] <= 1 << 20) || !(hdr[4 + a] > 0) || !isfinite(hdr[4 + a]) ||
            !isfinite(hdr[7 + a]))
            return pvr_err_set(err, PVR_EPROTO, "distribute: bad volume geometry from rank 0");
        c->gdims[a] = (int)hdr[1 + a];
        c->spacing[a] = hdr[4 + a];
        c->origin[a] = hdr[7 + a];
    }
    c->range[0] = hdr[10];
    c->range[1] = hdr[11];
    if (!isfinite(c->range[0]) || !isfinite(c->range[1]) || !(c->range[0] < c->range[1]))
        return pvr_err_set(err, PVR_EPROTO, "distribute: bad value range from rank 0");
    if (!(hdr[12] >= 0 && hdr[12] <= 3) || hdr[12] != floor(hdr[12]))
        return pvr_err_set(err, PVR_EPROTO, "distribute: bad voxel type from rank 0");
    type = (pvr_voxel_type)(int)hdr[12];
    pvri_insitu_free(c->insitu); /* a whole volume replaces a host's layout */
    c->insitu = NULL;
    pvr_decomp_destroy(c->decomp);
    c->decomp = NULL;
    pvr_brick_destroy(c->brick);
    c->brick = NULL;
    c->balanced = 0; /* the equal-cell bricks again, until a frame balances them */
    if ((s = pvr_decomp_create(c->gdims, c->p, &c->decomp, err))) return s;
    if (c->rank == 0) {
        for (r = c->p - 1; r >= 0; r--) { /* rank 0's own brick last */
            size_t n;
            void *d;
            pvr_decomp_brick(c->decomp, r, lo, hi);
            if (r == 0) {
                if ((s = pvr_brick_create(vol, lo, hi, c->range, &c->brick, err))) return s;
                continue;
            }
            d = ctx_extract(vol, lo, hi, &n);
            if (!d) return pvr_err_set(err, PVR_ENOMEM, "distribute: out of memory");
            s = pvr_send(c->t, r, FRAME_TAG_BRICK, d, n);
            if (s) pvr_err_set(err, s, "distribute: sending rank %d its brick: %s", r, pvr_transport_errmsg(c->t));
            free(d);
            if (s) return s;
        }
    } else {
        int slo[3], shi[3];
        size_t n, len;
        void *d;
        pvr_decomp_brick(c->decomp, c->rank, lo, hi);
        pvr_brick_stored_box(lo, hi, c->gdims, slo, shi);
        n = (size_t)(shi[0] - slo[0] + 1) * (size_t)(shi[1] - slo[1] + 1) * (size_t)(shi[2] - slo[2] + 1) *
            pvr_voxel_size(type);
        d = malloc(n);
        if (!d) return pvr_err_set(err, PVR_ENOMEM, "distribute: out of memory");
        s = pvr_recv(c->t, 0, FRAME_TAG_BRICK, d, n, &len);
        if (!s && len != n)
            s = pvr_err_set(err, PVR_EPROTO, "distribute: brick of %zu bytes, expected %zu", len, n);
        else if (s)
            pvr_err_set(err, s, "distribute: receiving the brick: %s", pvr_transport_errmsg(c->t));
        if (!s)
            s = pvr_brick_create_from_typed(c->gdims, c->spacing, c->origin, c->range, lo, hi, type, d, &c->brick, err);
        free(d);
        if (s) return s;
    }
    c->distributed = 1;
    return PVR_OK;
}

/* --- update: the view, TF and settings from rank 0 --------------------------- */

/*
 * The update header, as one table: every value rank 0 broadcasts with a
 * frame is a row (its name for messages, where it lives in upd_vals, its
 * type, the range a receiver accepts). Packing, unpacking, the range
 * checks and the comparison of other ranks' arguments with rank 0's all go
 * over the table, so a new parameter is one row (and, when it is not a
 * camera/TF/render-params field, one member of upd_vals).
 *
 * The header is CTX_HDR_N doubles: [0] the operation (CTX_OP_*), [1 + i]
 * row i. pvr_ctx_distribute's header has the same length and the same
 * first word, so pvr_ctx_abort on rank 0 cancels whichever of the two the
 * other ranks are in, and a rank in the other one says so.
 */
typedef struct upd_vals {
    pvr_camera cam;
    pvr_render_params rp;
    int tf_relative, tf_nrgb, tf_nalpha, tf_unit_diag;
    double tf_unit_d;
    int compositor, show_bricks;
    int balance, fb_want; /* pvr_balance; refine the bricks by the last frame's times */
} upd_vals;

typedef enum { UT_DOUBLE, UT_INT, UT_BOOL, UT_SHADING } upd_type;

typedef struct upd_field {
    const char *name;
    size_t off;    /* in upd_vals */
    upd_type type;
    double lo, hi; /* accepted range (inclusive) */
    int args;      /* 1: from the caller's camera/TF/params (compared with
                      rank 0's); 0: a context setting rank 0 imposes */
} upd_field;

#define UOFF(f) offsetof(upd_vals, f)
#define UBIG 1e300
static const upd_field upd_fields[] = {
    {"compositor", UOFF(compositor), UT_INT, 0, 1e9, 0},
    {"show_bricks", UOFF(show_bricks), UT_BOOL, 0, 1, 0},
    {"camera.eye[0]", UOFF(cam.eye[0]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"camera.eye[1]", UOFF(cam.eye[1]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"camera.eye[2]", UOFF(cam.eye[2]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"camera.focus[0]", UOFF(cam.focus[0]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"camera.focus[1]", UOFF(cam.focus[1]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"camera.focus[2]", UOFF(cam.focus[2]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"camera.up[0]", UOFF(cam.up[0]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"camera.up[1]", UOFF(cam.up[1]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"camera.up[2]", UOFF(cam.up[2]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"camera.fov_deg", UOFF(cam.fov_deg), UT_DOUBLE, -UBIG, UBIG, 1},
    {"camera.ortho", UOFF(cam.ortho), UT_BOOL, 0, 1, 1},
    {"camera.width", UOFF(cam.width), UT_INT, 1, 65536, 1},
    {"camera.height", UOFF(cam.height), UT_INT, 1, 65536, 1},
    {"params.rate", UOFF(rp.rate), UT_DOUBLE, -UBIG, UBIG, 1},
    {"params.supersample", UOFF(rp.supersample), UT_INT, -1e9, 1e9, 1},
    {"params.ert", UOFF(rp.ert), UT_DOUBLE, -UBIG, UBIG, 1},
    {"params.shading", UOFF(rp.shading), UT_SHADING, 0, 1e9, 1},
    {"params.ambient", UOFF(rp.ambient), UT_DOUBLE, -UBIG, UBIG, 1},
    {"params.diffuse", UOFF(rp.diffuse), UT_DOUBLE, -UBIG, UBIG, 1},
    {"params.specular", UOFF(rp.specular), UT_DOUBLE, -UBIG, UBIG, 1},
    {"params.shininess", UOFF(rp.shininess), UT_DOUBLE, -UBIG, UBIG, 1},
    {"params.tile", UOFF(rp.tile), UT_INT, -1e9, 1e9, 1},
    {"params.tf_table_size", UOFF(rp.tf_table_size), UT_INT, -1e9, 1e9, 1},
    {"params.skip_empty", UOFF(rp.skip_empty), UT_BOOL, 0, 1, 1},
    {"params.preintegrate", UOFF(rp.preintegrate), UT_BOOL, 0, 1, 1},
    {"params.preint_size", UOFF(rp.preint_size), UT_INT, -1e9, 1e9, 1},
    {"params.light[0]", UOFF(rp.light[0]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"params.light[1]", UOFF(rp.light[1]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"params.light[2]", UOFF(rp.light[2]), UT_DOUBLE, -UBIG, UBIG, 1},
    {"tf.relative", UOFF(tf_relative), UT_BOOL, 0, 1, 1},
    {"tf.rgb points", UOFF(tf_nrgb), UT_INT, 0, FRAME_MAX_TF_POINTS, 1},
    {"tf.alpha points", UOFF(tf_nalpha), UT_INT, 0, FRAME_MAX_TF_POINTS, 1},
    {"tf.unit_distance", UOFF(tf_unit_d), UT_DOUBLE, 0, UBIG, 1},
    {"tf.unit_diag", UOFF(tf_unit_diag), UT_BOOL, 0, 1, 1},
    {"params.jitter", UOFF(rp.jitter), UT_BOOL, 0, 1, 1},
    {"balance", UOFF(balance), UT_INT, 0, 2, 0},
    {"balance_feedback", UOFF(fb_want), UT_BOOL, 0, 1, 0},
};
#define UPD_NF ((int)(sizeof upd_fields / sizeof upd_fields[0]))
/* the rows fit the header (C99: a negative array size stops the build) */
typedef char upd_fits_header[1 + UPD_NF <= CTX_HDR_N ? 1 : -1];
/* the code a mismatch in the TF's points travels as */
#define UPD_TF_POINTS UPD_NF

static double upd_get(const upd_vals *v, const upd_field *f)
{
    const char *p = (const char *)v + f->off;
    switch (f->type) {
    case UT_DOUBLE: return *(const double *)(const void *)p;
    case UT_INT:
    case UT_BOOL: return *(const int *)(const void *)p;
    case UT_SHADING: return (double)*(const pvr_shading *)(const void *)p;
    }
    return 0;
}

/* 0, or -1 when the value is outside the row's range (or not a whole
 * number for an integer row). */
static int upd_set(upd_vals *v, const upd_field *f, double x)
{
    char *p = (char *)v + f->off;
    if (!(x >= f->lo && x <= f->hi)) return -1;
    if (f->type != UT_DOUBLE && x != floor(x)) return -1;
    switch (f->type) {
    case UT_DOUBLE: *(double *)(void *)p = x; break;
    case UT_INT:
    case UT_BOOL: *(int *)(void *)p = (int)x; break;
    case UT_SHADING: *(pvr_shading *)(void *)p = (pvr_shading)(int)x; break;
    }
    return 0;
}

/* The caller's arguments as upd_vals. */
static void upd_from_args(const pvr_ctx *c, const pvr_camera *cam, const pvr_tf *tf, const pvr_render_params *rp,
                          upd_vals *v)
{
    memset(v, 0, sizeof *v);
    v->cam = *cam;
    v->rp = *rp;
    v->tf_relative = tf->relative != 0;
    v->tf_nrgb = tf->nrgb;
    v->tf_nalpha = tf->nalpha;
    v->tf_unit_d = tf->unit_d;
    v->tf_unit_diag = tf->unit_diag != 0;
    v->compositor = c->compositor;
    v->show_bricks = c->show_bricks;
    v->balance = c->balance;
}

static void upd_pack(const upd_vals *v, double *h)
{
    for (int i = 0; i < UPD_NF; i++) h[1 + i] = upd_get(v, &upd_fields[i]);
}

/* A TF's points as 4 doubles per rgb point, then 2 per alpha point. */
static void upd_points(const pvr_tf *tf, double *pts)
{
    int i;
    for (i = 0; i < tf->nrgb; i++) {
        pts[4 * i] = tf->rgb[i].x;
        memcpy(pts + 4 * i + 1, tf->rgb[i].v, 3 * sizeof(double));
    }
    for (i = 0; i < tf->nalpha; i++) {
        pts[4 * tf->nrgb + 2 * i] = tf->alpha[i].x;
        pts[4 * tf->nrgb + 2 * i + 1] = tf->alpha[i].v[0];
    }
}

static int upd_same(double a, double b) { return a == b || (a != a && b != b); }

/* On a rank other than 0 that passed its own arguments: the first field
 * where they differ from rank 0's (h, pts), recorded in the context for
 * the end of the frame (ctx_reduce_stats carries it to rank 0). */
static void upd_compare(pvr_ctx *c, const pvr_camera *cam, const pvr_tf *tf, const pvr_render_params *rp,
                        const double *h, const double *pts, size_t npts)
{
    upd_vals mine;
    double mh[1 + UPD_NF];
    int i;
    c->mismatch = -1;
    if (c->rank == 0 || !cam || !tf || !rp) return;
    upd_from_args(c, cam, tf, rp, &mine);
    upd_pack(&mine, mh);
    for (i = 0; i < UPD_NF; i++)
        if (upd_fields[i].args && !upd_same(mh[1 + i], h[1 + i])) {
            c->mismatch = i;
            c->mismatch_mine = mh[1 + i];
            c->mismatch_theirs = h[1 + i];
            return;
        }
    if ((size_t)(4 * tf->nrgb + 2 * tf->nalpha) == npts) {
        double *p = malloc((npts ? npts : 1) * sizeof(double));
        if (!p) return;
        upd_points(tf, p);
        for (size_t k = 0; k < npts; k++)
            if (!upd_same(p[k], pts[k])) {
                c->mismatch = UPD_TF_POINTS;
                c->mismatch_mine = p[k];
                c->mismatch_theirs = pts[k];
                break;
            }
        free(p);
    }
}

static const char *upd_field_name(int code)
{
    return code >= 0 && code < UPD_NF ? upd_fields[code].name : code == UPD_TF_POINTS ? "tf points" : "?";
}

pvr_status pvr_ctx_abort(pvr_ctx *c, pvr_err *err)
{
    double h[CTX_HDR_N];
    pvr_status s;
    if (!c) return pvr_err_set(err, PVR_EINVAL, "abort: no context");
    if (c->rank != 0) return pvr_err_set(err, PVR_EINVAL, "abort: only rank 0 aborts (this is rank %d)", c->rank);
    memset(h, 0, sizeof h);
    h[0] = CTX_OP_ABORT;
    if ((s = ctx_bcast(c, h, sizeof h, err, "abort"))) return s;
    return PVR_OK;
}

static pvr_status ctx_update(pvr_ctx *c, const pvr_camera *cam_in, const pvr_tf *tf_in, const pvr_render_params *rp_in,
                             pvr_camera *cam, pvr_tf **tf, pvr_render_params *rp, pvr_err *err)
{
    double h[CTX_HDR_N], *pts = NULL;
    size_t npts;
    pvr_status s;
    int i, nrgb, nal;
    char cname[32];
    upd_vals v;
    memset(h, 0, sizeof h);
    if (c->rank == 0) {
        if (!cam_in || !tf_in || !rp_in) {
            h[0] = CTX_OP_ABORT;
        } else {
            h[0] = CTX_OP_FRAME;
            upd_from_args(c, cam_in, tf_in, rp_in, &v);
            v.fb_want = ctx_want_feedback(c);
            upd_pack(&v, h);
        }
    }
    if ((s = ctx_bcast(c, h, sizeof h, err, "update"))) return s;
    if (c->rank == 0 && h[0] == CTX_OP_ABORT)
        return pvr_err_set(err, PVR_ECANCELED, "update: rank 0 aborted the frame");
    if ((s = ctx_op_check(h[0], CTX_OP_FRAME, "update", err))) return s;
    memset(&v, 0, sizeof v);
    for (i = 0; i < UPD_NF; i++)
        if (upd_set(&v, &upd_fields[i], h[1 + i]))
            return pvr_err_set(err, PVR_EPROTO, "update: bad header from rank 0: %s = %g is out of range %g..%g",
                               upd_fields[i].name, h[1 + i], upd_fields[i].lo, upd_fields[i].hi);
    if (!pvri_compositor_decode(v.compositor, cname, sizeof cname))
        return pvr_err_set(err, PVR_EPROTO, "update: bad header from rank 0: compositor code %d", v.compositor);
    c->show_bricks = v.show_bricks;
    c->balance = v.balance;
    c->fb_want = v.fb_want;
    c->compositor = v.compositor;
    nrgb = v.tf_nrgb;
    nal = v.tf_nalpha;
    npts = (size_t)(4 * nrgb + 2 * nal);
    pts = malloc((npts ? npts : 1) * sizeof(double));
    if (!pts) return pvr_err_set(err, PVR_ENOMEM, "update: out of memory");
    if (c->rank == 0) upd_points(tf_in, pts);
    if ((s = ctx_bcast(c, pts, npts * sizeof(double), err, "update"))) {
        free(pts);
        return s;
    }
    upd_compare(c, cam_in, tf_in, rp_in, h, pts, npts);
    {
        /* what the balance depends on: the TF (table size, points, unit distance) */
        double kv[6] = {v.rp.tf_table_size, v.tf_relative, v.tf_nrgb, v.tf_nalpha, v.tf_unit_d, v.tf_unit_diag};
        c->upd_key = ctx_hash(ctx_hash(14695981039346656037ull, kv, sizeof kv), pts, npts * sizeof(double));
    }
    memset(cam, 0, sizeof *cam);
    for (i = 0; i < 3; i++) {
        cam->eye[i] = v.cam.eye[i];
        cam->focus[i] = v.cam.focus[i];
        cam->up[i] = v.cam.up[i];
    }
    cam->fov_deg = v.cam.fov_deg; cam->ortho = v.cam.ortho; cam->width = v.cam.width; cam->height = v.cam.height;
    pvr_render_params_default(rp);
    rp->rate = v.rp.rate; rp->supersample = v.rp.supersample; rp->ert = v.rp.ert; rp->shading = v.rp.shading;
    rp->ambient = v.rp.ambient; rp->diffuse = v.rp.diffuse; rp->specular = v.rp.specular;
    rp->shininess = v.rp.shininess;
    rp->tile = v.rp.tile; rp->tf_table_size = v.rp.tf_table_size;
    rp->skip_empty = v.rp.skip_empty;
    rp->preintegrate = v.rp.preintegrate;
    rp->preint_size = v.rp.preint_size;
    for (i = 0; i < 3; i++) rp->light[i] = v.rp.light[i];
    rp->jitter = v.rp.jitter;
    rp->threads = pvr_ctx_threads(c); /* set, else this rank's share of the host */
    s = pvr_camera_update(cam);
    if (s) {
        free(pts);
        return pvr_err_set(err, PVR_EPROTO, "update: bad camera from rank 0");
    }
    if ((s = pvr_render_params_check(rp, err))) {
        free(pts);
        return s;
    }
    if ((s = pvr_tf_create(v.tf_relative, tf))) {
        free(pts);
        return pvr_err_set(err, s, "update: out of memory");
    }
    for (i = 0; i < nrgb && !s; i++) s = pvr_tf_add_rgb(*tf, pts[4 * i], pts[4 * i + 1], pts[4 * i + 2], pts[4 * i + 3]);
    for (i = 0; i < nal && !s; i++) s = pvr_tf_add_alpha(*tf, pts[4 * nrgb + 2 * i], pts[4 * nrgb + 2 * i + 1]);
    if (!s) s = pvr_tf_set_unit_distance(*tf, v.tf_unit_d, v.tf_unit_diag);
    if (!s) s = pvr_tf_bind_volume(*tf, c->gdims, c->spacing); /* opacity per unit distance -> per step */
    free(pts);
    if (s) {
        pvr_tf_destroy(*tf);
        *tf = NULL;
        return pvr_err_set(err, PVR_EPROTO, "update: bad transfer function from rank 0");
    }
    return PVR_OK;
}

/* The process's peak resident set size in bytes (Linux: ru_maxrss is in
 * kilobytes), 0 when unknown. */
static uint64_t ctx_peak_rss(void)
{
    struct rusage ru;
    if (getrusage(RUSAGE_SELF, &ru) != 0 || ru.ru_maxrss < 0) return 0;
    return (uint64_t)ru.ru_maxrss * 1024u;
}

/* Per-rank stats to rank 0 (max of times, sums and max of counts), and
 * with them each rank's argument check (upd_compare): on rank 0, *bad_rank
 * gets the first rank whose arguments differ (-1: none), bad the field
 * code, its value and rank 0's. */
#define CTX_STATS_N 16
static pvr_status ctx_reduce_stats(pvr_ctx *c, pvr_frame_stats *st, int *bad_rank, double bad[3])
{
    double mine[CTX_STATS_N], *all = NULL;
    size_t *lens = NULL;
    pvr_status s;
    int r;
    mine[0] = st->update; mine[1] = st->render; mine[2] = st->composite; mine[3] = st->gather;
    mine[4] = (double)st->counters.rays; mine[5] = (double)st->counters.samples;
    mine[6] = (double)st->comp.bytes_sent; mine[7] = (double)st->counters.pixels_active;
    mine[8] = (double)st->comp.bytes_in_place;
    st->brick_bytes = pvr_brick_bytes(c->brick);
    st->peak_rss = ctx_peak_rss();
    mine[9] = (double)st->brick_bytes; mine[10] = (double)st->peak_rss;
    mine[11] = c->mismatch; mine[12] = c->mismatch_mine; mine[13] = c->mismatch_theirs;
    mine[14] = (double)st->voxels_moved;
    mine[15] = st->render_cpu;
    *bad_rank = -1;
    st->ranks = c->p;
    if (c->p == 1) {
        st->max_update = st->update; st->max_render = st->render;
        st->max_composite = st->composite; st->max_gather = st->gather;
        st->total_rays = st->counters.rays; st->total_samples = st->counters.samples;
        st->max_bytes_sent = st->total_bytes_sent = st->comp.bytes_sent;
        st->total_bytes_in_place = st->comp.bytes_in_place;
        st->ranks_idle = st->counters.pixels_active == 0;
        st->total_brick_bytes = st->max_brick_bytes = st->brick_bytes;
        st->max_peak_rss = st->peak_rss;
        st->mean_render = st->render;
        st->max_render_cpu = st->mean_render_cpu = st->render_cpu;
        return PVR_OK;
    }
    if (c->rank == 0 && !(lens = calloc((size_t)c->p, sizeof *lens))) return PVR_ENOMEM;
    if (c->rank == 0 && c->balance == PVR_BALANCE_TIME && !c->fb_time) c->fb_time = calloc((size_t)c->p, sizeof *c->fb_time);
    s = pvr_gatherv(c->t, 0, mine, sizeof mine, c->rank == 0 ? (void **)&all : NULL, lens);
    if (!s && c->rank == 0) {
        for (r = 0; r < c->p; r++)
            if (lens[r] != sizeof mine) s = PVR_EPROTO;
        for (r = 0; r < c->p && !s; r++) {
            const double *x = all + CTX_STATS_N * r;
            if (x[11] >= 0 && *bad_rank < 0) {
                *bad_rank = r;
                bad[0] = x[11];
                bad[1] = x[12];
                bad[2] = x[13];
            }
            if (x[0] > st->max_update) st->max_update = x[0];
            if (x[1] > st->max_render) st->max_render = x[1];
            if (x[2] > st->max_composite) st->max_composite = x[2];
            if (x[3] > st->max_gather) st->max_gather = x[3];
            st->total_rays += (uint64_t)x[4];
            st->total_samples += (uint64_t)x[5];
            st->total_bytes_sent += (uint64_t)x[6];
            if ((uint64_t)x[6] > st->max_bytes_sent) st->max_bytes_sent = (uint64_t)x[6];
            if (x[7] == 0) st->ranks_idle++;
            st->total_bytes_in_place += (uint64_t)x[8];
            st->total_brick_bytes += (uint64_t)x[9];
            if ((uint64_t)x[9] > st->max_brick_bytes) st->max_brick_bytes = (uint64_t)x[9];
            if ((uint64_t)x[10] > st->max_peak_rss) st->max_peak_rss = (uint64_t)x[10];
            st->mean_render += x[1] / c->p;
            if (r > 0) st->voxels_moved += (uint64_t)x[14];
            if (x[15] > st->max_render_cpu) st->max_render_cpu = x[15];
            st->mean_render_cpu += x[15] / c->p;
            if (c->fb_time) c->fb_time[r] = x[15];
        }
    }
    if (!s && c->rank == 0 && c->fb_time) c->fb_have = 1; /* times of the bricks this frame rendered */
    free(all);
    free(lens);
    return s;
}

pvr_status pvr_ctx_frame(pvr_ctx *c, const pvr_camera *cam_in, const pvr_tf *tf_in, const pvr_render_params *rp_in,
                         pvr_image *out, pvr_frame_stats *stats, pvr_err *err)
{
    pvr_frame_stats st;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_tf *tf = NULL;
    pvr_composite_job job;
    pvr_rect piece;
    pvr_status s;
    double t0, bad[3] = {0, 0, 0};
    int a, bad_rank = -1;
    char cname[32];
    if (!c) return pvr_err_set(err, PVR_EINVAL, "frame: no context");
    c->mismatch = -1;
    if (!c->distributed) return pvr_err_set(err, PVR_ESTATE, "frame: call pvr_ctx_distribute or pvr_ctx_set_block first");
    memset(&st, 0, sizeof st);
    t0 = frame_now();
    /* Rank 0 checks its output image before the update, so that a bad one
     * aborts the frame on every rank (the update's header says so) instead
     * of failing rank 0 alone after it, with the others waiting for it in
     * the composite until their timeout. */
    if (c->rank == 0 && cam_in && (!out || out->width != cam_in->width || out->height != cam_in->height)) {
        s = ctx_update(c, NULL, NULL, NULL, &cam, &tf, &rp, err);
        if (s != PVR_ECANCELED) return s; /* the abort could not be broadcast */
        return pvr_err_set(err, PVR_EINVAL,
                           "frame: rank 0 needs an output image of the camera's size (frame aborted on every rank)");
    }
    if ((s = ctx_update(c, cam_in, tf_in, rp_in, &cam, &tf, &rp, err))) return s;
    st.update = frame_now() - t0;
    if (c->rank == 0 && (!out || out->width != cam.width || out->height != cam.height)) {
        pvr_tf_destroy(tf);
        return pvr_err_set(err, PVR_EINVAL, "frame: rank 0 needs an output image of the camera's size");
    }
    if (!c->img || c->img->width != cam.width || c->img->height != cam.height) {
        int was_shared = c->img && c->img->shared;
        pvr_image_destroy(c->img);
        c->img = NULL;
        /* Every rank resizes in the same frame (the camera was broadcast),
         * so the collective unexpose / expose line up. On a load/store
         * transport the partial image lives in the window, for the
         * compositors to read in place (composite.h); not on the flags,
         * which may differ between ranks: PVR_COMPOSITE_COPY only stops
         * this rank offering its pixels in place. */
        s = was_shared ? pvr_transport_unexpose(c->t) : PVR_OK;
        if (!s && c->t && c->p > 1 && (pvr_transport_caps(c->t) & PVR_CAP_LOADSTORE) &&
            !pvr_transport_window_len(c->t))
            s = pvr_image_create_shared(c->t, cam.width, cam.height, &c->img);
        else if (!s)
            s = pvr_image_create(cam.width, cam.height, &c->img);
        if (s) {
            pvr_tf_destroy(tf);
            const char *why = c->t && pvr_transport_errmsg(c->t)[0] ? pvr_transport_errmsg(c->t) : pvr_strerror(s);
            return pvr_err_set(err, s, "frame: cannot allocate a %dx%d image: %s", cam.width, cam.height, why);
        }
    }
    if (c->balance && c->p > 1 && !c->insitu && (!c->balanced || c->bal_key != c->upd_key || c->fb_want)) {
        /* a host's layout (pvr_ctx_set_block, the same on every rank) stays as
         * the host made it; every rank sees the same header and TF, so all come here together;
         * a new TF balances non-empty macrocells, the same one refines by
         * the last frame's times (rank 0's) */
        int by_time = c->balanced && c->bal_key == c->upd_key;
        t0 = frame_now();
        s = pvri_rebalance(c->t, c->rank, c->p, &c->decomp, &c->brick, tf, &rp,
                           by_time && c->rank == 0 ? c->fb_time : NULL, &c->wgrid, &st.voxels_moved, &st.rebalanced,
                           err);
        if (s) {
            pvr_tf_destroy(tf);
            return s;
        }
        c->fb_rounds = by_time ? c->fb_rounds + 1 : 0;
        c->fb_have = 0;
        c->balanced = 1;
        c->bal_key = c->upd_key;
        st.balance = frame_now() - t0;
    }
    t0 = frame_now();
    st.render_cpu = frame_cpu();
    s = pvr_render_brick(c->brick, tf, &cam, &rp, c->img, &st.counters, err);
    pvr_tf_destroy(tf);
    if (s) return s;
    if (c->show_bricks) ctx_tint(c->img, c->rank);
    st.render = frame_now() - t0;
    st.render_cpu = frame_cpu() - st.render_cpu;
    if (c->insitu && (s = pvri_insitu_check_order(c->insitu, &cam, err))) return s; /* a host's order */
    t0 = frame_now();
    memset(&job, 0, sizeof job);
    job.t = c->t;
    job.decomp = c->decomp;
    job.cam = &cam;
    for (a = 0; a < 3; a++) {
        job.spacing[a] = c->spacing[a];
        job.origin[a] = c->origin[a];
    }
    job.flags = c->comp_flags;
    job.scratch = &c->scratch;
    job.ert = rp.ert < 1 && !(c->comp_flags & PVR_COMPOSITE_NO_ERT) ? rp.ert : 0; /* across bricks (composite.h) */
    if ((s = pvr_composite(pvri_compositor_decode(c->compositor, cname, sizeof cname), &job, c->img, &piece, &st.comp,
                           err)))
        return s;
    st.composite = frame_now() - t0;
    t0 = frame_now();
    if ((s = pvr_gather_image_job(&job, c->img, piece, c->rank == 0 ? out : NULL, &st.comp, err))) return s;
    st.gather = frame_now() - t0;
    if ((s = ctx_reduce_stats(c, &st, &bad_rank, bad)))
        return pvr_err_set(err, s, "frame: collecting statistics failed");
    if (stats) *stats = st;
    /* Arguments that differ from rank 0's fail the frame after it is done
     * (rank 0's were used: nobody waits for a rank that gave up) on the
     * rank that passed them and on rank 0, both naming rank and field. */
    if (c->mismatch >= 0)
        return pvr_err_set(err, PVR_EINVAL,
                           "frame: rank %d passed %s = %.17g, rank 0 %.17g (ranks must pass the same camera, TF and "
                           "settings, or NULL; the frame used rank 0's)",
                           c->rank, upd_field_name(c->mismatch), c->mismatch_mine, c->mismatch_theirs);
    if (bad_rank >= 0)
        return pvr_err_set(err, PVR_EINVAL,
                           "frame: rank %d passed %s = %.17g, rank 0 %.17g (ranks must pass the same camera, TF and "
                           "settings, or NULL; the frame used rank 0's)",
                           bad_rank, upd_field_name((int)bad[0]), bad[1], bad[2]);
    return PVR_OK;
}

/* --- hooks of the in-situ path (insitui.h) ----------------------------------- */

pvr_transport *pvri_ctx_transport(pvr_ctx *c) { return c->t; }
pvri_insitu **pvri_ctx_insitu(pvr_ctx *c) { return &c->insitu; }

void pvri_ctx_install(pvr_ctx *c, const int gdims[3], const double spacing[3], const double origin[3],
                      const double range[2], pvr_decomp *d, pvr_brick *b)
{
    int a;
    for (a = 0; a < 3; a++) {
        c->gdims[a] = gdims[a];
        c->spacing[a] = spacing[a];
        c->origin[a] = origin[a];
    }
    c->range[0] = range[0];
    c->range[1] = range[1];
    if (d) {
        pvr_decomp_destroy(c->decomp);
        c->decomp = d;
    }
    pvr_brick_destroy(c->brick);
    c->brick = b;
    c->distributed = c->decomp && c->brick;
}

void pvri_ctx_range(const pvr_ctx *c, double range[2])
{
    range[0] = c->range[0];
    range[1] = c->range[1];
}
