/*
 * test_insitu.c - the host's own blocks (pvr_ctx_set_block,
 * pvr_ctx_update_block) on loop threads.
 *
 * Truth: for every layout (slabs, pencils, a x b x c blocks; even and
 * uneven; natural and shuffled rank numbering), ownership (points, cells),
 * ghost width (0, partial, what pvr needs or more), voxel type, stride
 * layout and strategy, rank 0's image must equal the one-process render of
 * the same grid through pvr_ctx_distribute of a whole volume within 1e-5
 * (early termination off), before and after a time step; layouts that
 * overlap, leave holes or interlock are refused on every rank with a
 * message naming the problem.
 */
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "insitu_util.h"

#define W 32
#define H 24
#define NPX ((size_t)W * H * 4)

typedef struct icase {
    int dims[3];
    is_layout L;
    int ghost, type, stride;
    int strategy;
    unsigned loop_flags;
    int host_order; /* 0: pvr's; 1: the host's (slabs by distance); 2: the host's reversed (wrong);
                       3: not a permutation */
} icase;

static const char *const strategies[] = {"serial", "direct-send", "binary-swap", "radix-k"};
#define NSTRAT 4

typedef struct irun {
    const icase *c;
    pvr_camera cam[2];
    pvr_tf *tf;
    pvr_render_params rp;
    pvr_status set[IS_MAXP], frame[2][IS_MAXP], upd[IS_MAXP];
    char err[IS_MAXP][PVR_ERR_MAX];
    float *out[2];
    double zc[IS_MAXP]; /* host order: each rank's slab centre (z, world = voxel units) */
} irun;

/* The host's order for z slabs: by distance of the slab's centre from the
 * eye's z (perspective), or along the view (ortho) - front to back for
 * slabs. */
static double sort_key(const irun *R, const pvr_camera *cam, int r)
{
    return cam->ortho ? R->zc[r] * (cam->fwd[2] >= 0 ? 1 : -1) : fabs(R->zc[r] - cam->eye[2]);
}
static void slab_order(void *user, const pvr_camera *cam, int *order)
{
    const irun *R = user;
    int p = is_layout_size(&R->c->L), i, j;
    for (i = 0; i < p; i++) order[i] = i;
    for (i = 1; i < p; i++) /* insertion sort: deterministic */
        for (j = i; j > 0 && sort_key(R, cam, order[j]) < sort_key(R, cam, order[j - 1]); j--) {
            int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }
    if (R->c->host_order == 2)
        for (i = 0; i < p / 2; i++) {
            int t = order[i];
            order[i] = order[p - 1 - i];
            order[p - 1 - i] = t;
        }
    if (R->c->host_order == 3) order[p - 1] = order[0];
}

static void rank_body(int rank, pvr_transport *t, void *arg)
{
    irun *R = arg;
    const icase *c = R->c;
    pvr_err err = {{0}};
    pvr_block b;
    void *mem = NULL;
    pvr_ctx *ctx = NULL;
    pvr_image *out = NULL;
    int lo[3], hi[3];
    pvr_status s;
    R->set[rank] = R->upd[rank] = R->frame[0][rank] = R->frame[1][rank] = PVR_ECANCELED;
    is_layout_box(&c->L, c->dims, rank, lo, hi);
    is_block_make(&b, &mem, c->type, c->dims, lo, hi, c->ghost, c->L.own, c->stride, 0);
    if (c->host_order) {
        b.order = slab_order;
        b.order_user = R;
    }
    if ((s = pvr_ctx_create(t, strategies[c->strategy], &ctx, &err))) goto done;
    pvr_ctx_set_threads(ctx, 1);
    if ((s = R->set[rank] = pvr_ctx_set_block(ctx, &b, &err))) goto done;
    if (rank == 0 && (s = pvr_image_create(W, H, &out))) goto done;
    s = R->frame[0][rank] = pvr_ctx_frame(ctx, rank ? NULL : &R->cam[0], rank ? NULL : R->tf, rank ? NULL : &R->rp,
                                          out, NULL, &err);
    if (s) goto done;
    if (out) memcpy(R->out[0], pvr_image_cpixels(out), NPX * sizeof(float));
    is_block_fill(&b, mem, c->stride, 1); /* the next time step, in place */
    if ((s = R->upd[rank] = pvr_ctx_update_block(ctx, NULL, NULL, &err))) goto done;
    s = R->frame[1][rank] = pvr_ctx_frame(ctx, rank ? NULL : &R->cam[1], rank ? NULL : R->tf, rank ? NULL : &R->rp,
                                          out, NULL, &err);
    if (!s && out) memcpy(R->out[1], pvr_image_cpixels(out), NPX * sizeof(float));
done:
    if (s) snprintf(R->err[rank], sizeof R->err[rank], "%s", err.msg);
    pvr_image_destroy(out);
    pvr_ctx_destroy(ctx);
    free(mem);
}

