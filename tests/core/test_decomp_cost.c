/*
 * test_decomp_cost.c - the cost-balanced k-d split (pvr_decomp_create_cost)
 * against a brute-force count.
 *
 * Truth: for every split node the test counts, cell by cell, the non-empty
 * cells (those whose 8^3 macrocell is marked) on each side of every plane
 * the node could have chosen, independently of the library's slab sums,
 * and checks that the chosen plane's imbalance |low * n - total * nl| is
 * the least of all allowed planes (each side keeping a cell per rank along
 * the axis), on the node's longest axis. Also: the leaves tile the volume
 * (every cell in exactly one box), the tree's shape (ranks per node) is
 * the cells' tree's, a
 * NULL cost gives the cells' tree, and on a volume whose cost sits in one
 * corner the balanced leaves hold far more even costs than the cells'.
 */
#include <criterion/criterion.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"

#define MC PVR_DECOMP_MC

static int cell_nonempty(const unsigned char *mark, const int md[3], int i, int j, int k)
{
    return mark[(i / MC) + md[0] * ((j / MC) + md[1] * (k / MC))];
}

/* non-empty cells of the box of cells [lo, hi) (hi: voxel index) */
static long count_box(const unsigned char *mark, const int md[3], const int lo[3], const int hi[3])
{
    long n = 0;
    int i, j, k;
    for (k = lo[2]; k < hi[2]; k++)
        for (j = lo[1]; j < hi[1]; j++)
            for (i = lo[0]; i < hi[0]; i++) n += cell_nonempty(mark, md, i, j, k);
    return n;
}

/* node i's box: the union of its ranks' boxes */
static void node_box(const pvr_decomp *d, const pvr_decomp_node *nd, int lo[3], int hi[3])
{
    int r, a, l[3], h[3];
    for (a = 0; a < 3; a++) {
        lo[a] = 1 << 30;
        hi[a] = -1;
    }
    for (r = nd->r0; r < nd->r0 + nd->n; r++) {
        pvr_decomp_brick(d, r, l, h);
        for (a = 0; a < 3; a++) {
            if (l[a] < lo[a]) lo[a] = l[a];
            if (h[a] > hi[a]) hi[a] = h[a];
        }
    }
}

static void check_tree(const int gd[3], int p, const unsigned char *mark, const char *what)
{
    int md[3], i, r, a, ncells = (gd[0] - 1) * (gd[1] - 1) * (gd[2] - 1), checked = 0;
    size_t nm, m;
    uint32_t *cost;
    pvr_decomp *d, *dc;
    pvr_err e;
    unsigned char *seen = calloc((size_t)ncells, 1);
    pvr_decomp_macrocells(gd, md);
    cr_assert_eq(md[0], (gd[0] - 2) / MC + 1);
    nm = (size_t)md[0] * md[1] * md[2];
    cost = malloc(nm * sizeof *cost);
    for (m = 0; m < nm; m++) cost[m] = mark[m];
    cr_assert_eq(pvr_decomp_create_cost(gd, p, cost, &d, &e), PVR_OK, "%s: %s", what, e.msg);
    free(cost);
    cr_assert_eq(pvr_decomp_create(gd, p, &dc, &e), PVR_OK);
    cr_assert_eq(pvr_decomp_nodes(d), pvr_decomp_nodes(dc));
    /* tiling */
    for (r = 0; r < p; r++) {
        int lo[3], hi[3], x, y, z;
        pvr_decomp_brick(d, r, lo, hi);
        for (a = 0; a < 3; a++) cr_assert(lo[a] < hi[a] && lo[a] >= 0 && hi[a] <= gd[a] - 1, "%s: rank %d box", what, r);
        for (z = lo[2]; z < hi[2]; z++)
            for (y = lo[1]; y < hi[1]; y++)
                for (x = lo[0]; x < hi[0]; x++) seen[x + (gd[0] - 1) * (y + (gd[1] - 1) * z)]++;
    }
    for (i = 0; i < ncells; i++) cr_assert_eq(seen[i], 1, "%s: cell %d in %d boxes", what, i, seen[i]);
    /* every split against the brute-force count */
    for (i = 0; i < pvr_decomp_nodes(d); i++) {
        pvr_decomp_node nd, ndc;
        int lo[3], hi[3], pl, nl, pmin, pmax, axis, l2[3], h2[3];
        long total, best = -1, chosen = -1;
        pvr_decomp_node_get(d, i, &nd);
        pvr_decomp_node_get(dc, i, &ndc);
        cr_assert(nd.r0 == ndc.r0 && nd.n == ndc.n && nd.lo_child == ndc.lo_child && nd.depth == ndc.depth,
                  "%s: node %d's shape differs from the cells' tree", what, i);
        cr_assert(nd.lo_child < 0 || nd.hi_child >= 0);
        if (nd.lo_child < 0) continue;
        node_box(d, &nd, lo, hi);
        for (axis = 0, a = 1; a < 3; a++)
            if (hi[a] - lo[a] > hi[axis] - lo[axis]) axis = a;
        cr_assert_eq(nd.axis, axis, "%s: node %d splits axis %d, not its longest", what, i, nd.axis);
        nl = (nd.n + 1) / 2;
        total = count_box(mark, md, lo, hi);
        if (total == 0 || hi[axis] - lo[axis] < nd.n) { /* the cells' plane */
            int w = hi[axis] - lo[axis], cp = lo[axis] + (w * nl + nd.n / 2) / nd.n;
            if (cp < lo[axis] + 1) cp = lo[axis] + 1;
            if (cp > hi[axis] - 1) cp = hi[axis] - 1;
            cr_expect_eq(nd.plane, cp, "%s: node %d (no cost or too thin) must split at the cells' plane", what, i);
            continue;
        }
        pmin = lo[axis] + nl;
        pmax = hi[axis] - (nd.n - nl);
        cr_assert(nd.plane >= pmin && nd.plane <= pmax, "%s: node %d plane %d outside [%d, %d]", what, i, nd.plane,
                  pmin, pmax);
        for (pl = pmin; pl <= pmax; pl++) {
            long low, high, imb;
            memcpy(l2, lo, sizeof l2);
            memcpy(h2, hi, sizeof h2);
            h2[axis] = pl;
            low = count_box(mark, md, l2, h2);
            l2[axis] = pl;
            h2[axis] = hi[axis];
            high = count_box(mark, md, l2, h2);
            cr_assert_eq(low + high, total);
            imb = labs(low * nd.n - total * nl);
            if (best < 0 || imb < best) best = imb;
            if (pl == nd.plane) chosen = imb;
        }
        cr_expect_eq(chosen, best, "%s: node %d chose plane %d (imbalance %ld) but %ld was possible", what, i, nd.plane,
                     chosen, best);
        checked++;
    }
    cr_expect(checked > 0 || p == 1, "%s: no split was checked", what);
    free(seen);
    pvr_decomp_destroy(d);
    pvr_decomp_destroy(dc);
}

