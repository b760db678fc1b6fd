/*
 * decomp.c - the k-d tree over ranks and its visibility order.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "pvri.h"
#include "pvr/decomp.h"
#include "insitui.h"

struct pvr_decomp {
    int p, nnodes;
    pvr_decomp_node *node;
    int (*box)[6]; /* per rank: lo[3], hi[3] */
    pvri_order_fn order_fn; /* a host's own order (lib/insitu.c), or NULL: the tree's */
    void *order_user;
    /* the cost split (NULL: cells): per macrocell, mdims of them */
    const uint32_t *mcost;
    int mdims[3];
    double *slab; /* scratch: the cost of each cell slab along an axis */
};

/* The cost of each cell slab i (lo[axis] <= i < hi[axis]) of the box: the
 * sum over its cells of their macrocells' cost. Cells in the same
 * macrocell column share it, so per slab it is a sum over macrocells of
 * cost x the cells of the box they hold on the other two axes. */
static void decomp_slabs(const pvr_decomp *d, const int lo[3], const int hi[3], int axis, double *slab)
{
    const int b = (axis + 1) % 3, c = (axis + 2) % 3;
    int i, mb, mc, m[3];
    for (i = lo[axis]; i < hi[axis]; i++) {
        double sum = 0;
        m[axis] = i / PVR_DECOMP_MC;
        for (mc = lo[c] / PVR_DECOMP_MC; mc * PVR_DECOMP_MC < hi[c]; mc++) {
            int c0 = mc * PVR_DECOMP_MC > lo[c] ? mc * PVR_DECOMP_MC : lo[c];
            int c1 = (mc + 1) * PVR_DECOMP_MC < hi[c] ? (mc + 1) * PVR_DECOMP_MC : hi[c];
            m[c] = mc;
            for (mb = lo[b] / PVR_DECOMP_MC; mb * PVR_DECOMP_MC < hi[b]; mb++) {
                int b0 = mb * PVR_DECOMP_MC > lo[b] ? mb * PVR_DECOMP_MC : lo[b];
                int b1 = (mb + 1) * PVR_DECOMP_MC < hi[b] ? (mb + 1) * PVR_DECOMP_MC : hi[b];
                uint32_t w;
                m[b] = mb;
                w = d->mcost[(size_t)m[0] + (size_t)d->mdims[0] * ((size_t)m[1] + (size_t)d->mdims[1] * (size_t)m[2])];
                if (w) sum += (double)w * (double)(b1 - b0) * (double)(c1 - c0);
            }
        }
        slab[i - lo[axis]] = sum;
    }
}

/* The split plane on axis for n ranks (nl low) balancing the cost: the
 * plane whose low side's cost is nearest nl / n of the box's, each side
 * keeping at least as many cells along the axis as it has ranks (so every
 * rank below gets a cell); among equals the one nearest the cells' plane.
 * Returns the cells' plane when the box costs nothing. */
static int decomp_cost_plane(const pvr_decomp *d, const int lo[3], const int hi[3], int axis, int n, int nl,
                             int cells_plane)
{
    double total = 0, below = 0, best = -1;
    int i, w = hi[axis] - lo[axis], pmin = lo[axis] + nl, pmax = hi[axis] - (n - nl), plane = cells_plane;
    decomp_slabs(d, lo, hi, axis, d->slab);
    for (i = 0; i < w; i++) total += d->slab[i];
    if (!(total > 0)) return cells_plane;
    for (i = 0; i < w; i++) {
        int pl = lo[axis] + i + 1; /* the plane after slab i */
        below += d->slab[i];
        if (pl >= pmin && pl <= pmax) {
            double m = fabs(below * n - total * nl);
            if (best < 0 || m < best || (m == best && abs(pl - cells_plane) < abs(plane - cells_plane))) {
                best = m;
                plane = pl;
            }
        }
    }
    return plane;
}

