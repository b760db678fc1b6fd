/*
 * test_preint_table.c - the pre-integration table against integrals done by
 * hand. The baked 1-D table has ntab entries; the segment table entry (i, j)
 * integrates a scalar going linearly from i/(n-1) to j/(n-1). With n = ntab
 * entry (0, 1) spans exactly the first cell of the 1-D table, where the
 * log-transmittance goes linearly from ln(1 - a0) to ln(1 - a1): the
 * segment's opacity is 1 - exp((ln(1 - a0) + ln(1 - a1)) / 2) for any
 * midpoint rule (exact for a linear integrand), and its colour (white) is
 * premultiplied by it (the 1-D table holds straight colour). The diagonal (i, i) is the 1-D entry itself.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdlib.h>
#include "pvr/pvr.h"
#include "renderi.h"

Test(preint_table, first_cell_and_diagonal_by_hand)
{
    enum { NTAB = 16 };
    static const double a[4][2] = {{0.9, 0.0}, {0.5, 0.2}, {0.0, 0.75}, {0.3, 0.3}};
    int dims[3] = {4, 4, 4}, lo[3] = {0, 0, 0}, hi[3] = {3, 3, 3};
    double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0}, range[2] = {0, 1};
    pvr_volume *v = NULL;
    pvr_brick *b = NULL;
    pvr_err e = {0};
    int c, k;
    cr_assert_eq(pvr_volume_create(PVR_FLOAT32, dims, sp, org, &v, &e), PVR_OK, "%s", e.msg);
    cr_assert_eq(pvr_brick_create(v, lo, hi, range, &b, &e), PVR_OK, "%s", e.msg);
    for (c = 0; c < 4; c++) {
        float tab[4 * (NTAB + 1)];
        const float *pit;
        double want, got;
        for (k = 0; k <= NTAB; k++) {
            double al = k == 0 ? a[c][0] : k == 1 ? a[c][1] : 0.0;
            tab[4 * k + 0] = tab[4 * k + 1] = tab[4 * k + 2] = 1.0f; /* white (straight colour) */
            tab[4 * k + 3] = (float)al;
        }
        cr_assert_eq(pvri_brick_build_preint(b, tab, NTAB, NTAB), PVR_OK);
        pit = b->pit;
        want = 1.0 - exp((log1p(-(double)tab[3]) + log1p(-(double)tab[7])) / 2);
        got = pit[4 * 1 + 3]; /* entry (0, 1) */
        cr_expect(fabs(got - want) < 1e-5, "alphas %g -> %g: segment (0,1) opacity %.7f, by hand %.7f", a[c][0],
                  a[c][1], got, want);
        cr_expect(fabs(pit[4 * 1 + 0] - want) < 1e-5, "alphas %g -> %g: white premultiplied red %.7f, want %.7f",
                  a[c][0], a[c][1], pit[4 * 1 + 0], want);
        got = pit[4 * (size_t)(NTAB + 1) + 3]; /* entry (1, 1): value 1/(n-1), the 1-D entry 1 */
        cr_expect(fabs(got - a[c][1]) < 1e-5, "alphas %g -> %g: diagonal (1,1) %.7f, want %g", a[c][0], a[c][1], got,
                  a[c][1]);
        got = pit[3]; /* entry (0, 0) */
        cr_expect(fabs(got - a[c][0]) < 1e-5, "alphas %g -> %g: diagonal (0,0) %.7f, want %g", a[c][0], a[c][1], got,
                  a[c][0]);
    }
    pvr_brick_destroy(b);
    pvr_volume_destroy(v);
}
