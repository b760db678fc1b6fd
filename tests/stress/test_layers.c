/*
 * test_layers.c - stress case (a): 10,000 layers of opacity 1e-4 (and a
 * colour that varies per layer) composited in each strategy's order, with
 * float "over" as the library does it, against a long-double reference.
 *
 * The bound (written once, used by every test below):
 *   u = 2^-24 = 6.0e-8 (float unit roundoff). One over step
 *   d' = s + (1 - a_s) d makes three roundings (the subtraction, the
 *   product, the sum), so it adds at most ~2u relative error to the
 *   accumulated value, and errors already present are carried with a factor
 *   <= 1 (the accumulated opacity stays below 1 - e^-1 = 0.63, so 1 - a_s
 *   never amplifies an error in a_s by more than 1/(1-0.63) = 2.7, and only
 *   through the tiny term a_s * d).
 *   - A balanced binary tree (binary-swap's order) has depth
 *     ceil(log2 10^4) = 14: worst case 14 levels * 3u * 2.7 = 6.8e-6.
 *   - A sequential chain (serial: front to back; direct-send: front to
 *     back within each strip) has 10^4 steps: the worst case is
 *     10^4 * 2u = 1.2e-3, but round-to-nearest errors are unbiased and
 *     decorrelate from step to step (the increment (1 - A) a moves by
 *     a^2 = 1e-8, i.e. ~0.2 ulp, per step), so they add like a random walk:
 *     sqrt(10^4) * 2u = 1.2e-5 (one sigma), and 1e-4 is ~8 sigma.
 * So every order must come within 1e-4 relative of the reference (the
 * issue's bound), and two orders within 1e-4 relative of each other; the
 * tree must also meet its worst-case bound 1e-5.
 *   - Back to front (acc = layer over acc; no strategy composites this way,
 *     but pvr_image_over allows it) is different: every step multiplies by
 *     the same rounded factor fl(1 - a), whose error delta = |fl(1 - a) -
 *     (1 - a)| / (1 - a) <= u/2 does not average out: n * delta systematic
 *     (computed exactly in the test; 3.0e-4 worst case for 10^4 steps, about
 *     0.9e-4 for a = (float)1e-4) plus the random part above. As a control, compositing
 * in the wrong order (back layers in front) must miss by much more than
 * 1e-4, which shows the checks can see an ordering mistake.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"
#include "stress.h"
#include "layers.h"

#define W 4
#define H 2
#define NPX (W * H)
#define TREE_BOUND 1e-5
#define CHAIN_BOUND 1e-4

static void load_layer(pvr_image *img, long k)
{
    float *px = pvr_image_pixels(img);
    pvr_rect full = {0, 0, W, H};
    int q;
    for (q = 0; q < NPX; q++) stress_layer(k, q, px + 4 * q);
    pvr_image_set_active(img, full);
}

static void copy_img(pvr_image *dst, const pvr_image *src)
{
    memcpy(pvr_image_pixels(dst), pvr_image_cpixels(src), sizeof(float) * 4 * NPX);
    pvr_image_set_active(dst, pvr_image_active(src));
}

static pvr_image *new_img(void)
{
    pvr_image *img = NULL;
    cr_assert_eq(pvr_image_create(W, H, &img), PVR_OK);
    return img;
}

/* Front to back, one layer after the other (acc = acc over layer k). */
static void chain_f2b(long k0, long k1, pvr_image *acc)
{
    pvr_image *l = new_img();
    long k;
    pvr_image_clear(acc);
    for (k = k0; k < k1; k++) {
        load_layer(l, k);
        cr_assert_eq(pvr_image_over(l, acc), PVR_OK); /* l = acc over l */
        copy_img(acc, l);
    }
    pvr_image_destroy(l);
}

/* Back to front (acc = layer k over acc), k from k1-1 down to k0. */
static void chain_b2f(long k0, long k1, pvr_image *acc)
{
    pvr_image *l = new_img();
    long k;
    pvr_image_clear(acc);
    for (k = k1 - 1; k >= k0; k--) {
        load_layer(l, k);
        cr_assert_eq(pvr_image_over(acc, l), PVR_OK);
    }
    pvr_image_destroy(l);
}