static int decomp_build(pvr_decomp *d, int r0, int n, const int lo[3], const int hi[3], int depth, pvr_err *err)
{
    int me = d->nnodes++, a, axis = 0, best = -1, nl, plane, l2[3], h2[3];
    pvr_decomp_node *nd = &d->node[me];
    nd->r0 = r0;
    nd->n = n;
    nd->depth = depth;
    nd->lo_child = nd->hi_child = -1;
    nd->axis = -1;
    nd->plane = 0;
    if (n == 1) {
        memcpy(d->box[r0], lo, 3 * sizeof(int));
        memcpy(d->box[r0] + 3, hi, 3 * sizeof(int));
        return me;
    }
    for (a = 0; a < 3; a++)
        if (hi[a] - lo[a] > best) {
            best = hi[a] - lo[a];
            axis = a;
        }
    nl = (n + 1) / 2;
    /* A split needs a cell on each side; whether the sides can be split
     * further is the recursion's question (so 48^3 over 64 ranks is the
     * 4 x 4 x 4 block split, not refused for lacking 64 cells on one axis). */
    if (best < 2) {
        pvr_err_set(err, PVR_EINVAL,
                    "decomposition: %d ranks left for a box of one cell per axis; too many ranks for the volume", n);
        return -1;
    }
    /* cells divided in proportion nl : n - nl, at least one on each side */
    plane = lo[axis] + (int)(((long long)best * nl + n / 2) / n);
    if (plane - lo[axis] < 1) plane = lo[axis] + 1;
    if (hi[axis] - plane < 1) plane = hi[axis] - 1;
    /* or the cost in that proportion, where the axis has a cell per rank
     * (else the block split above, which the recursion can finish) */
    if (d->mcost && best >= n) plane = decomp_cost_plane(d, lo, hi, axis, n, nl, plane);
    nd->axis = axis;
    nd->plane = plane;
    memcpy(l2, lo, sizeof l2);
    memcpy(h2, hi, sizeof h2);
    h2[axis] = plane;
    {
        int c = decomp_build(d, r0, nl, l2, h2, depth + 1, err);
        if (c < 0) return -1;
        d->node[me].lo_child = c;
    }
    memcpy(h2, hi, sizeof h2);
    l2[axis] = plane;
    {
        int c = decomp_build(d, r0 + nl, n - nl, l2, h2, depth + 1, err);
        if (c < 0) return -1;
        d->node[me].hi_child = c;
    }
    return me;
}

pvr_status pvr_decomp_create(const int gdims[3], int p, pvr_decomp **out, pvr_err *err)
{
    return pvr_decomp_create_cost(gdims, p, NULL, out, err);
}

void pvr_decomp_macrocells(const int gdims[3], int mdims[3])
{
    int a;
    if (!mdims) return;
    for (a = 0; a < 3; a++) mdims[a] = gdims && gdims[a] >= 2 ? (gdims[a] - 2) / PVR_DECOMP_MC + 1 : 0;
}

pvr_status pvr_decomp_create_cost(const int gdims[3], int p, const uint32_t *mcost, pvr_decomp **out, pvr_err *err)
{
    pvr_decomp *d;
    int lo[3] = {0, 0, 0}, hi[3], a, mx = 0;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "decomposition: no output pointer");
    *out = NULL;
    if (!gdims || p < 1 || p > 1 << 20)
        return pvr_err_set(err, PVR_EINVAL, "decomposition: process count %d out of range", p);
    for (a = 0; a < 3; a++) {
        if (gdims[a] < 2) return pvr_err_set(err, PVR_EINVAL, "decomposition: dimension %d < 2", gdims[a]);
        hi[a] = gdims[a] - 1;
    }
    d = calloc(1, sizeof *d);
    if (!d) return pvr_err_set(err, PVR_ENOMEM, "decomposition: out of memory");
    d->p = p;
    d->node = calloc((size_t)(2 * p), sizeof *d->node);
    d->box = calloc((size_t)p, sizeof *d->box);
    if (mcost) {
        pvr_decomp_macrocells(gdims, d->mdims);
        d->mcost = mcost;
        for (a = 0; a < 3; a++)
            if (gdims[a] > mx) mx = gdims[a];
        d->slab = malloc((size_t)mx * sizeof *d->slab);
    }
    if (!d->node || !d->box || (mcost && !d->slab)) {
        pvr_decomp_destroy(d);
        return pvr_err_set(err, PVR_ENOMEM, "decomposition: out of memory");
    }
    if (decomp_build(d, 0, p, lo, hi, 0, err) < 0) {
        pvr_decomp_destroy(d);
        return PVR_EINVAL;
    }
    d->mcost = NULL; /* the caller's; only the boxes are kept */
    free(d->slab);
    d->slab = NULL;
    *out = d;
    return PVR_OK;
}

void pvr_decomp_destroy(pvr_decomp *d)
{
    if (!d) return;
    free(d->node);
    free(d->box);
    free(d->slab);
    free(d);
}

