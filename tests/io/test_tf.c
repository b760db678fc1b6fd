/*
 * test_tf.c - transfer-function points: the PVR_TF_MAX_POINTS limit (the
 * frame protocol's, now enforced where points are added), the bulk adds
 * (same result as adding one by one, stable for equal x, all-or-nothing),
 * the step rule for equal x, and the defined results for a degenerate
 * value range and NaN data. Truth: values computed here from the points.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "tio.h"

TestSuite(tf, .timeout = 60);

static const double R01[2] = {0.0, 1.0};

Test(tf, add_stops_at_the_frame_limit)
{
    pvr_tf *tf;
    int i;
    cr_assert_eq(pvr_tf_create(0, &tf), PVR_OK);
    for (i = 0; i < PVR_TF_MAX_POINTS; i++) cr_assert_eq(pvr_tf_add_alpha(tf, (double)i, 0.5), PVR_OK, "point %d", i);
    cr_expect_eq(pvr_tf_add_alpha(tf, 1e9, 0.5), PVR_ERANGE);
    cr_expect_eq(pvr_tf_alpha_count(tf), PVR_TF_MAX_POINTS);
    for (i = 0; i < PVR_TF_MAX_POINTS; i++) cr_assert_eq(pvr_tf_add_rgb(tf, (double)i, 0, 0, 0), PVR_OK);
    cr_expect_eq(pvr_tf_add_rgb(tf, -1, 0, 0, 0), PVR_ERANGE);
    {
        double one[2] = {0.0, 1.0};
        cr_expect_eq(pvr_tf_add_alpha_points(tf, one, 1, NULL), PVR_ERANGE);
    }
    pvr_tf_destroy(tf);
}

/* Points given in descending order, with ties: the bulk add sorts them and
 * keeps ties in array order, exactly as one-by-one adds do. */
Test(tf, bulk_add_equals_one_by_one_and_is_stable)
{
    enum { N = 5000 };
    double *xa = malloc(2 * N * sizeof *xa), *xrgb = malloc(4 * N * sizeof *xrgb);
    pvr_tf *a, *b;
    int i;
    cr_assert(xa && xrgb);
    for (i = 0; i < N; i++) {
        double x = (double)((N - i) / 3); /* descending, each x three times */
        xa[2 * i] = x;
        xa[2 * i + 1] = (double)(i % 7) / 6.0;
        xrgb[4 * i] = x;
        xrgb[4 * i + 1] = (double)(i % 5) / 4.0;
        xrgb[4 * i + 2] = (double)(i % 3) / 2.0;
        xrgb[4 * i + 3] = (double)(i % 11) / 10.0;
    }
    cr_assert_eq(pvr_tf_create(0, &a), PVR_OK);
    cr_assert_eq(pvr_tf_create(0, &b), PVR_OK);
    for (i = 0; i < N; i++) {
        cr_assert_eq(pvr_tf_add_alpha(a, xa[2 * i], xa[2 * i + 1]), PVR_OK);
        cr_assert_eq(pvr_tf_add_rgb(a, xrgb[4 * i], xrgb[4 * i + 1], xrgb[4 * i + 2], xrgb[4 * i + 3]), PVR_OK);
    }
    /* in two batches: the second merges after the first's equal x */
    cr_assert_eq(pvr_tf_add_alpha_points(b, xa, N / 2, NULL), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha_points(b, xa + 2 * (N / 2), N - N / 2, NULL), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb_points(b, xrgb, N, NULL), PVR_OK);
    cr_assert_eq(pvr_tf_alpha_count(b), N);
    cr_assert_eq(pvr_tf_rgb_count(b), N);
    for (i = -2; i <= 2 * (N / 3) + 4; i++) {
        /* at, just below and between the points */
        double xs[3] = {i * 0.5, i * 0.5 - 1e-9, i * 0.5 + 0.25}, ca[4], cb[4];
        int k, c;
        for (k = 0; k < 3; k++) {
            pvr_tf_eval(a, xs[k], R01, ca);
            pvr_tf_eval(b, xs[k], R01, cb);
            for (c = 0; c < 4; c++) cr_assert_eq(ca[c], cb[c], "x %g channel %d: %g vs %g", xs[k], c, ca[c], cb[c]);
        }
    }
    pvr_tf_destroy(a);
    pvr_tf_destroy(b);
    free(xa);
    free(xrgb);
}

Test(tf, equal_x_is_a_step_first_below_last_at_and_above)
{
    /* (0,0) (1,0.2) (1,0.5) (1,0.9) (2,1) */
    const double pts[] = {2, 1.0, 1, 0.2, 0, 0.0, 1, 0.5, 1, 0.9};
    pvr_tf *tf;
    double c[4];
    cr_assert_eq(pvr_tf_create(0, &tf), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha_points(tf, pts, 5, NULL), PVR_OK);
    pvr_tf_eval(tf, 0.5, R01, c);
    cr_expect_float_eq(c[3], 0.1, 1e-12, "below the step: towards the first (0.2)");
    pvr_tf_eval(tf, 1.0, R01, c);
    cr_expect_float_eq(c[3], 0.9, 1e-12, "at the step: the last (0.9)");
    pvr_tf_eval(tf, 1.5, R01, c);
    cr_expect_float_eq(c[3], 0.95, 1e-12, "above: from the last");
    pvr_tf_destroy(tf);
    /* equal x at the first point: the same rule */
    cr_assert_eq(pvr_tf_create(0, &tf), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0, 0.25), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0, 0.75), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 1, 1.0), PVR_OK);
    pvr_tf_eval(tf, -1, R01, c);
    cr_expect_float_eq(c[3], 0.25, 1e-12);
    pvr_tf_eval(tf, 0, R01, c);
    cr_expect_float_eq(c[3], 0.75, 1e-12);
    pvr_tf_destroy(tf);
}