/* Balanced binary tree of overs over layers [k0, k1): front half over back. */
static void tree(long k0, long k1, pvr_image *out, pvr_image **scratch, int depth)
{
    long mid;
    if (k1 - k0 == 1) {
        load_layer(out, k0);
        return;
    }
    mid = k0 + (k1 - k0) / 2;
    tree(k0, mid, scratch[depth], scratch, depth + 1);
    tree(mid, k1, out, scratch, depth + 1);
    cr_assert_eq(pvr_image_over(out, scratch[depth]), PVR_OK);
}

/* Max relative error of img against the reference of all layers; NaN/Inf
 * channels count as infinite. */
static double rel_err(const pvr_image *img, long double ref[NPX][4])
{
    const float *px = pvr_image_cpixels(img);
    double m = 0;
    int q, ch;
    for (q = 0; q < NPX; q++)
        for (ch = 0; ch < 4; ch++) {
            double e = (double)(fabsl((long double)px[4 * q + ch] - ref[q][ch]) / ref[q][ch]);
            if (!(e <= m)) m = isfinite(e) ? e : INFINITY;
        }
    return m;
}

static double rel_diff(const pvr_image *a, const pvr_image *b, long double ref[NPX][4])
{
    const float *pa = pvr_image_cpixels(a), *pb = pvr_image_cpixels(b);
    double m = 0;
    int q, ch;
    for (q = 0; q < NPX; q++)
        for (ch = 0; ch < 4; ch++) {
            double e = (double)(fabsl((long double)pa[4 * q + ch] - (long double)pb[4 * q + ch]) / ref[q][ch]);
            if (!(e <= m)) m = e;
        }
    return m;
}

static void reference(long double ref[NPX][4])
{
    int q;
    for (q = 0; q < NPX; q++) stress_layers_ref(0, STRESS_LAYERS, q, ref[q]);
    /* sanity of the reference itself: A = 1 - (1 - a)^n analytically */
    for (q = 0; q < NPX; q++) {
        long double a = (long double)(float)STRESS_LAYER_ALPHA;
        long double A = 1.0L - powl(1.0L - a, STRESS_LAYERS);
        cr_assert(fabsl(ref[q][3] - A) <= 1e-15L * A, "reference alpha %Lg vs analytic %Lg", ref[q][3], A);
    }
}

Test(layers, every_strategy_order_within_1e4_of_the_double_reference)
{
    static long double ref[NPX][4];
    pvr_image *ser = new_img(), *b2f = new_img(), *tr = new_img(), *scratch[32];
    double e_ser, e_b2f, e_tr;
    int i;
    for (i = 0; i < 32; i++) scratch[i] = new_img();
    reference(ref);
    chain_f2b(0, STRESS_LAYERS, ser);
    chain_b2f(0, STRESS_LAYERS, b2f);
    tree(0, STRESS_LAYERS, tr, scratch, 0);
    e_ser = rel_err(ser, ref);
    e_b2f = rel_err(b2f, ref);
    e_tr = rel_err(tr, ref);
    printf("layers: rel err serial (front to back) %.3g, back to front %.3g, binary tree %.3g\n", e_ser, e_b2f, e_tr);
    cr_expect(e_ser <= CHAIN_BOUND, "serial order: relative error %.3g > %g", e_ser, CHAIN_BOUND);
    {
        /* back to front: the systematic n * delta of fl(1 - a), plus the random part */
        float af = (float)STRESS_LAYER_ALPHA, om = 1.0f - af;
        long double exact = 1.0L - (long double)af, delta = fabsl((long double)om - exact) / exact;
        double bound = (double)(STRESS_LAYERS * delta) + 2e-5;
        printf("layers: back to front: delta of fl(1 - a) %.3Lg, bound n delta + 2e-5 = %.3g\n", delta, bound);
        cr_expect(e_b2f <= bound, "back-to-front order: relative error %.3g > %.3g", e_b2f, bound);
    }
    cr_expect(e_tr <= TREE_BOUND, "binary tree: relative error %.3g > %g (worst case 6.8e-6)", e_tr, TREE_BOUND);
    cr_expect(rel_diff(ser, tr, ref) <= CHAIN_BOUND, "serial vs tree differ by %.3g", rel_diff(ser, tr, ref));
    pvr_image_destroy(ser);
    pvr_image_destroy(b2f);
    pvr_image_destroy(tr);
    for (i = 0; i < 32; i++) pvr_image_destroy(scratch[i]);
}

