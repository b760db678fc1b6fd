/*
 * decomp.c - the k-d tree over ranks and its visibility order.
 */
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
};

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
    pvr_decomp *d;
    int lo[3] = {0, 0, 0}, hi[3], a;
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
    if (!d->node || !d->box) {
        pvr_decomp_destroy(d);
        return pvr_err_set(err, PVR_ENOMEM, "decomposition: out of memory");
    }
    if (decomp_build(d, 0, p, lo, hi, 0, err) < 0) {
        pvr_decomp_destroy(d);
        return PVR_EINVAL;
    }
    *out = d;
    return PVR_OK;
}

void pvr_decomp_destroy(pvr_decomp *d)
{
    if (!d) return;
    free(d->node);
    free(d->box);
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