Test(tf, bulk_add_is_all_or_nothing)
{
    const double bad[] = {0, 0.5, 1, 1.5, 2, 0.5}; /* alpha 1.5 at index 1 */
    const double badrgb[] = {0, 0, 0, 0, NAN, 1, 1, 1};
    pvr_tf *tf;
    int at = 99;
    cr_assert_eq(pvr_tf_create(0, &tf), PVR_OK);
    cr_expect_eq(pvr_tf_add_alpha_points(tf, bad, 3, &at), PVR_EINVAL);
    cr_expect_eq(at, 1);
    cr_expect_eq(pvr_tf_alpha_count(tf), 0);
    cr_expect_eq(pvr_tf_add_rgb_points(tf, badrgb, 2, &at), PVR_EINVAL);
    cr_expect_eq(at, 1);
    cr_expect_eq(pvr_tf_rgb_count(tf), 0);
    cr_expect_eq(pvr_tf_add_rgb_points(tf, NULL, 1, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_tf_add_rgb_points(tf, NULL, 0, NULL), PVR_OK);
    cr_expect_eq(pvr_tf_add_alpha_points(NULL, bad, 1, NULL), PVR_EINVAL);
    pvr_tf_destroy(tf);
}

/* A relative TF over a constant volume's range {1,1}: was 0/0 = NaN. Now
 * the range is widened as pvr_volume_range widens it, so the value 1 reads
 * the TF at position 0, the same as over {1,2}. */
Test(tf, relative_tf_over_a_degenerate_range_is_defined)
{
    pvr_tf *tf;
    const double deg[2] = {1.0, 1.0}, wide[2] = {1.0, 2.0}, inv[2] = {3.0, 1.0};
    double c[4], w[4];
    int k;
    cr_assert_eq(pvr_tf_create(1, &tf), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0.0, 0.2), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 1.0, 0.8), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 0.0, 0.1, 0.2, 0.3), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 1.0, 0.9, 0.8, 0.7), PVR_OK);
    pvr_tf_eval(tf, 1.0, deg, c);
    pvr_tf_eval(tf, 1.0, wide, w);
    for (k = 0; k < 4; k++) {
        cr_expect(isfinite(c[k]), "channel %d is %g", k, c[k]);
        cr_expect_eq(c[k], w[k], "channel %d: %g over {1,1}, %g over {1,2}", k, c[k], w[k]);
    }
    cr_expect_float_eq(c[3], 0.2, 1e-12);
    cr_expect_float_eq(c[0], 0.1, 1e-12);
    /* a value above the constant reads further along, like {1,2} */
    pvr_tf_eval(tf, 1.5, deg, c);
    cr_expect_float_eq(c[3], 0.5, 1e-12);
    /* an inverted range is degenerate too */
    pvr_tf_eval(tf, 3.0, inv, c);
    cr_expect_float_eq(c[3], 0.2, 1e-12);
    cr_expect_float_eq(pvr_tf_max_alpha(tf, 1.0, 1.0, deg), 0.2, 1e-12);
    pvr_tf_destroy(tf);
}

Test(tf, nan_data_and_nonfinite_ranges_are_transparent_never_nan)
{
    pvr_tf *tf;
    const double nanr[2] = {NAN, 1.0}, infr[2] = {-INFINITY, INFINITY}, huge[2] = {-1e308, 1e308};
    double c[4];
    int k;
    cr_assert_eq(pvr_tf_create(1, &tf), PVR_OK);
    cr_assert_eq(pvr_tf_add_alpha(tf, 0.0, 1.0), PVR_OK);
    cr_assert_eq(pvr_tf_add_rgb(tf, 0.0, 1, 1, 1), PVR_OK);
    pvr_tf_eval(tf, NAN, R01, c);
    for (k = 0; k < 4; k++) cr_expect_eq(c[k], 0.0, "NaN x, channel %d: %g", k, c[k]);
    pvr_tf_eval(tf, 0.5, nanr, c);
    for (k = 0; k < 4; k++) cr_expect_eq(c[k], 0.0, "NaN range, channel %d: %g", k, c[k]);
    pvr_tf_eval(tf, 0.5, infr, c);
    for (k = 0; k < 4; k++) cr_expect(c[k] >= 0 && c[k] <= 1, "infinite range, channel %d: %g", k, c[k]);
    /* a finite range whose width overflows a double */
    pvr_tf_eval(tf, 1e308, huge, c);
    for (k = 0; k < 4; k++) cr_expect(c[k] >= 0 && c[k] <= 1, "huge range, channel %d: %g", k, c[k]);
    cr_expect_eq(pvr_tf_max_alpha(tf, NAN, 1.0, R01), 0.0);
    pvr_tf_destroy(tf);
}
