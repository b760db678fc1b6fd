/*
 * test_compositor.c - the compositor-only API (pvr/compositor.h) on p
 * threads of a loop job, against a serial blend computed here pixel by
 * pixel in double (no pvr call involved): every strategy, p = 1 .. 7,
 * a new random order every frame (explicit permutations, and orders from
 * random depths with ties), every input format on every rank (mixed
 * across ranks in one frame), every output format, active rectangles (and
 * 8-bit garbage outside them, which must not be read), the whole image,
 * empty layers, roots other than 0, backgrounds. Then the checks: bad
 * orders and mismatched arguments fail on every rank with the message
 * naming the rank, and the next frame still works.
 */
#include <criterion/criterion.h>
#include <criterion/parameterized.h>
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "pvr/pvr.h"
#include "support/threads.h"

#define MAXP 8
#define MAXF 8
#define TOL 2e-5

/* ranks as threads, joined within a bound: tests/support/threads.h */

/* --- frames ----------------------------------------------------------------------- */

static uint64_t rng_next(uint64_t *s)
{
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    return *s >> 33;
}
static double rng_u(uint64_t *s) { return (double)rng_next(s) / 2147483648.0; }
static int rng_i(uint64_t *s, int n) { return (int)(rng_next(s) % (uint64_t)n); }

/* Input kinds of a layer: the three formats, float also as a pvr_image. */
enum { IN_IMAGE, IN_F32, IN_U8, IN_U8S, IN_KINDS };

typedef struct layer_spec {
    int kind;
    int whole;       /* active = NULL */
    pvr_rect active; /* when !whole */
    float *f32;      /* IN_IMAGE / IN_F32: premultiplied floats, 0 outside active */
    unsigned char *u8;
    double *ref;     /* the values the compositor must see, premultiplied (0 outside) */
    double depth;
} layer_spec;

typedef struct frame_spec {
    int explicit_order;
    int order[MAXP]; /* front to back (explicit, or what the depths give) */
    int root, out_kind; /* out_kind: IN_IMAGE, IN_F32, IN_U8, IN_U8S */
    int has_bg;
    float bg[4];
    layer_spec layer[MAXP];
    /* results, on the root */
    pvr_status st[MAXP];
    char msg[MAXP][PVR_ERR_MAX];
    float *out_f;
    unsigned char *out_u8;
    int got_order[MAXP];
} frame_spec;

typedef struct test_run {
    int p, w, h, nframes, shared;
    const char *strategy;
    unsigned flags;
    double tol; /* float outputs */
    pvr_loop_job *job;
    frame_spec fr[MAXF];
    pvr_status open_st[MAXP];
} test_run;

static void make_layer(test_run *tr, layer_spec *l, int kind, uint64_t *s)
{
    const int w = tr->w, h = tr->h;
    const size_t n = (size_t)w * (size_t)h;
    pvr_rect a;
    l->kind = kind;
    l->whole = rng_i(s, 5) == 0;
    if (l->whole) {
        a = (pvr_rect){0, 0, w, h};
    } else if (rng_i(s, 8) == 0) {
        a = (pvr_rect){0, 0, 0, 0}; /* an empty layer */
    } else {
        a.x0 = rng_i(s, w);
        a.x1 = a.x0 + 1 + rng_i(s, w - a.x0);
        a.y0 = rng_i(s, h);
        a.y1 = a.y0 + 1 + rng_i(s, h - a.y0);
    }
    l->active = a;
    l->f32 = calloc(4 * n, sizeof(float));
    l->u8 = malloc(4 * n);
    l->ref = calloc(4 * n, sizeof(double));
    cr_assert(l->f32 && l->u8 && l->ref);
    memset(l->u8, 0xab, 4 * n); /* outside the active rectangle: must not be read */
    for (int y = a.y0; y < a.y1; y++)
        for (int x = a.x0; x < a.x1; x++) {
            size_t i = 4 * ((size_t)y * (size_t)w + (size_t)x);
            int empty = rng_i(s, 6) == 0;
            if (kind == IN_IMAGE || kind == IN_F32) {
                float al = empty ? 0.0f : (float)rng_u(s);
                for (int c = 0; c < 3; c++) l->f32[i + c] = al * (float)rng_u(s);
                l->f32[i + 3] = al;
                for (int c = 0; c < 4; c++) l->ref[i + c] = l->f32[i + c];
            } else if (kind == IN_U8) {
                int al = empty ? 0 : rng_i(s, 256);
                for (int c = 0; c < 3; c++) l->u8[i + c] = (unsigned char)(al ? rng_i(s, al + 1) : 0);
                l->u8[i + 3] = (unsigned char)al;
                for (int c = 0; c < 4; c++) l->ref[i + c] = l->u8[i + c] / 255.0;
            } else {
                int al = empty ? 0 : rng_i(s, 256);
                for (int c = 0; c < 3; c++) l->u8[i + c] = (unsigned char)rng_i(s, 256);
                l->u8[i + 3] = (unsigned char)al;
                for (int c = 0; c < 3; c++) l->ref[i + c] = (l->u8[i + c] / 255.0) * (al / 255.0);
                l->ref[i + 3] = al / 255.0;
            }
        }
}

static void make_frames(test_run *tr, uint64_t seed)
{
    uint64_t s = seed * 7919 + 17;
    for (int f = 0; f < tr->nframes; f++) {
        frame_spec *fs = &tr->fr[f];
        memset(fs, 0, sizeof *fs);
        fs->explicit_order = f % 3 != 2;
        for (int r = 0; r < tr->p; r++) fs->order[r] = r;
        for (int r = tr->p - 1; r > 0; r--) { /* Fisher-Yates */
            int j = rng_i(&s, r + 1), t = fs->order[r];
            fs->order[r] = fs->order[j];
            fs->order[j] = t;
        }
        for (int r = 0; r < tr->p; r++) {
            make_layer(tr, &fs->layer[r], tr->shared ? IN_IMAGE : (f + r + rng_i(&s, 2)) % IN_KINDS, &s);
            fs->layer[r].depth = (double)rng_i(&s, tr->p) - 0.5 * tr->p; /* ties on purpose */
        }
        if (!fs->explicit_order) { /* what the depths say: by depth, ties by rank */
            for (int i = 0; i < tr->p; i++) fs->order[i] = i;
            for (int i = 1; i < tr->p; i++)
                for (int j = i; j > 0 && fs->layer[fs->order[j - 1]].depth > fs->layer[fs->order[j]].depth; j--) {
                    int t = fs->order[j];
                    fs->order[j] = fs->order[j - 1];
                    fs->order[j - 1] = t;
                }
        }
        fs->root = tr->p > 1 ? (f * 3 + 1) % tr->p : 0;
        fs->out_kind = (f + (int)seed) % IN_KINDS;
        fs->has_bg = f % 2 == 1;
        fs->bg[0] = 0.25f;
        fs->bg[1] = 0.5f;
        fs->bg[2] = 1.0f;
        fs->bg[3] = f % 4 == 1 ? 1.0f : 0.5f;
        fs->out_f = calloc(4 * (size_t)tr->w * (size_t)tr->h, sizeof(float));
        fs->out_u8 = calloc(4 * (size_t)tr->w * (size_t)tr->h, 1);
    }
}