static void scene(irun *R, const int dims[3])
{
    double lo[3] = {0, 0, 0}, hi[3];
    for (int a = 0; a < 3; a++) hi[a] = dims[a] - 1;
    cr_assert_eq(pvr_tf_preset("transparent", &R->tf), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&R->cam[0], lo, hi, 35, 25, 1.0, 30, 0, W, H), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&R->cam[1], lo, hi, 215, -40, 1.2, 30, 1, W, H), PVR_OK);
    pvr_render_params_default(&R->rp);
    R->rp.ert = 1.0; /* off: the image does not depend on p */
    R->rp.threads = 1;
}

/* The one-process render of the whole grid at step t. */
static float *reference(const irun *R, int type, const int dims[3], int t, int k)
{
    pvr_err err = {{0}};
    pvr_volume *v = is_volume(type, dims, t);
    pvr_ctx *ctx;
    pvr_image *img;
    float *ref = malloc(NPX * sizeof(float));
    cr_assert(v && ref);
    cr_assert_eq(pvr_ctx_create(NULL, "serial", &ctx, &err), PVR_OK);
    pvr_ctx_set_threads(ctx, 1);
    cr_assert_eq(pvr_ctx_distribute(ctx, v, NULL, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_image_create(W, H, &img), PVR_OK);
    cr_assert_eq(pvr_ctx_frame(ctx, &R->cam[k], R->tf, &R->rp, img, NULL, &err), PVR_OK, "%s", err.msg);
    memcpy(ref, pvr_image_cpixels(img), NPX * sizeof(float));
    pvr_image_destroy(img);
    pvr_ctx_destroy(ctx);
    pvr_volume_destroy(v);
    return ref;
}

static const char *report(const irun *R, int p, char *buf, size_t cap)
{
    size_t o = 0;
    buf[0] = 0;
    for (int r = 0; r < p && o + 1 < cap; r++) {
        int k = snprintf(buf + o, cap - o, "\n  rank %d: set %s frame %s update %s frame %s %s", r,
                         pvr_status_name(R->set[r]), pvr_status_name(R->frame[0][r]), pvr_status_name(R->upd[r]),
                         pvr_status_name(R->frame[1][r]), R->err[r]);
        if (k < 0) break;
        o += (size_t)k;
    }
    return buf;
}

static const char *type_name(int type) { return type == PVR_BLOCK_FLOAT64 ? "float64" : pvr_voxel_type_name(type); }

static void run_case(const icase *c)
{
    irun R;
    char rep[8192];
    int p = is_layout_size(&c->L);
    float *ref[2];
    memset(&R, 0, sizeof R);
    R.c = c;
    for (int r = 0; r < p; r++) {
        int lo[3], hi[3];
        is_layout_box(&c->L, c->dims, r, lo, hi);
        R.zc[r] = 0.5 * (lo[2] + hi[2]);
    }
    scene(&R, c->dims);
    for (int k = 0; k < 2; k++) {
        R.out[k] = malloc(NPX * sizeof(float));
        for (size_t i = 0; i < NPX; i++) R.out[k][i] = NAN;
        ref[k] = reference(&R, c->type, c->dims, k, k);
    }
    cr_assert(is_run(p, c->loop_flags, rank_body, &R), "a rank could not open its transport");
    if (c->host_order >= 2) { /* a wrong order shows; a broken one fails the frame everywhere */
        for (int r = 0; r < p; r++) {
            cr_assert_eq(R.set[r], PVR_OK, "%s", report(&R, p, rep, sizeof rep));
            if (c->host_order == 3) {
                cr_assert_eq(R.frame[0][r], PVR_EINVAL, "%s", report(&R, p, rep, sizeof rep));
                cr_assert(strstr(R.err[r], "not a permutation"), "%s", report(&R, p, rep, sizeof rep));
            } else {
                cr_assert_eq(R.frame[0][r], PVR_OK, "%s", report(&R, p, rep, sizeof rep));
            }
        }
        if (c->host_order == 2)
            cr_assert_gt(is_diff(R.out[0], ref[0], NPX), 1e-3, "a reversed order gave the right image: unused?");
        for (int k = 0; k < 2; k++) {
            free(ref[k]);
            free(R.out[k]);
        }
        pvr_tf_destroy(R.tf);
        return;
    }
    for (int r = 0; r < p; r++) {
        cr_assert_eq(R.set[r], PVR_OK, "%s", report(&R, p, rep, sizeof rep));
        cr_assert_eq(R.frame[0][r], PVR_OK, "%s", report(&R, p, rep, sizeof rep));
        cr_assert_eq(R.upd[r], PVR_OK, "%s", report(&R, p, rep, sizeof rep));
        cr_assert_eq(R.frame[1][r], PVR_OK, "%s", report(&R, p, rep, sizeof rep));
    }
    for (int k = 0; k < 2; k++) {
        double d = is_diff(R.out[k], ref[k], NPX), mx = 0;
        for (size_t i = 3; i < NPX; i += 4)
            if (ref[k][i] > mx) mx = ref[k][i];
        cr_assert_gt(mx, 0.05, "the reference image is (nearly) empty: the test would prove nothing");
        cr_assert_leq(d, 1e-5,
                      "%s p=%d %dx%dx%d%s%s, %s ownership, ghost %d, %s, strides %d: step %d differs from the "
                      "one-process render by %g",
                      strategies[c->strategy], p, c->L.n[0], c->L.n[1], c->L.n[2], c->L.uneven ? " uneven" : "",
                      c->L.shuffle ? " shuffled" : "", c->L.own == PVR_OWN_CELLS ? "cell" : "point", c->ghost,
                      type_name(c->type), c->stride, k, d);
        free(ref[k]);
        free(R.out[k]);
    }
    pvr_tf_destroy(R.tf);
}

/* The layouts: each with every strategy. */
static const icase base_cases[] = {
    /* slabs along z at p = 5: uneven, shuffled, cells, no ghosts */
    {{24, 24, 24}, {{1, 1, 5}, 1, 7u, PVR_OWN_CELLS}, 0, PVR_FLOAT32, STRIDE_DENSE, 0, 0, 0},
    /* 3 x 3 x 3 blocks at p = 27: uneven, shuffled, points, no ghosts, uint8 */
    {{24, 24, 24}, {{3, 3, 3}, 1, 11u, PVR_OWN_POINTS}, 0, PVR_UINT8, STRIDE_DENSE, 0, 0, 0},
    /* 2 x 2 x 1 natural order with the ghosts pvr needs (2 for points): no
     * exchange; float64 converted; the copy path */
    {{28, 24, 20}, {{2, 2, 1}, 0, 0u, PVR_OWN_POINTS}, 2, PVR_BLOCK_FLOAT64, STRIDE_DENSE, 0, PVR_LOOP_NO_LOADSTORE, 0},
    /* pencils 1 x 3 x 2, cells with 3 ghosts (what cells need), padded rows, uint16 */
    {{26, 24, 22}, {{1, 3, 2}, 1, 3u, PVR_OWN_CELLS}, 3, PVR_UINT16, STRIDE_PADDED, 0, 0, 0},
    /* 2 x 3 x 2 blocks, cells, one ghost (part of what is needed), z fastest, int16 */
    {{24, 26, 24}, {{2, 3, 2}, 1, 5u, PVR_OWN_CELLS}, 1, PVR_INT16, STRIDE_ZFAST, 0, 0, 0},
    /* a k-d layout that is no grid (p = 7), shuffled, cells, one ghost */
    {{24, 22, 26}, {{-1, 7, 0}, 0, 9u, PVR_OWN_CELLS}, 1, PVR_FLOAT32, STRIDE_DENSE, 0, 0, 0},
    /* slabs along x, points, natural order, 4 ghosts (more than needed) */
    {{30, 20, 20}, {{4, 1, 1}, 0, 0u, PVR_OWN_POINTS}, 4, PVR_FLOAT32, STRIDE_PADDED, 0, 0, 0},
};
#define NBASE (sizeof base_cases / sizeof base_cases[0])

ParameterizedTestParameters(insitu, layouts)
{
    static icase params[NBASE * NSTRAT];
    size_t n = 0;
    for (size_t b = 0; b < NBASE; b++)
        for (int s = 0; s < NSTRAT; s++) {
            params[n] = base_cases[b];
            params[n].strategy = s;
            n++;
        }
    return cr_make_param_array(icase, params, n);
}

ParameterizedTest(icase *c, insitu, layouts, .timeout = 120) { run_case(c); }

/* The host's own order (pvr_block.order) for shuffled uneven z slabs:
 * right, reversed (must show), broken (must fail the frame). */
ParameterizedTestParameters(insitu, host_order)
{
    static icase params[NSTRAT + 2];
    static const icase base = {{24, 24, 24}, {{1, 1, 4}, 1, 13u, PVR_OWN_POINTS}, 0, PVR_FLOAT32, STRIDE_DENSE, 0, 0, 1};
    size_t n = 0;
    for (int s = 0; s < NSTRAT; s++) {
        params[n] = base;
        params[n++].strategy = s;
    }
    params[n] = base;
    params[n].strategy = 2;
    params[n++].host_order = 2;
    params[n] = base;
    params[n].strategy = 1;
    params[n++].host_order = 3;
    return cr_make_param_array(icase, params, n);
}

ParameterizedTest(icase *c, insitu, host_order, .timeout = 120) { run_case(c); }

/* --- refusals ------------------------------------------------------------------ */

typedef struct bad {
    int p;
    int dims[3];
    int lo[IS_MAXP][3], hi[IS_MAXP][3];
    int own;
    int bad_dims_rank; /* -1, or a rank that passes other grid dims */
    int with_order;    /* pass a host order callback */
    pvr_status st[IS_MAXP];
    char err[IS_MAXP][PVR_ERR_MAX];
} bad;

static void rank_order(void *user, const pvr_camera *cam, int *order)
{
    (void)cam;
    for (int i = 0; i < *(const int *)user; i++) order[i] = i;
}

static void bad_body(int rank, pvr_transport *t, void *arg)
{
    bad *B = arg;
    pvr_err err = {{0}};
    pvr_block b;
    void *mem = NULL;
    pvr_ctx *ctx = NULL;
    int dims[3] = {B->dims[0], B->dims[1], B->dims[2]};
    if (rank == B->bad_dims_rank) dims[2]++;
    is_block_make(&b, &mem, PVR_FLOAT32, dims, B->lo[rank], B->hi[rank], 0, B->own, STRIDE_DENSE, 0);
    if (B->with_order) {
        b.order = rank_order;
        b.order_user = &B->p;
    }
    B->st[rank] = pvr_ctx_create(t, NULL, &ctx, &err);
    if (!B->st[rank]) B->st[rank] = pvr_ctx_set_block(ctx, &b, &err);
    snprintf(B->err[rank], sizeof B->err[rank], "%s", err.msg);
    pvr_ctx_destroy(ctx);
    free(mem);
}

static void set_box(bad *B, int r, int x0, int x1, int y0, int y1, int z0, int z1)
{
    B->lo[r][0] = x0; B->hi[r][0] = x1;
    B->lo[r][1] = y0; B->hi[r][1] = y1;
    B->lo[r][2] = z0; B->hi[r][2] = z1;
}

static void expect_refused(bad *B, const char *needle)
{
    cr_assert(is_run(B->p, 0, bad_body, B));
    for (int r = 0; r < B->p; r++) {
        cr_assert_eq(B->st[r], PVR_EINVAL, "rank %d: %s (%s)", r, pvr_status_name(B->st[r]), B->err[r]);
        cr_assert(strstr(B->err[r], needle), "rank %d's message lacks '%s': %s", r, needle, B->err[r]);
        cr_assert_str_eq(B->err[r], B->err[0], "ranks disagree: '%s' vs '%s'", B->err[r], B->err[0]);
    }
}

Test(insitu, overlap_refused, .timeout = 60)
{
    bad B;
    memset(&B, 0, sizeof B);
    B.p = 3;
    B.dims[0] = B.dims[1] = B.dims[2] = 20;
    B.bad_dims_rank = -1;
    B.own = PVR_OWN_POINTS;
    set_box(&B, 0, 0, 19, 0, 19, 0, 8);
    set_box(&B, 1, 0, 19, 0, 19, 6, 14); /* two cells into rank 0's */
    set_box(&B, 2, 0, 19, 0, 19, 14, 19);
    expect_refused(&B, "ranks 0 [0..19, 0..19, 0..8] and 1 [0..19, 0..19, 6..14] overlap");
}

Test(insitu, points_boxes_declared_cells_refused, .timeout = 60)
{
    bad B;
    memset(&B, 0, sizeof B);
    B.p = 2;
    B.dims[0] = B.dims[1] = B.dims[2] = 20;
    B.bad_dims_rank = -1;
    B.own = PVR_OWN_CELLS; /* but the boxes share plane 10 */
    set_box(&B, 0, 0, 19, 0, 19, 0, 10);
    set_box(&B, 1, 0, 19, 0, 19, 10, 19);
    expect_refused(&B, "overlap (with cell ownership");
}

Test(insitu, hole_refused, .timeout = 60)
{
    bad B;
    memset(&B, 0, sizeof B);
    B.p = 2;
    B.dims[0] = B.dims[1] = B.dims[2] = 20;
    B.bad_dims_rank = -1;
    B.own = PVR_OWN_POINTS; /* but the boxes are disjoint: cells 10..11 in none */
    set_box(&B, 0, 0, 19, 0, 19, 0, 10);
    set_box(&B, 1, 0, 19, 0, 19, 11, 19);
    expect_refused(&B, "in no block (with point ownership");
}

Test(insitu, cells_missing_last_plane_refused, .timeout = 60)
{
    bad B;
    memset(&B, 0, sizeof B);
    B.p = 2;
    B.dims[0] = B.dims[1] = B.dims[2] = 20;
    B.bad_dims_rank = -1;
    B.own = PVR_OWN_CELLS; /* the cells tile, but voxel plane z = 19 is nobody's */
    set_box(&B, 0, 0, 19, 0, 19, 0, 9);
    set_box(&B, 1, 0, 19, 0, 19, 10, 18);
    expect_refused(&B, "last voxel plane of some axis is in no block");
}

Test(insitu, pinwheel_refused, .timeout = 60)
{
    /* four boxes around a centre one (x-y planes 0, 8, 16, 23): no plane
     * separates them, though they tile the grid */
    bad B;
    memset(&B, 0, sizeof B);
    B.p = 5;
    B.dims[0] = B.dims[1] = B.dims[2] = 24;
    B.bad_dims_rank = -1;
    B.own = PVR_OWN_POINTS;
    set_box(&B, 0, 0, 16, 0, 8, 0, 23);
    set_box(&B, 1, 16, 23, 0, 16, 0, 23);
    set_box(&B, 2, 8, 23, 16, 23, 0, 23);
    set_box(&B, 3, 0, 8, 8, 23, 0, 23);
    set_box(&B, 4, 8, 16, 8, 16, 0, 23);
    expect_refused(&B, "no axis-aligned plane separates the blocks of ranks");
    /* with the host's own order the same layout is taken */
    memset(B.st, 0, sizeof B.st);
    B.with_order = 1;
    cr_assert(is_run(B.p, 0, bad_body, &B));
    for (int r = 0; r < B.p; r++) cr_assert_eq(B.st[r], PVR_OK, "rank %d: %s", r, B.err[r]);
}

Test(insitu, grid_mismatch_names_the_rank, .timeout = 60)
{
    bad B;
    memset(&B, 0, sizeof B);
    B.p = 3;
    B.dims[0] = B.dims[1] = B.dims[2] = 20;
    B.bad_dims_rank = 2;
    B.own = PVR_OWN_POINTS;
    set_box(&B, 0, 0, 19, 0, 19, 0, 7);
    set_box(&B, 1, 0, 19, 0, 19, 7, 13);
    set_box(&B, 2, 0, 19, 0, 19, 13, 19);
    expect_refused(&B, "rank 2's grid");
}

Test(insitu, update_before_set)
{
    pvr_ctx *ctx;
    pvr_err err = {{0}};
    cr_assert_eq(pvr_ctx_create(NULL, NULL, &ctx, &err), PVR_OK);
    cr_assert_eq(pvr_ctx_update_block(ctx, NULL, NULL, &err), PVR_ESTATE);
    cr_assert(strstr(err.msg, "pvr_ctx_set_block"), "%s", err.msg);
    pvr_ctx_destroy(ctx);
}

/* A rank without a block (NULL descriptor) or with half-given strides
 * still takes part: every rank fails with its name, none waits. */
typedef struct nullrun {
    int which; /* 0: NULL descriptor on rank 1; 1: strides 0 on one axis on rank 2 */
    pvr_status st[3];
    char err[3][PVR_ERR_MAX];
} nullrun;

static void null_body(int rank, pvr_transport *t, void *arg)
{
    nullrun *N = arg;
    pvr_err err = {{0}};
    pvr_ctx *ctx = NULL;
    pvr_block b;
    void *mem = NULL;
    int dims[3] = {16, 16, 16}, lo[3] = {0, 0, 5 * rank}, hi[3] = {15, 15, rank == 2 ? 15 : 5 * rank + 5};
    is_block_make(&b, &mem, PVR_FLOAT32, dims, lo, hi, 0, PVR_OWN_POINTS, STRIDE_DENSE, 0);
    if (N->which == 1 && rank == 2) {
        b.stride[0] = 4;
        b.stride[1] = 64;
    }
    N->st[rank] = pvr_ctx_create(t, NULL, &ctx, &err);
    if (!N->st[rank]) N->st[rank] = pvr_ctx_set_block(ctx, N->which == 0 && rank == 1 ? NULL : &b, &err);
    snprintf(N->err[rank], sizeof N->err[rank], "%s", err.msg);
    pvr_ctx_destroy(ctx);
    free(mem);
}

Test(insitu, missing_block_names_the_rank, .timeout = 60)
{
    static const char *needle[2] = {"rank 1 passed no data pointer", "rank 2: some strides are 0"};
    for (int w = 0; w < 2; w++) {
        nullrun N;
        memset(&N, 0, sizeof N);
        N.which = w;
        cr_assert(is_run(3, 0, null_body, &N));
        for (int r = 0; r < 3; r++) {
            cr_assert_eq(N.st[r], PVR_EINVAL, "rank %d: %s", r, N.err[r]);
            cr_assert(strstr(N.err[r], needle[w]), "rank %d: %s", r, N.err[r]);
        }
    }
}