/*
 * The strategies on p ranks, modelled in one process: rank i (in
 * visibility order) holds layers [i n / p, (i+1) n / p) composited front to
 * back (as its ray caster would); then serial / direct-send composite the p
 * partials one after the other and binary-swap in a balanced tree. The
 * bounds above hold for any split of the 10^4 steps between the two stages.
 */
Test(layers, per_rank_stacks_then_each_strategy)
{
    static const int ps[] = {2, 3, 16, 64, 100};
    static long double ref[NPX][4];
    size_t pi;
    reference(ref);
    for (pi = 0; pi < sizeof ps / sizeof ps[0]; pi++) {
        int p = ps[pi], i;
        pvr_image **part = calloc((size_t)p, sizeof *part), *seq = new_img(), *tmp = new_img(), *scratch[32];
        pvr_image *tr = new_img();
        double es, et;
        for (i = 0; i < 32; i++) scratch[i] = new_img();
        for (i = 0; i < p; i++) {
            part[i] = new_img();
            chain_f2b((long)i * STRESS_LAYERS / p, (long)(i + 1) * STRESS_LAYERS / p, part[i]);
        }
        /* serial and direct-send: acc = acc over part[i], front to back */
        pvr_image_clear(seq);
        for (i = 0; i < p; i++) {
            copy_img(tmp, part[i]);
            cr_assert_eq(pvr_image_over(tmp, seq), PVR_OK);
            copy_img(seq, tmp);
        }
        /* binary-swap: a balanced tree over the p partials */
        {
            int n = p, s;
            pvr_image **lv = calloc((size_t)p, sizeof *lv);
            for (i = 0; i < p; i++) { lv[i] = new_img(); copy_img(lv[i], part[i]); }
            while (n > 1) { /* pair neighbours; an odd one out moves up unchanged */
                for (s = 0; s + 1 < n; s += 2) {
                    cr_assert_eq(pvr_image_over(lv[s + 1], lv[s]), PVR_OK);
                    copy_img(lv[s / 2], lv[s + 1]);
                }
                if (n & 1) copy_img(lv[n / 2], lv[n - 1]);
                n = (n + 1) / 2;
            }
            copy_img(tr, lv[0]);
            for (i = 0; i < p; i++) pvr_image_destroy(lv[i]);
            free(lv);
        }
        es = rel_err(seq, ref);
        et = rel_err(tr, ref);
        printf("layers: p %d rel err serial/direct-send %.3g binary-swap %.3g\n", p, es, et);
        cr_expect(es <= CHAIN_BOUND, "p %d serial/direct-send order: %.3g > %g", p, es, CHAIN_BOUND);
        cr_expect(et <= CHAIN_BOUND, "p %d binary-swap order: %.3g > %g", p, et, CHAIN_BOUND);
        cr_expect(rel_diff(seq, tr, ref) <= CHAIN_BOUND, "p %d: orders differ by %.3g", p, rel_diff(seq, tr, ref));
        for (i = 0; i < p; i++) pvr_image_destroy(part[i]);
        for (i = 0; i < 32; i++) pvr_image_destroy(scratch[i]);
        free(part);
        pvr_image_destroy(seq);
        pvr_image_destroy(tmp);
        pvr_image_destroy(tr);
    }
}

