/*
 * test_jitter.c - jittered sampling (pvr_render_params.jitter).
 *
 * Truth: a ray cast here by hand, sample by sample with pvr_brick_sample
 * and the TF evaluated directly (no table), at t_entry + (k + j) dt
 * where j is pvr_jitter_offset of the pixel and supersample (1/2 without
 * jitter); the renderer must match it, and must not match the other
 * offset. Then a property of the noise: at a low rate the error against a
 * converged reference (pvr_render_reference) is spatially structured
 * without jitter (rings: neighbours' errors correlate) and uncorrelated
 * with it, so its average over blocks of pixels shrinks, and so does the
 * error of supersampled pixels, whose rays then take different offsets. And the offset itself: in
 * [0, 1), spread over the interval, a function of its arguments only.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"

#define W 11
#define H 9

/* Front-to-back composite of one ray by hand (shading none, no
 * termination), sample k at t_entry + (k + j) dt. */
static void hand_ray(pvr_brick *b, const pvr_tf *tf, const double range[2], const int dims[3], const double sp[3],
                     const double org_w[3], const double dir_w[3], double rate, double j, double out[4])
{
    double po[3], pd[3], t0 = -INFINITY, t1 = INFINITY, te, dt, minsp = sp[0];
    double C[3] = {0, 0, 0}, A = 0;
    long k;
    int a;
    for (a = 0; a < 3; a++) {
        po[a] = org_w[a] / sp[a]; /* origin (0,0,0) */
        pd[a] = dir_w[a] / sp[a];
        if (sp[a] < minsp) minsp = sp[a];
        if (pd[a] != 0) {
            double ta = (0 - po[a]) / pd[a], tb = (dims[a] - 1 - po[a]) / pd[a];
            if (ta > tb) { double t = ta; ta = tb; tb = t; }
            if (ta > t0) t0 = ta;
            if (tb < t1) t1 = tb;
        }
    }
    out[0] = out[1] = out[2] = out[3] = 0;
    if (!(t0 <= t1)) return;
    te = t0 > 0 ? t0 : 0;
    dt = minsp / rate;
    for (k = 0;; k++) {
        double t = te + ((double)k + j) * dt, p[3], v, rgba[4], al;
        int in = 1;
        if (t > t1 + dt) break;
        for (a = 0; a < 3; a++) {
            p[a] = po[a] + t * pd[a];
            if (!(p[a] >= 0 && p[a] <= dims[a] - 1)) in = 0;
        }
        if (!in) continue;
        cr_assert_eq(pvr_brick_sample(b, p, &v, NULL), PVR_OK);
        pvr_tf_eval(tf, v, range, rgba);
        al = pvr_opacity_correct(rgba[3], 1.0 / rate);
        for (a = 0; a < 3; a++) C[a] += (1 - A) * al * rgba[a];
        A += (1 - A) * al;
    }
    out[0] = C[0];
    out[1] = C[1];
    out[2] = C[2];
    out[3] = A;
}

