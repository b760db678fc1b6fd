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
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <sys/resource.h>
#include "pvri.h"
#include "pvr/frame.h"
#include "composite/composite.h" /* pvri_compositor_code */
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

pvr_status pvr_ctx_create(pvr_transport *t, const char *compositor, pvr_ctx **out, pvr_err *err)
{
    pvr_ctx *c;
    int ci = comp_index(compositor);
    if (!out) return pvr_err_set(err, PVR_EINVAL, "ctx: no output pointer");
    *out = NULL;
    if (ci < 0)
        return pvr_err_set(err, PVR_EINVAL,
                           "unknown compositor '%s' (have serial, direct-send, binary-swap, radix-k, radix-k:K)",
                           compositor);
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
    double hdr[13];
    pvr_status s;
    pvr_voxel_type type;
    int a, r, lo[3], hi[3];
    if (!c) return pvr_err_set(err, PVR_EINVAL, "distribute: no context");
    memset(hdr, 0, sizeof hdr);
    if (c->rank == 0 && vol) {
        double range[2];
        if (range_in) { range[0] = range_in[0]; range[1] = range_in[1]; }
        else pvr_volume_range(vol, range);
        hdr[0] = 1;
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
    if (hdr[0] != 1) return pvr_err_set(err, PVR_ECANCELED, "distribute: rank 0 had no volume; job aborted");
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

#define UPD_N 40

static pvr_status ctx_update(pvr_ctx *c, const pvr_camera *cam_in, const pvr_tf *tf_in, const pvr_render_params *rp_in,
                             pvr_camera *cam, pvr_tf **tf, pvr_render_params *rp, pvr_err *err)
{
    double h[UPD_N], *pts = NULL;
    size_t npts;
    pvr_status s;
    int i, nrgb, nal;
    char cname[32];
    memset(h, 0, sizeof h);
    if (c->rank == 0) {
        if (!cam_in || !tf_in || !rp_in) {
            h[0] = 0;
        } else {
            h[0] = 1;
            h[1] = c->compositor;
            for (i = 0; i < 3; i++) {
                h[2 + i] = cam_in->eye[i];
                h[5 + i] = cam_in->focus[i];
                h[8 + i] = cam_in->up[i];
            }
            h[11] = cam_in->fov_deg; h[12] = cam_in->ortho; h[13] = cam_in->width; h[14] = cam_in->height;
            h[15] = rp_in->rate; h[16] = rp_in->supersample; h[17] = rp_in->ert; h[18] = (double)rp_in->shading;
            h[19] = rp_in->ambient; h[20] = rp_in->diffuse; h[21] = rp_in->specular; h[22] = rp_in->shininess;
            h[23] = rp_in->tile; h[24] = rp_in->tf_table_size;
            h[25] = tf_in->relative; h[26] = tf_in->nrgb; h[27] = tf_in->nalpha;
            h[28] = rp_in->skip_empty;
            h[29] = rp_in->preintegrate;
            h[30] = rp_in->preint_size;
            h[31] = rp_in->light[0]; h[32] = rp_in->light[1]; h[33] = rp_in->light[2];
            h[34] = tf_in->unit_d; h[35] = tf_in->unit_diag; h[36] = c->show_bricks;
            h[37] = rp_in->jitter;
            h[38] = c->balance;
            h[39] = ctx_want_feedback(c);
        }
    }
    if ((s = ctx_bcast(c, h, sizeof h, err, "update"))) return s;
    if (h[0] != 1) return pvr_err_set(err, PVR_ECANCELED, "update: rank 0 aborted the frame");
    if (!(h[1] >= 0 && h[1] < 1e9 && pvri_compositor_decode((int)h[1], cname, sizeof cname)) ||
        !(h[26] >= 0 && h[26] <= FRAME_MAX_TF_POINTS) ||
        !(h[27] >= 0 && h[27] <= FRAME_MAX_TF_POINTS) || !(h[34] >= 0 && h[34] < INFINITY))
        return pvr_err_set(err, PVR_EPROTO, "update: bad header from rank 0");
    c->show_bricks = h[36] != 0;
    c->balance = h[38] == 1 || h[38] == 2 ? (int)h[38] : 0;
    c->fb_want = h[39] == 1;
    c->compositor = (int)h[1];
    nrgb = (int)h[26];
    nal = (int)h[27];
    npts = (size_t)(4 * nrgb + 2 * nal);
    pts = malloc((npts ? npts : 1) * sizeof(double));
    if (!pts) return pvr_err_set(err, PVR_ENOMEM, "update: out of memory");
    if (c->rank == 0) {
        for (i = 0; i < nrgb; i++) {
            pts[4 * i] = tf_in->rgb[i].x;
            memcpy(pts + 4 * i + 1, tf_in->rgb[i].v, 3 * sizeof(double));
        }
        for (i = 0; i < nal; i++) {
            pts[4 * nrgb + 2 * i] = tf_in->alpha[i].x;
            pts[4 * nrgb + 2 * i + 1] = tf_in->alpha[i].v[0];
        }
    }
    if ((s = ctx_bcast(c, pts, npts * sizeof(double), err, "update"))) {
        free(pts);
        return s;
    }
    c->upd_key = ctx_hash(ctx_hash(14695981039346656037ull, h + 24, 4 * sizeof(double)), pts, npts * sizeof(double));
    memset(cam, 0, sizeof *cam);
    for (i = 0; i < 3; i++) {
        cam->eye[i] = h[2 + i];
        cam->focus[i] = h[5 + i];
        cam->up[i] = h[8 + i];
    }
    cam->fov_deg = h[11]; cam->ortho = h[12] != 0; cam->width = (int)h[13]; cam->height = (int)h[14];
    pvr_render_params_default(rp);
    rp->rate = h[15]; rp->supersample = (int)h[16]; rp->ert = h[17]; rp->shading = (pvr_shading)(int)h[18];
    rp->ambient = h[19]; rp->diffuse = h[20]; rp->specular = h[21]; rp->shininess = h[22];
    rp->tile = (int)h[23]; rp->tf_table_size = (int)h[24];
    rp->skip_empty = h[28] != 0;
    rp->preintegrate = h[29] != 0;
    rp->preint_size = (int)h[30];
    rp->light[0] = h[31]; rp->light[1] = h[32]; rp->light[2] = h[33];
    rp->jitter = h[37] == 1 ? 1 : h[37] == 0 ? 0 : -1; /* anything else fails the check below */
    rp->threads = c->threads;
    s = pvr_camera_update(cam);
    if (s) {
        free(pts);
        return pvr_err_set(err, PVR_EPROTO, "update: bad camera from rank 0");
    }
    if ((s = pvr_render_params_check(rp, err))) {
        free(pts);
        return s;
    }
    if ((s = pvr_tf_create(h[25] != 0, tf))) {
        free(pts);
        return pvr_err_set(err, s, "update: out of memory");
    }
    for (i = 0; i < nrgb && !s; i++) s = pvr_tf_add_rgb(*tf, pts[4 * i], pts[4 * i + 1], pts[4 * i + 2], pts[4 * i + 3]);
    for (i = 0; i < nal && !s; i++) s = pvr_tf_add_alpha(*tf, pts[4 * nrgb + 2 * i], pts[4 * nrgb + 2 * i + 1]);
    if (!s) s = pvr_tf_set_unit_distance(*tf, h[34], h[35] != 0);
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

/* Per-rank stats to rank 0 (max of times, sums and max of counts). */
static pvr_status ctx_reduce_stats(pvr_ctx *c, pvr_frame_stats *st)
{
    double mine[13], *all = NULL;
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
    mine[11] = (double)st->voxels_moved;
    mine[12] = st->render_cpu;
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
            const double *x = all + 13 * r;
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
            if (r > 0) st->voxels_moved += (uint64_t)x[11];
            if (x[12] > st->max_render_cpu) st->max_render_cpu = x[12];
            st->mean_render_cpu += x[12] / c->p;
            if (c->fb_time) c->fb_time[r] = x[12];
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
    double t0;
    int a;
    char cname[32];
    if (!c) return pvr_err_set(err, PVR_EINVAL, "frame: no context");
    if (!c->distributed) return pvr_err_set(err, PVR_ESTATE, "frame: call pvr_ctx_distribute first");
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
    if (c->balance && c->p > 1 && (!c->balanced || c->bal_key != c->upd_key || c->fb_want)) {
        /* every rank sees the same header and TF, so all come here together;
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
    if ((s = ctx_reduce_stats(c, &st))) return pvr_err_set(err, s, "frame: collecting statistics failed");
    if (stats) *stats = st;
    return PVR_OK;
}