static void free_frames(test_run *tr)
{
    for (int f = 0; f < tr->nframes; f++) {
        for (int r = 0; r < tr->p; r++) {
            free(tr->fr[f].layer[r].f32);
            free(tr->fr[f].layer[r].u8);
            free(tr->fr[f].layer[r].ref);
        }
        free(tr->fr[f].out_f);
        free(tr->fr[f].out_u8);
    }
}

static pvr_transport *open_rank(test_run *tr, int rank, pvr_err *err)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_transport_config_default(&cfg);
    cfg.rank = rank;
    cfg.size = tr->p;
    cfg.loop_job = tr->job;
    cfg.timeout_ms = 20000;
    if (pvr_transport_open("loop", &cfg, &t, err)) return NULL;
    return t;
}

static void rank_body(int rank, void *arg)
{
    test_run *tr = arg;
    const size_t n = (size_t)tr->w * (size_t)tr->h;
    pvr_err err = {{0}};
    pvr_transport *t = open_rank(tr, rank, &err);
    pvr_compositor *pc = NULL;
    pvr_image *lim = NULL, *oim = NULL;
    float *lbuf = malloc(4 * n * sizeof(float)), *obuf = malloc(4 * n * sizeof(float));
    unsigned char *o8 = malloc(4 * n);
    if (!t) {
        tr->open_st[rank] = PVR_EINVAL;
        goto out;
    }
    if ((tr->open_st[rank] = pvr_compositor_create(t, tr->w, tr->h, tr->strategy, &pc, &err))) goto out;
    if ((tr->open_st[rank] = pvr_compositor_set_flags(pc, tr->flags, &err))) goto out;
    if (tr->shared) {
        if ((tr->open_st[rank] = pvr_image_create_shared(t, tr->w, tr->h, &lim))) goto out;
    } else if ((tr->open_st[rank] = pvr_image_create(tr->w, tr->h, &lim))) {
        goto out;
    }
    if ((tr->open_st[rank] = pvr_image_create(tr->w, tr->h, &oim))) goto out;
    for (int f = 0; f < tr->nframes; f++) {
        frame_spec *fs = &tr->fr[f];
        layer_spec *ls = &fs->layer[rank];
        pvr_layer in;
        pvr_output out;
        memset(&in, 0, sizeof in);
        memset(&out, 0, sizeof out);
        in.active = ls->whole ? NULL : &ls->active;
        in.depth = ls->depth;
        switch (ls->kind) {
        case IN_IMAGE:
            in.format = PVR_PIXELS_F32;
            memcpy(pvr_image_pixels(lim), ls->f32, 4 * n * sizeof(float));
            pvr_image_set_active(lim, ls->active);
            in.image = lim;
            if (f % 2) in.active = NULL; /* the image's own rectangle */
            break;
        case IN_F32:
            in.format = PVR_PIXELS_F32;
            memcpy(lbuf, ls->f32, 4 * n * sizeof(float));
            in.pixels = lbuf;
            break;
        default:
            in.format = ls->kind == IN_U8 ? PVR_PIXELS_RGBA8 : PVR_PIXELS_RGBA8_STRAIGHT;
            in.pixels = ls->u8;
        }
        out.root = fs->root;
        out.background = fs->has_bg ? fs->bg : NULL;
        switch (fs->out_kind) {
        case IN_IMAGE: out.format = PVR_PIXELS_F32; out.image = oim; break;
        case IN_F32: out.format = PVR_PIXELS_F32; out.pixels = obuf; break;
        case IN_U8: out.format = PVR_PIXELS_RGBA8; out.pixels = o8; break;
        default: out.format = PVR_PIXELS_RGBA8_STRAIGHT; out.pixels = o8;
        }
        err.msg[0] = 0;
        fs->st[rank] = pvr_compositor_run(pc, &in, fs->explicit_order ? fs->order : NULL, &out, NULL, &err);
        snprintf(fs->msg[rank], sizeof fs->msg[rank], "%s", err.msg);
        if (!fs->st[rank]) pvr_compositor_last_order(pc, fs->got_order);
        if (!fs->st[rank] && rank == fs->root) {
            if (fs->out_kind == IN_IMAGE) memcpy(fs->out_f, pvr_image_cpixels(oim), 4 * n * sizeof(float));
            else if (fs->out_kind == IN_F32) memcpy(fs->out_f, obuf, 4 * n * sizeof(float));
            else memcpy(fs->out_u8, o8, 4 * n);
        }
    }
out:
    pvr_compositor_destroy(pc);
    pvr_image_destroy(lim);
    pvr_image_destroy(oim);
    pvr_transport_close(t);
    free(lbuf);
    free(obuf);
    free(o8);
}

static unsigned char ref_u8(double v)
{
    double x = floor(v * 255.0 + 0.5);
    return x <= 0 ? 0 : x >= 255 ? 255 : (unsigned char)x;
}

/* The serial blend, here: front to back in the frame's order, over the
 * background, in the output format; compared with the root's result. */