/* NULL trees and indices out of range are harmless: counts are 0, boxes
 * and nodes come back zeroed (a node with no ranks and no children), and
 * nothing is read past the arrays. */
int pvr_decomp_size(const pvr_decomp *d) { return d ? d->p : 0; }
int pvr_decomp_nodes(const pvr_decomp *d) { return d ? d->nnodes : 0; }

void pvr_decomp_node_get(const pvr_decomp *d, int i, pvr_decomp_node *out)
{
    if (!out) return;
    if (!d || i < 0 || i >= d->nnodes) {
        memset(out, 0, sizeof *out);
        out->lo_child = out->hi_child = out->axis = -1;
        return;
    }
    *out = d->node[i];
}

int pvr_decomp_same(const pvr_decomp *a, const pvr_decomp *b)
{
    if (!a || !b || a->p != b->p || a->nnodes != b->nnodes) return 0;
    return memcmp(a->box, b->box, (size_t)a->p * sizeof *a->box) == 0 &&
           memcmp(a->node, b->node, (size_t)a->nnodes * sizeof *a->node) == 0;
}

void pvr_decomp_brick(const pvr_decomp *d, int r, int lo[3], int hi[3])
{
    if (!lo || !hi) return;
    if (!d || r < 0 || r >= d->p) {
        memset(lo, 0, 3 * sizeof(int));
        memset(hi, 0, 3 * sizeof(int));
        return;
    }
    memcpy(lo, d->box[r], 3 * sizeof(int));
    memcpy(hi, d->box[r] + 3, 3 * sizeof(int));
}

int pvr_decomp_low_first(const pvr_decomp *d, int i, const pvr_camera *cam, const double spacing[3],
                         const double origin[3])
{
    const pvr_decomp_node *nd;
    double w;
    if (!d || !cam || i < 0 || i >= d->nnodes) return 0;
    nd = &d->node[i];
    if (nd->axis < 0) return 1;
    if (cam->ortho) return cam->fwd[nd->axis] >= 0; /* looking toward +axis: low side first */
    w = (origin ? origin[nd->axis] : 0.0) + nd->plane * (spacing ? spacing[nd->axis] : 1.0);
    return cam->eye[nd->axis] <= w;
}

static void decomp_order_rec(const pvr_decomp *d, int i, const pvr_camera *cam, const double sp[3],
                             const double org[3], int *order, int *k)
{
    const pvr_decomp_node *nd = &d->node[i];
    if (nd->lo_child < 0) {
        order[(*k)++] = nd->r0;
        return;
    }
    if (pvr_decomp_low_first(d, i, cam, sp, org)) {
        decomp_order_rec(d, nd->lo_child, cam, sp, org, order, k);
        decomp_order_rec(d, nd->hi_child, cam, sp, org, order, k);
    } else {
        decomp_order_rec(d, nd->hi_child, cam, sp, org, order, k);
        decomp_order_rec(d, nd->lo_child, cam, sp, org, order, k);
    }
}

void pvr_decomp_order(const pvr_decomp *d, const pvr_camera *cam, const double spacing[3], const double origin[3],
                      int *order)
{
    int k = 0;
    if (!d || !order) return;
    if (!cam) { /* no view: rank order */
        for (k = 0; k < d->p; k++) order[k] = k;
        return;
    }
    if (d->order_fn) {
        d->order_fn(d->order_user, cam, order);
        return;
    }
    decomp_order_rec(d, 0, cam, spacing, origin, order, &k);
}

/* A tree built elsewhere (lib/insitu.c: a host's layout): nodes as given,
 * node 0 the root, leaves holding one rank each (r0; any numbering), and
 * each rank's owned box. */
pvr_status pvri_decomp_from_nodes(int p, int nnodes, const pvr_decomp_node *nodes, const int (*box)[6],
                                  pvr_decomp **out)
{
    pvr_decomp *d;
    *out = NULL;
    if (p < 1 || nnodes < 1 || nnodes > 2 * p) return PVR_EINVAL;
    d = calloc(1, sizeof *d);
    if (!d) return PVR_ENOMEM;
    d->p = p;
    d->nnodes = nnodes;
    d->node = calloc((size_t)nnodes, sizeof *d->node);
    d->box = calloc((size_t)p, sizeof *d->box);
    if (!d->node || !d->box) {
        pvr_decomp_destroy(d);
        return PVR_ENOMEM;
    }
    memcpy(d->node, nodes, (size_t)nnodes * sizeof *d->node);
    memcpy(d->box, box, (size_t)p * sizeof *d->box);
    *out = d;
    return PVR_OK;
}

