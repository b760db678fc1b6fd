/*
 * test_opacity.c - stress case (b): opacity correction
 * pvr_opacity_correct(a, r) = 1 - (1 - a)^r for step ratios r = dt/dt_ref
 * from 1e-6 to 100 and opacities a from 1e-12 to 1 (log-spaced grids plus
 * the values next to 1), against an independent long-double evaluation.
 *
 * The reference does not use log1p/expm1: ln(1 - a) is the series
 * -sum a^k / k for a < 2^-11 (terms fall by a factor 2^-11; 8 terms leave
 * < 1e-26 relative) and logl(1 - a) otherwise (for a >= 2^-11 the
 * subtraction is exact in the 64-bit long-double mantissa); then with
 * x = r ln(1 - a) <= 0, 1 - e^x is the series -sum x^k / k! for |x| < 1e-3
 * and 1 - expl(x) otherwise (cancellation costs at most a factor 1/|x| =
 * 1e3 of the 1e-19 long-double precision). So the reference is good to
 * ~1e-16 relative.
 *
 * The bound: the library computes -expm1(r * log1p(-a)) in double, from an
 * exact input a. log1p and expm1 are within ~1 ulp, the product adds half
 * an ulp, and for x <= 0 expm1's condition number |x e^x / (e^x - 1)| is
 * <= 1, so the relative error is <= ~2.5 ulp = 2.8e-16. We assert the
 * issue's bound 1e-6, and the analytic one with a safety factor of ~35:
 * 1e-14. The renderer stores the value as float in its TF table, which adds
 * at most 2^-24 = 6e-8 < 1e-6: checked too. Every value must be finite and
 * in [0, 1]; a = 0 gives exactly 0 and a = 1 exactly 1 for every r.
 */
#include <criterion/criterion.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include "pvr/pvr.h"

#define ISSUE_BOUND 1e-6
#define ANALYTIC_BOUND 1e-14

/* ln(1 - a) in long double without log1p (see the file comment). */
static long double ref_log1m(double a)
{
    if (a < 0x1p-11) {
        long double s = 0, t = a;
        int k;
        for (k = 1; k <= 12; k++) {
            s += t / k;
            t *= a;
        }
        return -s;
    }
    return logl(1.0L - (long double)a);
}

/* 1 - e^x for x <= 0 without expm1. */
static long double ref_one_minus_exp(long double x)
{
    if (fabsl(x) < 1e-3L) {
        long double s = 0, t = -x; /* -sum_{k>=1} x^k / k! */
        int k;
        for (k = 1; k <= 10; k++) {
            s += t;
            t *= x / (k + 1);
        }
        return s;
    }
    return 1.0L - expl(x);
}

static long double reference(double a, double r)
{
    if (a <= 0) return 0;
    if (a >= 1) return 1;
    return ref_one_minus_exp((long double)r * ref_log1m(a));
}

Test(opacity, correction_grid_against_long_double)
{
    double as[400], rs[200], worst = 0, worst_f = 0, wa = 0, wr = 0;
    int na = 0, nr = 0, i, j, k;
    long n = 0;
    cr_assert(LDBL_MANT_DIG >= 64, "the reference needs an 80-bit long double (have %d mantissa bits)",
              LDBL_MANT_DIG);
    for (k = 0; k <= 12 * 20; k++) as[na++] = pow(10.0, -12.0 + k / 20.0); /* 1e-12 .. 1, 20 per decade */
    for (k = 1; k <= 15; k++) as[na++] = 1.0 - pow(10.0, -k);             /* 0.9, 0.99, ... */
    as[na++] = nextafter(1.0, 0.0);
    as[na++] = 0.5;
    as[na++] = 1e-300; /* far below the grid: still exact-ish */
    as[na++] = 0x1p-11;
    as[na++] = nextafter(0x1p-11, 0.0);
    for (k = 0; k <= 8 * 20; k++) rs[nr++] = pow(10.0, -6.0 + k / 20.0); /* 1e-6 .. 100 */
    rs[nr++] = 1.0;
    rs[nr++] = 1.0 / 16;
    rs[nr++] = 1.0 / 1024;
    for (i = 0; i < na; i++)
        for (j = 0; j < nr; j++) {
            double a = as[i], r = rs[j], got = pvr_opacity_correct(a, r);
            long double want = reference(a, r);
            float gf = (float)got;
            n++;
            cr_assert(isfinite(got) && got >= 0 && got <= 1, "a %.17g r %.17g: %.17g not finite or outside [0,1]", a, r,
                      got);
            if (want > 0) {
                double e = (double)(fabsl((long double)got - want) / want);
                double ef = (double)(fabsl((long double)gf - want) / want);
                if (e > worst) { worst = e; wa = a; wr = r; }
                if (want < FLT_MIN) ef = 0; /* only a = 1e-300: no float can hold it (not in the renderer's range) */
                if (ef > worst_f) worst_f = ef;
                if (!(e <= ANALYTIC_BOUND))
                    cr_expect(0, "a %.17g r %.17g: %.17g vs %.20Lg, relative error %.3g > %g", a, r, got, want, e,
                              ANALYTIC_BOUND);
                if (!(ef <= ISSUE_BOUND))
                    cr_expect(0, "a %.17g r %.17g: float %.9g vs %.20Lg, relative error %.3g > %g", a, r, gf, want, ef,
                              ISSUE_BOUND);
            } else {
                cr_expect(got == 0, "a %g r %g: %g, want 0", a, r, got);
            }
        }
    printf("opacity: %ld points, max relative error double %.3g (a %.3g r %.3g), as float %.3g\n", n, worst, wa, wr,
           worst_f);
}

Test(opacity, exact_ends_and_monotone)
{
    static const double rs[] = {1e-6, 1e-3, 0.0625, 1, 3, 100};
    size_t j;
    int k;
    for (j = 0; j < sizeof rs / sizeof rs[0]; j++) {
        double prev = 0;
        cr_expect(pvr_opacity_correct(0.0, rs[j]) == 0.0, "a = 0, r = %g must give exactly 0", rs[j]);
        cr_expect(pvr_opacity_correct(-0.0, rs[j]) == 0.0);
        cr_expect(pvr_opacity_correct(1.0, rs[j]) == 1.0, "a = 1, r = %g must give exactly 1", rs[j]);
        /* 1 - (1 - a)^r grows with a: so must the computed value (within rounding) */
        for (k = 0; k <= 12 * 20; k++) {
            double a = pow(10.0, -12.0 + k / 20.0), c = pvr_opacity_correct(a, rs[j]);
            cr_expect(c >= prev * (1 - 1e-15), "not monotone in a at a %g r %g: %g after %g", a, rs[j], c, prev);
            prev = c;
        }
    }
    /* r = 1 is the identity */
    for (k = 0; k <= 12 * 20; k++) {
        double a = pow(10.0, -12.0 + k / 20.0), c = pvr_opacity_correct(a, 1.0);
        cr_expect(fabs(c - a) <= 4 * DBL_EPSILON * a, "r = 1 changes a %.17g to %.17g", a, c);
    }
}