static void check_frame(test_run *tr, int f)
{
    frame_spec *fs = &tr->fr[f];
    double worst = 0;
    int worst8 = 0;
    for (int r = 0; r < tr->p; r++) {
        cr_assert_eq(fs->st[r], PVR_OK, "frame %d rank %d: %s", f, r, fs->msg[r]);
        for (int i = 0; i < tr->p; i++)
            cr_assert_eq(fs->got_order[i], fs->order[i], "frame %d rank %d: order position %d is %d, not %d", f, r, i,
                         fs->got_order[i], fs->order[i]);
    }
    for (int y = 0; y < tr->h; y++)
        for (int x = 0; x < tr->w; x++) {
            size_t i = 4 * ((size_t)y * (size_t)tr->w + (size_t)x);
            double acc[4] = {0, 0, 0, 0};
            for (int k = 0; k < tr->p; k++) {
                const double *l = fs->layer[fs->order[k]].ref + i;
                double t = 1.0 - acc[3];
                for (int c = 0; c < 4; c++) acc[c] += t * l[c];
            }
            if (fs->has_bg) {
                double t = 1.0 - acc[3], ba = fs->bg[3];
                for (int c = 0; c < 3; c++) acc[c] += t * fs->bg[c] * ba;
                acc[3] += t * ba;
            }
            if (fs->out_kind == IN_IMAGE || fs->out_kind == IN_F32) {
                for (int c = 0; c < 4; c++) {
                    double d = fabs(acc[c] - fs->out_f[i + c]);
                    if (d > worst) worst = d;
                    cr_assert(d <= tr->tol, "frame %d (%s, p %d) pixel (%d,%d) channel %d: %.7f, want %.7f", f,
                              tr->strategy, tr->p, x, y, c, fs->out_f[i + c], acc[c]);
                }
            } else {
                unsigned char want[4];
                if (fs->out_kind == IN_U8S) {
                    for (int c = 0; c < 3; c++) want[c] = acc[3] > 0 ? ref_u8(acc[c] / acc[3]) : 0;
                } else {
                    for (int c = 0; c < 3; c++) want[c] = ref_u8(acc[c]);
                }
                want[3] = ref_u8(acc[3]);
                for (int c = 0; c < 4; c++) {
                    int d = abs((int)want[c] - (int)fs->out_u8[i + c]);
                    /* one level: float rounding at a .5 boundary; the straight
                     * colour of a pixel whose alpha rounds to 0 is undefined */
                    int tol = fs->out_kind == IN_U8S && c < 3 && acc[3] < 0.5 / 255 ? 255 : 1;
                    if (d > worst8) worst8 = d;
                    cr_assert(d <= tol, "frame %d (%s, p %d) 8-bit pixel (%d,%d) channel %d: %d, want %d", f,
                              tr->strategy, tr->p, x, y, c, fs->out_u8[i + c], want[c]);
                }
            }
        }
}

static void run_case(const char *strategy, int p, int w, int h, int nframes, uint64_t seed, int shared, unsigned flags)
{
    test_run *tr = calloc(1, sizeof *tr);
    cr_assert(tr);
    tr->p = p;
    tr->w = w;
    tr->h = h;
    tr->nframes = nframes;
    tr->strategy = strategy;
    tr->shared = shared;
    tr->flags = flags;
    tr->tol = flags & PVR_COMPOSITE_WIRE_F16 ? 4e-3 : TOL;
    make_frames(tr, seed);
    cr_assert_eq(pvr_loop_job_create(p, 0, &tr->job), PVR_OK);
    cr_assert(pvrt_run_threads(p, rank_body, tr, 120000), "%s at p %d did not finish", strategy, p);
    pvr_loop_job_release(tr->job);
    for (int r = 0; r < p; r++) cr_assert_eq(tr->open_st[r], PVR_OK, "rank %d could not set up", r);
    for (int f = 0; f < nframes; f++) check_frame(tr, f);
    cr_expect_eq(pvr_loop_jobs_live(), 0, "a loop job was left behind");
    free_frames(tr);
    free(tr);
}

/* --- every strategy x p ------------------------------------------------------------ */

static const char *const strategies[] = {"serial", "direct-send", "binary-swap", "radix-k", "radix-k:2", "radix-k:3",
                                         "auto"};
#define NSTRAT 7
static const int ps[] = {1, 2, 3, 4, 5, 7};
#define NPS 6

struct cparam {
    int s, p;
};

ParameterizedTestParameters(compositor, equals_serial_blend)
{
    static struct cparam params[NSTRAT * NPS];
    int n = 0;
    for (int s = 0; s < NSTRAT; s++)
        for (int i = 0; i < NPS; i++) params[n++] = (struct cparam){s, ps[i]};
    return cr_make_param_array(struct cparam, params, (size_t)n);
}

ParameterizedTest(struct cparam *cp, compositor, equals_serial_blend, .timeout = 240)
{
    /* odd sizes: uneven strips and halves */
    run_case(strategies[cp->s], cp->p, 53, 37, 6, (uint64_t)(cp->s * 31 + cp->p), 0, 0);
}

/* Several chunks per piece, dense and sparse. */
Test(compositor, large_image_binary_swap_p5, .timeout = 240) { run_case("binary-swap", 5, 300, 190, 3, 99, 0, 0); }
Test(compositor, large_image_radix_k_p7, .timeout = 240) { run_case("radix-k", 7, 300, 190, 3, 98, 0, 0); }
Test(compositor, dense_flag, .timeout = 240) { run_case("direct-send", 3, 64, 48, 3, 5, 0, PVR_COMPOSITE_DENSE); }
/* float16 on the wire (each value rounded once per hop: 4e-3 covers p = 5) */
Test(compositor, wire_f16, .timeout = 240)
{
    run_case("binary-swap", 5, 64, 48, 3, 6, 0, PVR_COMPOSITE_WIRE_F16);
    run_case("radix-k", 3, 64, 48, 3, 7, 0, PVR_COMPOSITE_WIRE_F16);
}

/* Float layers in shared images: peers read them in place. */
Test(compositor, shared_images_in_place, .timeout = 240)
{
    run_case("binary-swap", 4, 64, 40, 4, 7, 1, 0);
    run_case("radix-k", 3, 64, 40, 4, 8, 1, 0);
    run_case("serial", 5, 64, 40, 3, 9, 1, 0);
}