Test(layers, wrong_order_is_detected)
{
    /* control: the stack reversed (back layer in front) misses by far more
     * than the bound, so an ordering bug cannot hide under it */
    static long double ref[NPX][4];
    pvr_image *acc = new_img(), *l = new_img();
    long k;
    double e;
    reference(ref);
    pvr_image_clear(acc);
    for (k = 0; k < STRESS_LAYERS; k++) { /* acc = layer k over acc: layer n-1 ends up in front */
        load_layer(l, k);
        cr_assert_eq(pvr_image_over(acc, l), PVR_OK);
    }
    e = rel_err(acc, ref);
    printf("layers: reversed order rel err %.3g (must be large)\n", e);
    cr_expect(e > 100 * CHAIN_BOUND, "reversed order only %.3g away: the layers do not test ordering", e);
    pvr_image_destroy(acc);
    pvr_image_destroy(l);
}

static double f_z(double x, double y, double z) { (void)x; (void)y; return z; }

/*
 * The ray caster's own front-to-back float accumulation over 10^4 samples:
 * a 2 x 2 x 10001 volume with value z, constant TF opacity 1e-4, colour
 * r = u (u = z / 10^4), g = 0.5, b = 0.25, seen along +z by a 1x1
 * orthographic camera at rate 1: samples at z = k + 1/2, k = 0 .. 9999,
 * u_k = (k + 1/2) / 10^4, per-step opacity a' = 1 - (1 - 1e-4)^1 = 1e-4.
 * Reference: A = 1 - (1 - a)^n, C = sum_k a (1 - a)^k c_k in long double.
 * Same chain bound as above (1e-4): the caster's w = (1 - A) a', C += w c,
 * A += w is the front-to-back chain; the inputs (u as float, the TF table
 * lookup) add < 1e-6 relative. The red channel, whose colour changes from
 * sample to sample, shows its own random-walk error (a few 1e-6); green and
 * blue are fixed multiples of opacity and share its error.
 */
Test(layers, ray_caster_accumulates_ten_thousand_samples)
{
    const int dims[3] = {2, 2, STRESS_LAYERS + 1};
    pvr_volume *v = stress_volume(dims, NULL, NULL, f_z);
    pvr_brick *b = stress_whole(v);
    pvr_tf *tf = stress_tf_ramp(1e-4, 1e-4, 0, 1, 0.5, 0.25);
    pvr_render_params rp;
    pvr_camera cam;
    pvr_counters cnt;
    pvr_image *img;
    double eye[3] = {0.5, 0.5, -5}, foc[3] = {0.5, 0.5, 10}, up[3] = {0, 1, 0};
    long double a = (long double)(float)pvr_opacity_correct(1e-4, 1.0), T = 1, ref[4] = {0, 0, 0, 0};
    const float *px;
    long k;
    int ch;
    memset(&cnt, 0, sizeof cnt);
    stress_params(&rp, PVR_SHADE_NONE, 1.0, 1);
    cr_assert_eq(pvr_camera_lookat(&cam, eye, foc, up, 10, 1, 1, 1), PVR_OK);
    img = stress_render(b, tf, &cam, &rp, &cnt);
    cr_expect_eq(cnt.samples, (uint64_t)STRESS_LAYERS, "samples %llu, want 10^4", (unsigned long long)cnt.samples);
    for (k = 0; k < STRESS_LAYERS; k++) {
        long double c[3];
        c[0] = ((long double)k + 0.5L) / STRESS_LAYERS;
        c[1] = 0.5L;
        c[2] = 0.25L;
        for (ch = 0; ch < 3; ch++) ref[ch] += T * a * c[ch];
        ref[3] += T * a;
        T *= 1 - a;
    }
    px = pvr_image_cpixels(img);
    for (ch = 0; ch < 4; ch++) {
        double e = (double)(fabsl((long double)px[ch] - ref[ch]) / ref[ch]);
        printf("layers: ray caster channel %d: %.9g vs %.9Lg rel err %.3g\n", ch, px[ch], ref[ch], e);
        cr_expect(e <= CHAIN_BOUND, "ray caster channel %d: relative error %.3g > %g", ch, e, CHAIN_BOUND);
    }
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}