Test(jitter, samples_lie_on_the_shifted_lattice)
{
    const int dims[3] = {23, 19, 27};
    const double sp[3] = {1.0, 1.2, 0.8};
    const double lo[3] = {0, 0, 0}, hi[3] = {22 * 1.0, 18 * 1.2, 26 * 0.8};
    pvr_volume *v;
    pvr_brick *b;
    pvr_tf *tf;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_err e;
    double range[2];
    int i, j, k, ss, jit;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, sp, NULL, &v, &e), PVR_OK);
    for (k = 0; k < dims[2]; k++)
        for (j = 0; j < dims[1]; j++)
            for (i = 0; i < dims[0]; i++) {
                double x = i / 22.0 - 0.5, y = j / 18.0 - 0.4, z = k / 26.0 - 0.55;
                ((float *)pvr_volume_data(v))[i + dims[0] * (j + dims[1] * k)] =
                    (float)(0.5 + 0.45 * cos(14 * sqrt(x * x + y * y + z * z)));
            }
    pvr_volume_touch(v);
    pvr_volume_range(v, range);
    cr_assert_eq(pvr_brick_create(v, (int[]){0, 0, 0}, (int[]){22, 18, 26}, NULL, &b, &e), PVR_OK, "%s", e.msg);
    cr_assert_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 35, 25, 1.0, 30, 0, W, H), PVR_OK);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_NONE;
    rp.ert = 1;
    rp.skip_empty = 0;
    rp.rate = 0.6; /* coarse: the offset moves samples far */
    rp.tf_table_size = 1 << 20; /* the table is then the TF within 1e-6 */
    for (ss = 1; ss <= 2; ss++)
        for (jit = 0; jit <= 1; jit++) {
            pvr_image *img;
            const float *px;
            double worst = 0, other = 0;
            rp.supersample = ss;
            rp.jitter = jit;
            cr_assert_eq(pvr_image_create(W, H, &img), PVR_OK);
            cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img, NULL, &e), PVR_OK, "%s", e.msg);
            px = pvr_image_cpixels(img);
            for (j = 0; j < H; j++)
                for (i = 0; i < W; i++) {
                    double acc[4] = {0, 0, 0, 0}, acc2[4] = {0, 0, 0, 0};
                    int sx, sy, c;
                    for (sy = 0; sy < ss; sy++)
                        for (sx = 0; sx < ss; sx++) {
                            double org[3], dir[3], o[4], o2[4];
                            double jo = pvr_jitter_offset(i, j, sy * ss + sx);
                            pvr_camera_ray(&cam, i + (sx + 0.5) / ss, j + (sy + 0.5) / ss, org, dir);
                            hand_ray(b, tf, range, dims, sp, org, dir, rp.rate, jit ? jo : 0.5, o);
                            hand_ray(b, tf, range, dims, sp, org, dir, rp.rate, jit ? 0.5 : jo, o2);
                            for (c = 0; c < 4; c++) {
                                acc[c] += o[c] / (ss * ss);
                                acc2[c] += o2[c] / (ss * ss);
                            }
                        }
                    for (c = 0; c < 4; c++) {
                        double d = fabs(px[4 * (j * W + i) + c] - acc[c]), d2 = fabs(px[4 * (j * W + i) + c] - acc2[c]);
                        if (d > worst) worst = d;
                        if (d2 > other) other = d2;
                    }
                }
            cr_expect(worst <= 2e-4, "ss %d jitter %d: the render is %g from the hand-cast lattice", ss, jit, worst);
            cr_expect(other > 20 * 2e-4, "ss %d jitter %d: the other lattice is only %g away: the test cannot tell",
                      ss, jit, other);
            pvr_image_destroy(img);
        }
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

/* RMS of the error averaged over blocks of bs x bs pixels, the RMS per
 * pixel, and the correlation of the error with its right neighbour's, over
 * the four channels. */
static void err_stats(const float *a, const float *ref, int w, int h, int bs, double *block_rms, double *px_rms,
                      double *corr)
{
    double sb = 0, sp = 0;
    long nb = 0, np = 0;
    int bx, by, x, y, c;
    for (by = 0; by + bs <= h; by += bs)
        for (bx = 0; bx + bs <= w; bx += bs)
            for (c = 0; c < 4; c++) {
                double m = 0;
                for (y = by; y < by + bs; y++)
                    for (x = bx; x < bx + bs; x++) {
                        double d = (double)a[4 * (y * w + x) + c] - ref[4 * (y * w + x) + c];
                        m += d;
                        sp += d * d;
                        np++;
                    }
                m /= bs * bs;
                sb += m * m;
                nb++;
            }
    *block_rms = sqrt(sb / (double)nb);
    *px_rms = sqrt(sp / (double)np);
    {
        double sxy = 0, sxx = 0;
        for (y = 0; y < h; y++)
            for (x = 0; x + 1 < w; x++)
                for (c = 0; c < 4; c++) {
                    double d0 = (double)a[4 * (y * w + x) + c] - ref[4 * (y * w + x) + c];
                    double d1 = (double)a[4 * (y * w + x + 1) + c] - ref[4 * (y * w + x + 1) + c];
                    sxy += d0 * d1;
                    sxx += d0 * d0;
                }
        *corr = sxx > 0 ? sxy / sxx : 0;
    }
}