/* One rank, no transport at all. */
Test(compositor, one_rank_without_transport)
{
    pvr_compositor *pc;
    pvr_image *img;
    unsigned char out[4 * 6];
    float bg[4] = {0, 0, 1, 1};
    pvr_err err = {{0}};
    pvr_layer in = {PVR_PIXELS_F32, NULL, NULL, NULL, 0, NULL, NULL};
    pvr_output o = {0, PVR_PIXELS_RGBA8, NULL, out, bg};
    cr_assert_eq(pvr_compositor_create(NULL, 3, 2, "binary-swap", &pc, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_image_create(3, 2, &img), PVR_OK);
    float *px = pvr_image_pixels(img);
    px[0] = 0.5f; /* red at half alpha, top left */
    px[3] = 0.5f;
    pvr_image_set_active(img, (pvr_rect){0, 0, 1, 1});
    in.image = img;
    cr_assert_eq(pvr_compositor_run(pc, &in, NULL, &o, NULL, &err), PVR_OK, "%s", err.msg);
    /* 0.5 red over opaque blue: (0.5, 0, 0.5, 1); elsewhere blue */
    cr_expect(out[0] == 128 && out[1] == 0 && out[2] == 128 && out[3] == 255, "%d %d %d %d", out[0], out[1], out[2],
              out[3]);
    cr_expect(out[4] == 0 && out[5] == 0 && out[6] == 255 && out[7] == 255);
    pvr_image_destroy(img);
    pvr_compositor_destroy(pc);
}

/* --- refusals ---------------------------------------------------------------------- */

typedef struct bad_run {
    int p, w, h;
    int order[MAXP][MAXP];
    int use_order[MAXP];
    int root[MAXP];
    int bad_active_rank; /* -1: none */
    int bad_strategy_rank;
    pvr_status st[MAXP], after[MAXP];
    char msg[MAXP][PVR_ERR_MAX + 16], after_msg[MAXP][PVR_ERR_MAX];
    pvr_loop_job *job;
} bad_run;

static void bad_body(int rank, void *arg)
{
    bad_run *br = arg;
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_compositor *pc = NULL;
    pvr_err err = {{0}};
    unsigned char *px = calloc(4 * (size_t)br->w * (size_t)br->h, 1), *o8 = calloc(4 * (size_t)br->w * (size_t)br->h, 1);
    pvr_rect outside = {0, 0, br->w + 1, br->h};
    int good[MAXP];
    pvr_transport_config_default(&cfg);
    cfg.rank = rank;
    cfg.size = br->p;
    cfg.loop_job = br->job;
    cfg.timeout_ms = 20000;
    br->st[rank] = br->after[rank] = PVR_ESTATE;
    if (pvr_transport_open("loop", &cfg, &t, &err) ||
        pvr_compositor_create(t, br->w, br->h, rank == br->bad_strategy_rank ? "serial" : "direct-send", &pc, &err)) {
        snprintf(br->msg[rank], sizeof br->msg[rank], "setup: %s", err.msg);
        goto out;
    }
    {
        pvr_layer in = {PVR_PIXELS_RGBA8, NULL, px, rank == br->bad_active_rank ? &outside : NULL, (double)rank, NULL, NULL};
        pvr_output o = {br->root[rank], PVR_PIXELS_RGBA8, NULL, o8, NULL};
        br->st[rank] = pvr_compositor_run(pc, &in, br->use_order[rank] ? br->order[rank] : NULL, &o, NULL, &err);
        snprintf(br->msg[rank], sizeof br->msg[rank], "%s", err.msg);
    }
    {
        /* the next frame, with good arguments, works */
        pvr_layer in = {PVR_PIXELS_RGBA8, NULL, px, NULL, 0, NULL, NULL};
        pvr_output o = {0, PVR_PIXELS_RGBA8, NULL, o8, NULL};
        for (int i = 0; i < br->p; i++) good[i] = br->p - 1 - i;
        err.msg[0] = 0;
        pvr_compositor_destroy(pc); /* a fresh one with the same strategy everywhere */
        pc = NULL;
        if (pvr_compositor_create(t, br->w, br->h, "direct-send", &pc, &err)) goto out;
        br->after[rank] = pvr_compositor_run(pc, &in, good, &o, NULL, &err);
        snprintf(br->after_msg[rank], sizeof br->after_msg[rank], "%s", err.msg);
    }
out:
    pvr_compositor_destroy(pc);
    pvr_transport_close(t);
    free(px);
    free(o8);
}

static bad_run *bad_setup(int p)
{
    bad_run *br = calloc(1, sizeof *br);
    cr_assert(br);
    br->p = p;
    br->w = 16;
    br->h = 8;
    br->bad_active_rank = br->bad_strategy_rank = -1;
    for (int r = 0; r < p; r++) {
        br->use_order[r] = 1;
        for (int i = 0; i < p; i++) br->order[r][i] = i;
    }
    return br;
}

/* Runs it; every rank must fail with EINVAL and a message containing
 * `what` (the rank at fault: `own`, when given, instead), and the next
 * frame must succeed everywhere. */
static void bad_check(bad_run *br, const char *what, int fault_rank, const char *own)
{
    cr_assert_eq(pvr_loop_job_create(br->p, 0, &br->job), PVR_OK);
    cr_assert(pvrt_run_threads(br->p, bad_body, br, 60000), "a refusal did not end on every rank");
    pvr_loop_job_release(br->job);
    for (int r = 0; r < br->p; r++) {
        const char *want = r == fault_rank && own ? own : what;
        cr_expect_eq(br->st[r], PVR_EINVAL, "rank %d: status %d (%s)", r, br->st[r], br->msg[r]);
        cr_expect(strstr(br->msg[r], want) != NULL, "rank %d: '%s' does not say '%s'", r, br->msg[r], want);
        cr_expect_eq(br->after[r], PVR_OK, "rank %d: the next frame failed: %s", r, br->after_msg[r]);
    }
    cr_expect_eq(pvr_loop_jobs_live(), 0);
    free(br);
}

Test(compositor, refuses_a_repeat_in_the_order)
{
    bad_run *br = bad_setup(3);
    for (int r = 0; r < 3; r++) br->order[r][2] = 0; /* 0 1 0 */
    bad_check(br, "not a permutation", -1, NULL);
}

Test(compositor, refuses_a_rank_out_of_range)
{
    bad_run *br = bad_setup(5);
    for (int r = 0; r < 5; r++) br->order[r][4] = 5;
    bad_check(br, "entry 4 is 5 (no such rank)", -1, NULL);
}

Test(compositor, refuses_orders_that_differ_between_ranks)
{
    bad_run *br = bad_setup(3);
    br->order[2][0] = 1; /* rank 2: 1 0 2, the others 0 1 2 */
    br->order[2][1] = 0;
    bad_check(br, "rank 2's order differs from rank 0's", -1, NULL);
}

Test(compositor, refuses_an_order_on_some_ranks_only)
{
    bad_run *br = bad_setup(4);
    br->use_order[1] = 0;
    bad_check(br, "rank 1 passed no order", -1, NULL);
}

Test(compositor, refuses_roots_that_differ)
{
    bad_run *br = bad_setup(3);
    br->root[1] = 2;
    bad_check(br, "rank 1's root differs", -1, NULL);
}

Test(compositor, refuses_a_root_out_of_range)
{
    bad_run *br = bad_setup(3);
    for (int r = 0; r < 3; r++) br->root[r] = 3;
    bad_check(br, "root 3 is not a rank of 3", -1, NULL);
}

Test(compositor, refuses_strategies_that_differ)
{
    bad_run *br = bad_setup(3);
    br->bad_strategy_rank = 1;
    bad_check(br, "rank 1's strategy differs", -1, NULL);
}

Test(compositor, bad_arguments_on_one_rank_fail_every_rank)
{
    bad_run *br = bad_setup(3);
    br->bad_active_rank = 2;
    bad_check(br, "rank 2 refused its own arguments", 2, "leaves the 16x8 image");
}

Test(compositor, refuses_bad_create_arguments)
{
    pvr_compositor *pc = (pvr_compositor *)&pc;
    pvr_err err = {{0}};
    cr_expect_eq(pvr_compositor_create(NULL, 0, 4, "serial", &pc, &err), PVR_EINVAL);
    cr_expect(pc == NULL);
    cr_expect(strstr(err.msg, "0x4") != NULL, "%s", err.msg);
    cr_expect_eq(pvr_compositor_create(NULL, 4, 4, "binary-sway", &pc, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "unknown strategy 'binary-sway'") != NULL, "%s", err.msg);
    cr_assert_eq(pvr_compositor_create(NULL, 4, 4, "radix-k:2", &pc, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvr_compositor_set_flags(pc, PVR_COMPOSITE_WIRE_F16 | PVR_COMPOSITE_WIRE_U8, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "two wire formats") != NULL, "%s", err.msg);
    {
        unsigned char px[64], out[64];
        pvr_layer in = {7, NULL, px, NULL, 0, NULL, NULL};
        pvr_output o = {0, PVR_PIXELS_RGBA8, NULL, out, NULL};
        float bg[4] = {0, 0, 2, 1};
        cr_expect_eq(pvr_compositor_run(pc, &in, NULL, &o, NULL, &err), PVR_EINVAL);
        cr_expect(strstr(err.msg, "layer format 7") != NULL, "%s", err.msg);
        in.format = PVR_PIXELS_RGBA8;
        o.background = bg;
        cr_expect_eq(pvr_compositor_run(pc, &in, NULL, &o, NULL, &err), PVR_EINVAL);
        cr_expect(strstr(err.msg, "background channel 2") != NULL, "%s", err.msg);
        o.background = NULL;
        o.pixels = NULL;
        cr_expect_eq(pvr_compositor_run(pc, &in, NULL, &o, NULL, &err), PVR_EINVAL);
        cr_expect(strstr(err.msg, "no output image or pixels") != NULL, "%s", err.msg);
        o.pixels = out;
        in.depth = NAN;
        cr_expect_eq(pvr_compositor_run(pc, &in, NULL, &o, NULL, &err), PVR_EINVAL);
        cr_expect(strstr(err.msg, "depth is not finite") != NULL, "%s", err.msg);
        in.depth = 1;
        cr_expect_eq(pvr_compositor_run(pc, &in, NULL, &o, NULL, &err), PVR_OK, "%s", err.msg);
    }
    pvr_compositor_destroy(pc);
}

/* --- the example, as processes over shm ---------------------------------------------- */

#include "support/launch.h"

/* Reads a P7 RGB_ALPHA file as written by the example; NULL on any mismatch. */
static unsigned char *read_pam(const char *path, int w, int h)
{
    char head[256];
    FILE *fp = fopen(path, "rb");
    unsigned char *px = NULL;
    int n;
    if (!fp) return NULL;
    n = snprintf(head, sizeof head, "P7\nWIDTH %d\nHEIGHT %d\nDEPTH 4\nMAXVAL 255\nTUPLTYPE RGB_ALPHA\nENDHDR\n", w, h);
    char got[256];
    if (fread(got, 1, (size_t)n, fp) == (size_t)n && memcmp(got, head, (size_t)n) == 0) {
        px = malloc(4 * (size_t)w * (size_t)h);
        if (px && fread(px, 4, (size_t)w * (size_t)h, fp) != (size_t)w * (size_t)h) {
            free(px);
            px = NULL;
        }
    }
    fclose(fp);
    return px;
}

/* The example's layers as its header describes them, blended here in the
 * last frame's order over its background, against its output. */
static void example_check(const char *backend, int p, int frames)
{
    static const unsigned char pal[6][3] = {{230, 60, 50}, {60, 200, 80}, {50, 110, 230},
                                            {240, 200, 40}, {200, 60, 220}, {40, 210, 220}};
    const int w = 96, h = 64;
    char path[512], size[32], nfr[16];
    pvrt_result r;
    unsigned char *img;
    snprintf(path, sizeof path, "%s/tests/compositor-example-%s-%d.pam", PVR_BUILD_DIR, backend, p);
    snprintf(size, sizeof size, "%dx%d", w, h);
    snprintf(nfr, sizeof nfr, "%d", frames);
    remove(path);
    {
        const char *args[] = {"-s", size, "-n", nfr, "-c", p == 3 ? "binary-swap" : "radix-k", "-o", path, NULL};
        cr_assert_eq(pvrt_run_job(backend, p, "examples/composite-only", args, 90000, &r), 0);
    }
    cr_assert(!r.timed_out, "the example timed out:\n%s", r.out);
    cr_assert_eq(r.exit_code, 0, "the example failed (exit %d):\n%s", r.exit_code, r.out);
    pvrt_result_free(&r);
    cr_assert((img = read_pam(path, w, h)) != NULL, "no image in %s", path);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            double acc[4] = {0, 0, 0, 0}, bg[3] = {0.1f, 0.1f, 0.15f};
            for (int i = 0; i < p; i++) {
                int k = (i + frames - 1) % p; /* the last frame's order */
                long cx = (long)w * (k + 1) / (p + 1), cy = h / 2 + (k % 2 ? h / 8 : -(h / 8)), rad = h / 3;
                long dx = 2 * x + 1 - 2 * cx, dy = 2 * y + 1 - 2 * cy;
                double a = dx * dx + dy * dy <= 4 * rad * rad ? 170 / 255.0 : 0, t = 1 - acc[3];
                for (int c = 0; c < 3; c++) acc[c] += t * a * pal[k % 6][c] / 255.0;
                acc[3] += t * a;
            }
            for (int c = 0; c < 3; c++) acc[c] += (1 - acc[3]) * bg[c];
            for (int c = 0; c < 3; c++) {
                int want = (int)floor(acc[c] * 255 + 0.5), got = img[4 * (y * w + x) + c];
                cr_assert(abs(want - got) <= 1, "%s p %d pixel (%d,%d) channel %d: %d, want %d", backend, p, x, y, c,
                          got, want);
            }
            cr_assert_eq(img[4 * (y * w + x) + 3], 255);
        }
    free(img);
    remove(path);
    /* left-over /dev/shm segments: tests/run.sh checks after the suites (a
     * count here would see the other test's job, which runs in parallel) */
}

Test(compositor, example_over_shm_p3, .timeout = 120) { example_check("shm", 3, 4); }
Test(compositor, example_over_shm_p4, .timeout = 120) { example_check("shm", 4, 3); }

/* --- pvr-bench compositor: runs, and the API's image is pvr_composite's ------------ */

static void bench_smoke(const char *backend, const char *procs, int want_rows)
{
    char bench[512], csv[512], line[512];
    pvrt_result r;
    FILE *fp;
    int rows = 0;
    pvrt_build_path(bench, sizeof bench, "bin/pvr-bench");
    snprintf(csv, sizeof csv, "%s/tests/compositor-bench-%s.csv", PVR_BUILD_DIR, backend);
    remove(csv);
    char *argv[] = {bench,      "compositor", "--backend", (char *)backend, "--procs", (char *)procs, "--sizes",
                    "48,61",    "--frames",   "3",         "--warmup",      "1",       "--strategies",
                    "binary-swap,radix-k", "--csv", csv, NULL};
    cr_assert_eq(pvrt_run(argv, NULL, 120000, &r), 0);
    cr_assert(!r.timed_out && r.exit_code == 0, "pvr-bench compositor failed (exit %d):\n%s", r.exit_code, r.out);
    pvrt_result_free(&r);
    cr_assert((fp = fopen(csv, "r")) != NULL);
    cr_assert(fgets(line, sizeof line, fp) && strstr(line, "paired_overhead_pct"));
    while (fgets(line, sizeof line, fp)) {
        char *f = line;
        double diff;
        for (int k = 0; k < 10 && f; k++) f = strchr(f, ',') ? strchr(f, ',') + 1 : NULL;
        cr_assert(f && sscanf(f, "%lf", &diff) == 1, "bad row %s", line);
        /* the same images and order through both paths (binary-swap may
         * pair differently at odd p: rounding only) */
        cr_expect(diff <= 1e-6, "the API's image differs from pvr_composite's by %g: %s", diff, line);
        rows++;
    }
    fclose(fp);
    remove(csv);
    cr_expect_eq(rows, want_rows);
}

Test(compositor, bench_smoke_loop, .timeout = 150) { bench_smoke("loop", "2,3", 8); }
Test(compositor, bench_smoke_shm, .timeout = 150) { bench_smoke("shm", "2", 4); }

Test(compositor, example_over_mpi_p3, .timeout = 150)
{
    if (!pvrt_have_mpirun()) cr_skip_test("no mpirun");
    example_check("mpi", 3, 5);
}

/* --- orders from per-rank bounds and the camera ------------------------------ */

/* Truth by rays, independent of pvr: from the eye (or, orthographic, along
 * the view direction) through random points of every box, the boxes a ray
 * enters in increasing entry distance must appear in the same order. */
static int ray_box(const double o[3], const double d[3], const double *b, double *tin)
{
    double t0 = -1e300, t1 = 1e300;
    for (int a = 0; a < 3; a++) {
        if (fabs(d[a]) < 1e-300) {
            if (o[a] <= b[a] || o[a] >= b[3 + a]) return 0;
            continue;
        }
        double u = (b[a] - o[a]) / d[a], v = (b[3 + a] - o[a]) / d[a];
        if (u > v) { double w = u; u = v; v = w; }
        if (u > t0) t0 = u;
        if (v < t1) t1 = v;
    }
    if (t1 - t0 <= 1e-9 || t1 <= 1e-9) return 0; /* missed, grazed, or behind */
    *tin = t0 > 0 ? t0 : 0;
    return 1;
}

/* 0 when order agrees with every sampled ray; else the first pair out of
 * order in *bad_a (seen first) and *bad_b. */
static int order_violation(int p, const double (*box)[6], const pvr_camera *cam, const int *order, uint64_t *s,
                           int *bad_a, int *bad_b)
{
    int pos[MAXP];
    for (int i = 0; i < p; i++) pos[order[i]] = i;
    for (int r = 0; r < p; r++)
        for (int k = 0; k < 300; k++) {
            double q[3], o[3], d[3], t[MAXP];
            int hit[MAXP];
            for (int a = 0; a < 3; a++) q[a] = box[r][a] + (0.02 + 0.96 * rng_u(s)) * (box[r][3 + a] - box[r][a]);
            for (int a = 0; a < 3; a++) {
                if (cam->ortho) {
                    d[a] = cam->fwd[a];
                    o[a] = q[a] - 1000.0 * d[a];
                } else {
                    o[a] = cam->eye[a];
                    d[a] = q[a] - o[a];
                }
            }
            for (int j = 0; j < p; j++) hit[j] = ray_box(o, d, box[j], &t[j]);
            for (int i = 0; i < p; i++)
                for (int j = 0; j < p; j++)
                    if (hit[i] && hit[j] && t[i] + 1e-9 < t[j] && pos[i] > pos[j]) {
                        *bad_a = i;
                        *bad_b = j;
                        return 1;
                    }
        }
    return 0;
}

typedef struct bounds_run {
    int p, w, h;
    const char *strategy;
    double box[MAXP][6];
    pvr_camera cam;
    float color[MAXP][4]; /* premultiplied, every pixel of rank r's layer */
    pvr_loop_job *job;
    pvr_status st[MAXP];
    char msg[MAXP][PVR_ERR_MAX];
    int order[MAXP];
    float *out; /* root 0's image */
} bounds_run;

static void bounds_body(int rank, void *arg)
{
    bounds_run *br = arg;
    const size_t n = (size_t)br->w * (size_t)br->h;
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_compositor *pc = NULL;
    pvr_err err = {{0}};
    float *px = malloc(4 * n * sizeof(float));
    pvr_transport_config_default(&cfg);
    cfg.rank = rank;
    cfg.size = br->p;
    cfg.loop_job = br->job;
    cfg.timeout_ms = 20000;
    br->st[rank] = PVR_ESTATE;
    if (!px || pvr_transport_open("loop", &cfg, &t, &err) ||
        pvr_compositor_create(t, br->w, br->h, br->strategy, &pc, &err)) {
        snprintf(br->msg[rank], sizeof br->msg[rank], "%s", err.msg);
        goto out;
    }
    for (size_t i = 0; i < n; i++) memcpy(px + 4 * i, br->color[rank], sizeof br->color[rank]);
    {
        pvr_layer in = {PVR_PIXELS_F32, NULL, px, NULL, 0, br->box[rank], &br->cam};
        pvr_output o = {0, PVR_PIXELS_F32, NULL, br->out, NULL};
        br->st[rank] = pvr_compositor_run(pc, &in, NULL, &o, NULL, &err);
        snprintf(br->msg[rank], sizeof br->msg[rank], "%s", err.msg);
        if (!br->st[rank] && rank == 0) pvr_compositor_last_order(pc, br->order);
    }
out:
    pvr_compositor_destroy(pc);
    pvr_transport_close(t);
    free(px);
}

/* A gx x gy x gz grid of uneven boxes over [0, 1]^3 (shuffled rank
 * numbering). */
static void make_grid(bounds_run *br, int gx, int gy, int gz, uint64_t *s)
{
    double cut[3][MAXP + 1];
    const int g[3] = {gx, gy, gz};
    int perm[MAXP], r = 0;
    br->p = gx * gy * gz;
    for (int a = 0; a < 3; a++) {
        cut[a][0] = 0.0;
        for (int i = 1; i <= g[a]; i++) cut[a][i] = cut[a][i - 1] + 0.5 + rng_u(s);
        for (int i = 1; i <= g[a]; i++) cut[a][i] /= cut[a][g[a]];
    }
    for (int i = 0; i < br->p; i++) perm[i] = i;
    for (int i = br->p - 1; i > 0; i--) {
        int j = rng_i(s, i + 1), x = perm[i];
        perm[i] = perm[j];
        perm[j] = x;
    }
    for (int k = 0; k < gz; k++)
        for (int j = 0; j < gy; j++)
            for (int i = 0; i < gx; i++, r++) {
                double *b = br->box[perm[r]];
                const int idx[3] = {i, j, k};
                for (int a = 0; a < 3; a++) {
                    b[a] = cut[a][idx[a]];
                    b[3 + a] = cut[a][idx[a] + 1];
                }
            }
}

/* Runs one composite; checks every rank's status and returns the order. */
static void bounds_go(bounds_run *br)
{
    br->out = calloc(4 * (size_t)br->w * (size_t)br->h, sizeof(float));
    cr_assert(br->out);
    cr_assert_eq(pvr_loop_job_create(br->p, 0, &br->job), PVR_OK);
    cr_assert(pvrt_run_threads(br->p, bounds_body, br, 60000), "a bounds run did not end on every rank");
    pvr_loop_job_release(br->job);
}

static void bounds_case(const char *strategy, int gx, int gy, int gz, int ortho, uint64_t seed)
{
    static const double eyes[][3] = {
        {-2.0, -2.5, -3.0}, {3.0, 0.4, 0.5},   /* outside; inside the range on y and z */
        {0.5, 0.5, 4.0},    {0.3, -3.0, 0.7},  /* inside on x and y; on x and z */
        {0.61, 0.37, 0.52}, {-0.5, 2.0, 0.45}, /* inside the grid; inside on z only */
    };
    uint64_t s = seed;
    for (size_t e = 0; e < sizeof eyes / sizeof eyes[0]; e++) {
        bounds_run *br = calloc(1, sizeof *br);
        const double focus[3] = {0.5, 0.5, 0.5}, up[3] = {0.0, 0.0, 1.0}, up2[3] = {0.0, 1.0, 0.0};
        double eye[3];
        int a, b;
        cr_assert(br);
        memcpy(eye, eyes[e], sizeof eye);
        if (e == 4 && ortho) eye[2] += 3.0; /* orthographic: an eye outside, looking down */
        br->strategy = strategy;
        br->w = 9;
        br->h = 7;
        make_grid(br, gx, gy, gz, &s);
        cr_assert_eq(pvr_camera_lookat(&br->cam, eye, focus, fabs(eye[0] - 0.5) + fabs(eye[1] - 0.5) < 1e-9 ? up2 : up,
                                       40.0, ortho, br->w, br->h),
                     PVR_OK);
        for (int r = 0; r < br->p; r++) {
            float al = 0.2f + 0.6f * (float)rng_u(&s);
            for (int c = 0; c < 3; c++) br->color[r][c] = al * (float)rng_u(&s);
            br->color[r][3] = al;
        }
        bounds_go(br);
        for (int r = 0; r < br->p; r++)
            cr_assert_eq(br->st[r], PVR_OK, "%s %dx%dx%d eye %zu rank %d: %s", strategy, gx, gy, gz, e, r, br->msg[r]);
        cr_expect_not(order_violation(br->p, (const double(*)[6])br->box, &br->cam, br->order, &s, &a, &b),
                      "%s %dx%dx%d %s eye (%g, %g, %g): a ray meets rank %d before rank %d, the order puts it after",
                      strategy, gx, gy, gz, ortho ? "ortho" : "persp", eye[0], eye[1], eye[2], a, b);
        {
            /* the image: a serial blend in that (checked) order, here in double */
            double ref[4] = {0, 0, 0, 0};
            for (int i = 0; i < br->p; i++)
                for (int c = 0; c < 4; c++) ref[c] += (1.0 - ref[3]) * br->color[br->order[i]][c];
            for (size_t i = 0; i < (size_t)br->w * (size_t)br->h; i++)
                for (int c = 0; c < 4; c++)
                    cr_assert(fabs(br->out[4 * i + c] - ref[c]) < TOL, "%s pixel %zu channel %d: %g, want %g", strategy,
                              i, c, (double)br->out[4 * i + c], ref[c]);
        }
        free(br->out);
        free(br);
    }
    cr_expect_eq(pvr_loop_jobs_live(), 0);
}

Test(compositor, bounds_order_z_slabs_serial, .timeout = 120) { bounds_case("serial", 1, 1, 5, 0, 11); }
Test(compositor, bounds_order_x_slabs_binary_swap, .timeout = 120) { bounds_case("binary-swap", 4, 1, 1, 0, 12); }
Test(compositor, bounds_order_2x2x2_direct_send, .timeout = 120) { bounds_case("direct-send", 2, 2, 2, 0, 13); }
Test(compositor, bounds_order_3x2x1_radix_k, .timeout = 120) { bounds_case("radix-k", 3, 2, 1, 0, 14); }
Test(compositor, bounds_order_1x3x2_ortho, .timeout = 120) { bounds_case("binary-swap", 1, 3, 2, 1, 15); }
Test(compositor, bounds_order_one_rank, .timeout = 60) { bounds_case("serial", 1, 1, 1, 0, 16); }

/* Slabs seen from outside their range: the one correct order, by hand. */
Test(compositor, bounds_order_slabs_unique, .timeout = 60)
{
    bounds_run *br = calloc(1, sizeof *br);
    const double eye[3] = {0.5, 0.5, -3.0}, focus[3] = {0.5, 0.5, 0.5}, up[3] = {0, 1, 0};
    const int want[4] = {2, 0, 3, 1}; /* z ranges: rank 2 lowest, then 0, 3, 1 */
    const double z[4][2] = {{0.25, 0.5}, {0.75, 1.0}, {0.0, 0.25}, {0.5, 0.75}};
    cr_assert(br);
    br->p = 4;
    br->w = 4;
    br->h = 4;
    br->strategy = "direct-send";
    for (int r = 0; r < 4; r++) {
        double b[6] = {0, 0, z[r][0], 1, 1, z[r][1]};
        memcpy(br->box[r], b, sizeof b);
        br->color[r][r % 3] = 0.5f;
        br->color[r][3] = 0.5f;
    }
    cr_assert_eq(pvr_camera_lookat(&br->cam, eye, focus, up, 40.0, 0, br->w, br->h), PVR_OK);
    bounds_go(br);
    for (int r = 0; r < 4; r++) cr_assert_eq(br->st[r], PVR_OK, "rank %d: %s", r, br->msg[r]);
    for (int i = 0; i < 4; i++) cr_expect_eq(br->order[i], want[i], "place %d: rank %d, want %d", i, br->order[i], want[i]);
    free(br->out);
    free(br);
}

/* Four boxes in a pinwheel: no axis-aligned plane separates them. */
Test(compositor, bounds_refuses_interlocking_boxes, .timeout = 60)
{
    bounds_run *br = calloc(1, sizeof *br);
    const double eye[3] = {1.0, 1.0, 5.0}, focus[3] = {1.0, 1.0, 0.5}, up[3] = {0, 1, 0};
    const double pin[4][6] = {{0, 0, 0, 2, 1, 1}, {2, 0, 0, 3, 2, 1}, {1, 2, 0, 3, 3, 1}, {0, 1, 0, 1, 3, 1}};
    cr_assert(br);
    br->p = 5;
    br->w = 4;
    br->h = 4;
    br->strategy = "serial";
    for (int r = 0; r < 4; r++) memcpy(br->box[r + 1], pin[r], sizeof pin[r]);
    { /* rank 0 above them all, separable */
        const double b[6] = {0, 0, 1, 3, 3, 2};
        memcpy(br->box[0], b, sizeof b);
    }
    cr_assert_eq(pvr_camera_lookat(&br->cam, eye, focus, up, 40.0, 0, br->w, br->h), PVR_OK);
    bounds_go(br);
    for (int r = 0; r < 5; r++) {
        cr_expect_eq(br->st[r], PVR_EINVAL, "rank %d: status %d", r, br->st[r]);
        cr_expect(strstr(br->msg[r], "ranks 1, 2, 3, 4") != NULL, "rank %d: '%s' does not name ranks 1..4", r,
                  br->msg[r]);
    }
    free(br->out);
    free(br);
    cr_expect_eq(pvr_loop_jobs_live(), 0);
}

/* --- pvr_stats_reduce --------------------------------------------------------- */

typedef struct stats_run {
    int p, nan_rank;
    pvr_loop_job *job;
    pvr_status st[MAXP];
    char msg[MAXP][PVR_ERR_MAX];
    pvr_stats_summary got[MAXP];
} stats_run;

/* rank r's known input for field f */
static double stats_in(int r, int f) { return (f % 2 ? -1.0 : 1.0) * (double)((r * 7 + f * 3) % 11) + 0.25 * f; }

static void stats_body(int rank, void *arg)
{
    stats_run *sr = arg;
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err = {{0}};
    pvr_local_stats mine;
    double *v = (double *)&mine;
    pvr_transport_config_default(&cfg);
    cfg.rank = rank;
    cfg.size = sr->p;
    cfg.loop_job = sr->job;
    cfg.timeout_ms = 20000;
    sr->st[rank] = PVR_ESTATE;
    if (pvr_transport_open("loop", &cfg, &t, &err)) {
        snprintf(sr->msg[rank], sizeof sr->msg[rank], "%s", err.msg);
        return;
    }
    for (int f = 0; f < PVR_STATS_NFIELDS; f++) v[f] = stats_in(rank, f);
    if (rank == sr->nan_rank) mine.samples = NAN;
    sr->st[rank] = pvr_stats_reduce(t, &mine, &sr->got[rank], &err);
    snprintf(sr->msg[rank], sizeof sr->msg[rank], "%s", err.msg);
    pvr_transport_close(t);
}

static void stats_case(int p, int nan_rank)
{
    stats_run *sr = calloc(1, sizeof *sr);
    cr_assert(sr);
    sr->p = p;
    sr->nan_rank = nan_rank;
    cr_assert_eq(pvr_loop_job_create(p, 0, &sr->job), PVR_OK);
    cr_assert(pvrt_run_threads(p, stats_body, sr, 60000), "stats at p %d did not end", p);
    pvr_loop_job_release(sr->job);
    for (int r = 0; r < p; r++) {
        const pvr_stats_summary *g = &sr->got[r];
        const double *mx = (const double *)&g->max, *mn = (const double *)&g->min, *me = (const double *)&g->mean,
                     *su = (const double *)&g->sum, *ar = (const double *)&g->max_rank;
        if (nan_rank >= 0) {
            cr_expect_eq(sr->st[r], PVR_EINVAL, "rank %d: status %d", r, sr->st[r]);
            cr_expect(strstr(sr->msg[r], "samples") && strstr(sr->msg[r], "rank 1"), "rank %d: '%s'", r, sr->msg[r]);
            continue;
        }
        cr_assert_eq(sr->st[r], PVR_OK, "p %d rank %d: %s", p, r, sr->msg[r]);
        cr_expect_eq(g->ranks, p);
        for (int f = 0; f < PVR_STATS_NFIELDS; f++) {
            double hi = -1e300, lo = 1e300, sum = 0;
            int arg = -1;
            for (int q = 0; q < p; q++) {
                double x = stats_in(q, f);
                if (x > hi) { hi = x; arg = q; }
                if (x < lo) lo = x;
                sum += x;
            }
            cr_expect_eq(mx[f], hi, "p %d rank %d field %d max %g, want %g", p, r, f, mx[f], hi);
            cr_expect_eq(mn[f], lo, "p %d rank %d field %d min %g, want %g", p, r, f, mn[f], lo);
            cr_expect(fabs(su[f] - sum) < 1e-12, "p %d rank %d field %d sum %g, want %g", p, r, f, su[f], sum);
            cr_expect(fabs(me[f] - sum / p) < 1e-12, "p %d rank %d field %d mean %g, want %g", p, r, f, me[f], sum / p);
            cr_expect_eq((int)ar[f], arg, "p %d rank %d field %d max at rank %g, want %d", p, r, f, ar[f], arg);
        }
    }
    free(sr);
    cr_expect_eq(pvr_loop_jobs_live(), 0);
}

Test(compositor, stats_reduce_p1, .timeout = 60) { stats_case(1, -1); }
Test(compositor, stats_reduce_p3, .timeout = 60) { stats_case(3, -1); }
Test(compositor, stats_reduce_p8, .timeout = 60) { stats_case(8, -1); }
Test(compositor, stats_reduce_refuses_nan_on_every_rank, .timeout = 60) { stats_case(3, 1); }

Test(compositor, stats_reduce_without_transport)
{
    pvr_local_stats mine = {0};
    pvr_stats_summary s;
    pvr_composite_stats cs = {0};
    pvr_err err = {{0}};
    cs.bytes_sent = 100;
    cs.messages_sent = 3;
    mine.render = 0.5;
    pvr_stats_add_composite(&mine, &cs);
    pvr_stats_add_composite(&mine, &cs);
    cr_assert_eq(pvr_stats_reduce(NULL, &mine, &s, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(s.ranks, 1);
    cr_expect_eq(s.max.render, 0.5);
    cr_expect_eq(s.sum.bytes_sent, 200.0);
    cr_expect_eq(s.mean.messages_sent, 6.0);
    cr_expect_eq(pvr_stats_reduce(NULL, NULL, &s, &err), PVR_EINVAL);
    cr_expect(strstr(err.msg, "no stats") != NULL, "'%s'", err.msg);
}