void pvri_decomp_set_order(pvr_decomp *d, pvri_order_fn fn, void *user)
{
    d->order_fn = fn;
    d->order_user = user;
}

/* The separating plane for n boxes (ranks[0..n-1] index box: lo xyz, hi
 * xyz): among the planes at a box's low face on each axis that put every
 * box wholly on one side, with both sides non-empty, the most balanced
 * (then the one with more boxes below; then the first axis, the first
 * box). ranks is reordered: the low side first (lo_n boxes), each side in
 * its previous order. Returns lo_n, or -1 when no plane separates them.
 * Shared by the in-situ tree (lib/insitu.c, voxel boxes) and the
 * compositor's order from bounds (lib/compositor.c, world boxes). */
int pvri_box_split(const double (*box)[6], int *ranks, int n, int *tmp, int *axis, double *plane)
{
    int a, i, j, best_axis = -1, best_low = 0, best_cost = 0, lo_n, c;
    double best_plane = 0.0;
    for (a = 0; a < 3; a++)
        for (i = 0; i < n; i++) {
            double P = box[ranks[i]][a];
            int low = 0, high = 0, cost;
            for (j = 0; j < n; j++) {
                const double *b = box[ranks[j]];
                if (b[3 + a] <= P) low++;
                else if (b[a] >= P) high++;
            }
            if (low + high != n || low == 0 || high == 0) continue;
            cost = abs(2 * low - n);
            if (best_axis < 0 || cost < best_cost || (cost == best_cost && low > best_low)) {
                best_axis = a;
                best_plane = P;
                best_low = low;
                best_cost = cost;
            }
        }
    if (best_axis < 0) return -1;
    lo_n = 0;
    for (i = 0; i < n; i++)
        if (box[ranks[i]][3 + best_axis] <= best_plane) tmp[lo_n++] = ranks[i];
    c = lo_n;
    for (i = 0; i < n; i++)
        if (!(box[ranks[i]][3 + best_axis] <= best_plane)) tmp[c++] = ranks[i];
    memcpy(ranks, tmp, (size_t)n * sizeof *ranks);
    *axis = best_axis;
    *plane = best_plane;
    return lo_n;
}

/* Front to back by recursive splits (pvri_box_split); the side of each
 * plane the camera sees first as in pvr_decomp_low_first. On failure
 * ranks[0..*nbad-1] are the boxes no plane separates. */
static int box_order_rec(const double (*box)[6], const pvr_camera *cam, int *ranks, int n, int *tmp, int *order,
                         int *k, int *nbad)
{
    int axis, lo_n, low_first;
    double plane;
    if (n == 1) {
        order[(*k)++] = ranks[0];
        return 0;
    }
    if ((lo_n = pvri_box_split(box, ranks, n, tmp, &axis, &plane)) < 0) {
        *nbad = n;
        memmove(order, ranks, (size_t)n * sizeof *order); /* the culprits, for the message */
        return -1;
    }
    low_first = cam->ortho ? cam->fwd[axis] >= 0 : cam->eye[axis] <= plane;
    if (low_first) {
        if (box_order_rec(box, cam, ranks, lo_n, tmp, order, k, nbad)) return -1;
        return box_order_rec(box, cam, ranks + lo_n, n - lo_n, tmp, order, k, nbad);
    }
    if (box_order_rec(box, cam, ranks + lo_n, n - lo_n, tmp, order, k, nbad)) return -1;
    return box_order_rec(box, cam, ranks, lo_n, tmp, order, k, nbad);
}

pvr_status pvri_box_order(int p, const double (*box)[6], const pvr_camera *cam, int *order, int *nbad)
{
    int *ranks = malloc((size_t)p * sizeof *ranks), *tmp = malloc((size_t)p * sizeof *tmp), k = 0, r, bad;
    *nbad = 0;
    if (!ranks || !tmp) {
        free(ranks);
        free(tmp);
        return PVR_ENOMEM;
    }
    for (r = 0; r < p; r++) ranks[r] = r;
    bad = box_order_rec(box, cam, ranks, p, tmp, order, &k, nbad);
    free(ranks);
    free(tmp);
    return bad ? PVR_EINVAL : PVR_OK;
}