Test(jitter, rings_become_noise, .timeout = 120)
{
    const int w = 96, h = 96;
    pvr_volume *v;
    pvr_brick *b;
    pvr_tf *tf;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_reference_params ref;
    pvr_image *img[2], *rimg;
    pvr_err e;
    double lo[3], hi[3], brms[2], prms[2], corr[2];
    int dims[3], k;
    cr_assert_eq(pvr_volume_marschner_lobb(41, &v, &e), PVR_OK, "%s", e.msg);
    pvr_volume_dims(v, dims);
    cr_assert_eq(pvr_brick_create(v, (int[]){0, 0, 0}, (int[]){dims[0] - 1, dims[1] - 1, dims[2] - 1}, NULL, &b, &e),
                 PVR_OK, "%s", e.msg);
    pvr_brick_volume_box(b, lo, hi);
    cr_assert_eq(pvr_tf_preset("transparent", &tf), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 30, 25, 1.0, 30, 0, w, h), PVR_OK);
    pvr_render_params_default(&rp);
    rp.shading = PVR_SHADE_NONE;
    rp.ert = 1;
    rp.rate = 0.25;     /* coarse steps: rings without jitter */
    rp.supersample = 3; /* 9 rays a pixel: 9 offsets with jitter, one phase without */
    for (k = 0; k < 2; k++) {
        rp.jitter = k;
        cr_assert_eq(pvr_image_create(w, h, &img[k]), PVR_OK);
        cr_assert_eq(pvr_render_brick(b, tf, &cam, &rp, img[k], NULL, &e), PVR_OK, "%s", e.msg);
    }
    pvr_reference_params_default(&ref);
    ref.supersample = rp.supersample; /* the renderer's rays: the error is the sampling along them */
    cr_assert_eq(pvr_image_create(w, h, &rimg), PVR_OK);
    rp.jitter = 0;
    cr_assert_eq(pvr_render_reference(v, tf, &cam, &rp, &ref, rimg, &e), PVR_OK, "%s", e.msg);
    for (k = 0; k < 2; k++)
        err_stats(pvr_image_cpixels(img[k]), pvr_image_cpixels(rimg), w, h, 6, &brms[k], &prms[k], &corr[k]);
    cr_log_info("rate 0.25, 3x3 rays: RMSE %.5f plain, %.5f jittered; over 6x6 blocks %.5f, %.5f;"
                " neighbour correlation %.3f, %.3f", prms[0], prms[1], brms[0], brms[1], corr[0], corr[1]);
    cr_expect(corr[0] > 0.2, "the plain render's error has no structure to remove (correlation %g)", corr[0]);
    cr_expect(corr[1] < 0.1, "the jittered error is still correlated between neighbours (%g)", corr[1]);
    cr_expect(brms[1] < 0.5 * brms[0], "jitter left structured error: block RMS %g against %g plain", brms[1],
              brms[0]);
    cr_expect(prms[1] < 0.8 * prms[0], "jittered supersamples did not average the error out: RMSE %g against %g",
              prms[1], prms[0]);
    for (k = 0; k < 2; k++) pvr_image_destroy(img[k]);
    pvr_image_destroy(rimg);
    pvr_tf_destroy(tf);
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}

Test(jitter, offset_is_a_fixed_hash_in_the_unit_interval)
{
    int x, y, s, bins[8] = {0};
    for (y = 0; y < 64; y++)
        for (x = 0; x < 64; x++)
            for (s = 0; s < 4; s++) {
                double j = pvr_jitter_offset(x, y, s);
                cr_assert(j >= 0 && j < 1, "offset %g of (%d, %d, %d) outside [0, 1)", j, x, y, s);
                cr_assert_eq(j, pvr_jitter_offset(x, y, s));
                bins[(int)(j * 8)]++;
            }
    /* 16384 draws: each eighth holds 2048 +- a few sigma (sigma ~ 42) */
    for (s = 0; s < 8; s++) cr_expect(bins[s] > 1800 && bins[s] < 2300, "eighth %d holds %d offsets", s, bins[s]);
    cr_expect(pvr_jitter_offset(1, 0, 0) != pvr_jitter_offset(0, 1, 0));
    cr_expect(pvr_jitter_offset(0, 0, 1) != pvr_jitter_offset(0, 0, 0));
}

Test(jitter, params_check_refuses_other_values)
{
    pvr_render_params rp;
    pvr_err e;
    pvr_render_params_default(&rp);
    cr_expect_eq(rp.jitter, 0, "jitter must be off by default");
    rp.jitter = 2;
    cr_expect_eq(pvr_render_params_check(&rp, &e), PVR_EINVAL);
    cr_expect(strstr(e.msg, "jitter") != NULL, "message does not name jitter: %s", e.msg);
    rp.jitter = 1;
    cr_expect_eq(pvr_render_params_check(&rp, &e), PVR_OK);
}