static unsigned lcg(unsigned *s) { return (*s = *s * 1103515245u + 12345u) >> 16; }

Test(decomp_cost, splits_match_a_brute_force_count)
{
    static const int dims[][3] = {{41, 33, 29}, {64, 17, 50}, {25, 25, 25}, {90, 12, 12}};
    static const int ps[] = {2, 3, 4, 5, 7, 8, 16};
    unsigned seed = 7;
    size_t di, pi;
    for (di = 0; di < sizeof dims / sizeof dims[0]; di++)
        for (pi = 0; pi < sizeof ps / sizeof ps[0]; pi++) {
            int md[3], pattern;
            size_t nm, m;
            unsigned char *mark;
            pvr_decomp_macrocells(dims[di], md);
            nm = (size_t)md[0] * md[1] * md[2];
            mark = malloc(nm);
            for (pattern = 0; pattern < 3; pattern++) {
                char what[96];
                for (m = 0; m < nm; m++) {
                    int i = (int)(m % (size_t)md[0]), j = (int)(m / (size_t)md[0] % (size_t)md[1]);
                    mark[m] = pattern == 0 ? (lcg(&seed) % 3 == 0)            /* scattered */
                              : pattern == 1 ? (i + j < (md[0] + md[1]) / 3)    /* a corner */
                                             : (i == md[0] / 2);               /* one slab of macrocells */
                }
                snprintf(what, sizeof what, "%dx%dx%d p=%d pattern %d", dims[di][0], dims[di][1], dims[di][2], ps[pi],
                         pattern);
                check_tree(dims[di], ps[pi], mark, what);
            }
            free(mark);
        }
}

/* The point of it: leaves' costs more even than the cells' split gives. */
Test(decomp_cost, a_corner_of_cost_is_shared_evenly)
{
    const int gd[3] = {65, 65, 65};
    int md[3], r, p = 4, t;
    size_t nm, m;
    uint32_t *cost;
    unsigned char *mark;
    pvr_decomp *d[2];
    pvr_err e;
    double worst[2];
    pvr_decomp_macrocells(gd, md);
    nm = (size_t)md[0] * md[1] * md[2];
    cost = malloc(nm * sizeof *cost);
    mark = malloc(nm);
    for (m = 0; m < nm; m++) {
        int i = (int)(m % (size_t)md[0]), j = (int)(m / (size_t)md[0] % (size_t)md[1]), k = (int)(m / (size_t)md[0] / (size_t)md[1]);
        mark[m] = i < 3 && j < 3 && k < 4;
        cost[m] = mark[m];
    }
    cr_assert_eq(pvr_decomp_create(gd, p, &d[0], &e), PVR_OK);
    cr_assert_eq(pvr_decomp_create_cost(gd, p, cost, &d[1], &e), PVR_OK);
    for (t = 0; t < 2; t++) {
        long c[16], total = 0, mx = 0;
        for (r = 0; r < p; r++) {
            int lo[3], hi[3];
            pvr_decomp_brick(d[t], r, lo, hi);
            c[r] = count_box(mark, md, lo, hi);
            total += c[r];
            if (c[r] > mx) mx = c[r];
        }
        worst[t] = (double)mx / ((double)total / p);
    }
    cr_expect(worst[0] > 2.5, "the cells' split should be uneven here (%g)", worst[0]);
    cr_expect(worst[1] < 1.1, "the cost split leaves max/mean %g", worst[1]);
    cr_assert(pvr_decomp_same(d[0], d[0]) && !pvr_decomp_same(d[0], d[1]));
    pvr_decomp_destroy(d[0]);
    pvr_decomp_destroy(d[1]);
    free(cost);
    free(mark);
}

Test(decomp_cost, no_cost_is_the_cells_tree)
{
    const int gd[3] = {30, 40, 20};
    pvr_decomp *a, *b;
    pvr_err e;
    cr_assert_eq(pvr_decomp_create(gd, 6, &a, &e), PVR_OK);
    cr_assert_eq(pvr_decomp_create_cost(gd, 6, NULL, &b, &e), PVR_OK);
    cr_expect(pvr_decomp_same(a, b));
    pvr_decomp_destroy(a);
    pvr_decomp_destroy(b);
}
