/*
 * insitu.c - the host's own blocks as a context's bricks (pvr/insitu.h).
 *
 * pvr_ctx_set_block: every rank packs its descriptor as INS_REC doubles;
 * rank 0 gathers them and broadcasts the table, so every rank checks the
 * same table the same way and fails with the same message. The boxes are
 * turned into owned regions in pvr's convention (points: neighbours share
 * their boundary plane), checked pairwise for overlap and for covering the
 * grid (their cells add up to the grid's), then split recursively: a node
 * takes the plane, among its boxes' low faces, that no box straddles and
 * that divides them most evenly (ties: more on the low side, as
 * pvr_decomp_create does), until one box is left. That is the k-d tree the
 * compositors order the ranks with (leaves hold one rank, any numbering;
 * binary-swap falls back to pairing by the order when the tree is not its
 * balanced shape).
 *
 * Ghosts: rank r's brick stores pvr_brick_stored_box(region_r); the host
 * holds its box plus `ghost` voxels (clipped to the grid). When the stored
 * box reaches beyond that, r receives from every other rank q the part of
 * its stored box inside q's own box (without q's ghosts). Each rank works
 * out the whole plan from the table, so senders and receivers agree; the
 * exchange runs in p - 1 rounds of pvr_sendrecv (round d: to rank + d,
 * from rank - d), pairs with nothing to say skipped. Pieces travel in the
 * brick's voxel type (float64 already converted to float32).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvri.h"
#include "pvr/insitu.h"
#include "insitui.h"
#include "tags.h"

#define INS_REC 24 /* doubles per rank's descriptor */

typedef struct ins_box {
    int lo[3], hi[3]; /* inclusive */
} ins_box;

typedef struct ins_piece {
    int peer;
    ins_box box;
    void *buf; /* brick-type voxels of box, x fastest */
    size_t bytes;
} ins_piece;

struct pvri_insitu {
    int p, rank;
    int gdims[3];
    double spacing[3], origin[3];
    int own, htype, ghost, fixed;
    pvr_voxel_type btype;
    size_t hes, bes; /* bytes per voxel: host, brick */
    double range[2];
    ins_box *host;   /* per rank: the host's own voxels */
    ins_box *region; /* per rank: the owned region (pvr's convention) */
    ins_box *avail;  /* per rank: host box plus ghosts, clipped */
    /* this rank */
    const char *data;
    ptrdiff_t stride[3];
    ins_piece *in, *out; /* pieces received / sent */
    int nin, nout;
    char *row;           /* one row of the host box, brick type (the range) */
    pvr_block_order_fn order_fn; /* the host's order, or NULL */
    void *order_user;
    int *ord;                    /* p entries */
    unsigned char *seen;         /* p entries */
};

void pvr_block_init(pvr_block *b)
{
    int a;
    if (!b) return;
    memset(b, 0, sizeof *b);
    for (a = 0; a < 3; a++) b->spacing[a] = 1;
    b->own = PVR_OWN_POINTS;
    b->type = PVR_FLOAT32;
}

void pvri_insitu_free(pvri_insitu *s)
{
    int i;
    if (!s) return;
    for (i = 0; i < s->nin; i++) free(s->in[i].buf);
    free(s->in);
    free(s->out);
    free(s->row);
    free(s->ord);
    free(s->seen);
    free(s->host);
    free(s->region);
    free(s->avail);
    free(s);
}

static size_t host_size(int type)
{
    return type == PVR_BLOCK_FLOAT64 ? 8 : pvr_voxel_size((pvr_voxel_type)type);
}

static int box_empty(const ins_box *b)
{
    return b->lo[0] > b->hi[0] || b->lo[1] > b->hi[1] || b->lo[2] > b->hi[2];
}

static ins_box box_and(const ins_box *a, const ins_box *b)
{
    ins_box r;
    int k;
    for (k = 0; k < 3; k++) {
        r.lo[k] = a->lo[k] > b->lo[k] ? a->lo[k] : b->lo[k];
        r.hi[k] = a->hi[k] < b->hi[k] ? a->hi[k] : b->hi[k];
    }
    return r;
}

static int box_inside(const ins_box *a, const ins_box *b) /* a within b */
{
    int k;
    for (k = 0; k < 3; k++)
        if (a->lo[k] < b->lo[k] || a->hi[k] > b->hi[k]) return 0;
    return 1;
}

static size_t box_voxels(const ins_box *b)
{
    if (box_empty(b)) return 0;
    return (size_t)(b->hi[0] - b->lo[0] + 1) * (size_t)(b->hi[1] - b->lo[1] + 1) * (size_t)(b->hi[2] - b->lo[2] + 1);
}

/* --- the descriptor table ----------------------------------------------------- */

enum { LOC_OK = 0, LOC_NODATA = 1, LOC_TYPE = 2, LOC_GHOST = 3, LOC_OWN = 4, LOC_STRIDE = 5 };

static void pack(const pvr_block *b, double *x)
{
    int a;
    memset(x, 0, INS_REC * sizeof *x);
    x[0] = 1;
    if (!b->data) x[1] = LOC_NODATA;
    else if (!host_size(b->type)) x[1] = LOC_TYPE;
    else if (b->ghost < 0 || b->ghost > 1 << 20) x[1] = LOC_GHOST;
    else if (b->own != PVR_OWN_POINTS && b->own != PVR_OWN_CELLS) x[1] = LOC_OWN;
    else if ((b->stride[0] || b->stride[1] || b->stride[2]) && (!b->stride[0] || !b->stride[1] || !b->stride[2]))
        x[1] = LOC_STRIDE;
    for (a = 0; a < 3; a++) {
        x[2 + a] = b->gdims[a];
        x[5 + a] = b->spacing[a];
        x[8 + a] = b->origin[a];
        x[11 + a] = b->lo[a];
        x[14 + a] = b->hi[a];
    }
    x[17] = b->own;
    x[18] = b->type;
    x[19] = b->ghost;
    x[20] = b->fixed_range != 0;
    x[21] = b->range[0];
    x[22] = b->range[1];
    x[23] = b->order != NULL;
}

static const char *own_name(int own) { return own == PVR_OWN_CELLS ? "cells" : "points"; }

static int is_int(double v) { return v == floor(v) && fabs(v) <= 1 << 30; }

/* Checks the table; fills s's per-rank boxes. Same verdict on every rank. */
static pvr_status check_table(pvri_insitu *s, const double *tab, pvr_err *err)
{
    const double *x0 = tab;
    int r, a, q;
    for (a = 0; a < 3; a++) {
        if (!is_int(x0[2 + a]) || x0[2 + a] < 2)
            return pvr_err_set(err, PVR_EINVAL, "set_block: rank 0: grid dimension %c is %g (want an integer >= 2)",
                               "xyz"[a], x0[2 + a]);
        if (!(x0[5 + a] > 0) || !isfinite(x0[5 + a]) || !isfinite(x0[8 + a]))
            return pvr_err_set(err, PVR_EINVAL, "set_block: rank 0: spacing or origin on %c not positive and finite",
                               "xyz"[a]);
        s->gdims[a] = (int)x0[2 + a];
        s->spacing[a] = x0[5 + a];
        s->origin[a] = x0[8 + a];
    }
    for (r = 0; r < s->p; r++) {
        const double *x = tab + (size_t)r * INS_REC;
        if (x[0] != 1) return pvr_err_set(err, PVR_EPROTO, "set_block: rank %d sent no descriptor", r);
        switch ((int)x[1]) {
        case LOC_OK: break;
        case LOC_NODATA: return pvr_err_set(err, PVR_EINVAL, "set_block: rank %d passed no data pointer", r);
        case LOC_TYPE:
            return pvr_err_set(err, PVR_EINVAL,
                               "set_block: rank %d: unknown voxel type %g (uint8, int16, uint16, float32, float64)", r,
                               x[18]);
        case LOC_GHOST: return pvr_err_set(err, PVR_EINVAL, "set_block: rank %d: ghost width %g < 0", r, x[19]);
        case LOC_STRIDE:
            return pvr_err_set(err, PVR_EINVAL,
                               "set_block: rank %d: some strides are 0 and others not (all 0: a dense array)", r);
        default: return pvr_err_set(err, PVR_EINVAL, "set_block: rank %d: unknown ownership %g", r, x[17]);
        }
        for (a = 0; a < 3; a++)
            if (x[2 + a] != x0[2 + a] || x[5 + a] != x0[5 + a] || x[8 + a] != x0[8 + a])
                return pvr_err_set(err, PVR_EINVAL,
                                   "set_block: rank %d's grid (dims, spacing or origin on %c) differs from rank 0's", r,
                                   "xyz"[a]);
        if (x[17] != x0[17])
            return pvr_err_set(err, PVR_EINVAL, "set_block: rank %d states %s ownership, rank 0 %s", r,
                               own_name((int)x[17]), own_name((int)x0[17]));
        if (x[18] != x0[18])
            return pvr_err_set(err, PVR_EINVAL, "set_block: rank %d's voxel type differs from rank 0's", r);
        if (x[23] != x0[23])
            return pvr_err_set(err, PVR_EINVAL, "set_block: rank %d %s an order callback, rank 0 %s", r,
                               x[23] ? "passes" : "does not pass", x0[23] ? "does" : "does not");
        if (x[20] != x0[20])
            return pvr_err_set(err, PVR_EINVAL, "set_block: rank %d %s the value range, rank 0 %s", r,
                               x[20] ? "fixes" : "does not fix", x0[20] ? "does" : "does not");
        for (a = 0; a < 3; a++) {
            int lo = (int)x[11 + a], hi = (int)x[14 + a];
            if (!is_int(x[11 + a]) || !is_int(x[14 + a]) || lo < 0 || hi > s->gdims[a] - 1 || lo > hi)
                return pvr_err_set(err, PVR_EINVAL, "set_block: rank %d's box on %c, [%g, %g], is not inside 0..%d", r,
                                   "xyz"[a], x[11 + a], x[14 + a], s->gdims[a] - 1);
            s->host[r].lo[a] = lo;
            s->host[r].hi[a] = hi;
            s->region[r].lo[a] = lo;
            s->region[r].hi[a] = x0[17] == PVR_OWN_CELLS ? (hi + 1 < s->gdims[a] ? hi + 1 : hi) : hi;
            if (s->region[r].hi[a] <= lo)
                return pvr_err_set(err, PVR_EINVAL,
                                   "set_block: rank %d's box [%d, %d] on %c owns no cell with %s ownership%s", r, lo,
                                   hi, "xyz"[a], own_name((int)x0[17]),
                                   x0[17] == PVR_OWN_CELLS ? " (a block one voxel thick at the grid's end)" : "");
            s->avail[r].lo[a] = lo - (int)x[19] < 0 ? 0 : lo - (int)x[19];
            s->avail[r].hi[a] = hi + (int)x[19] > s->gdims[a] - 1 ? s->gdims[a] - 1 : hi + (int)x[19];
        }
    }
    s->own = (int)x0[17];
    s->htype = (int)x0[18];
    s->fixed = x0[20] != 0;
    if (s->fixed) {
        if (!isfinite(x0[21]) || !isfinite(x0[22]) || !(x0[21] < x0[22]))
            return pvr_err_set(err, PVR_EINVAL, "set_block: rank 0's fixed range [%g, %g] is empty or not finite",
                               x0[21], x0[22]);
        s->range[0] = x0[21];
        s->range[1] = x0[22];
    }
    /* overlaps (in cells: region lo <= c < hi) */
    for (r = 0; r < s->p; r++)
        for (q = r + 1; q < s->p; q++) {
            const ins_box *A = &s->region[r], *B = &s->region[q];
            int ov = 1;
            for (a = 0; a < 3; a++)
                if (!((A->lo[a] > B->lo[a] ? A->lo[a] : B->lo[a]) < (A->hi[a] < B->hi[a] ? A->hi[a] : B->hi[a])))
                    ov = 0;
            if (ov)
                return pvr_err_set(err, PVR_EINVAL,
                                   "set_block: the blocks of ranks %d [%d..%d, %d..%d, %d..%d] and %d [%d..%d, %d..%d, "
                                   "%d..%d] overlap%s",
                                   r, s->host[r].lo[0], s->host[r].hi[0], s->host[r].lo[1], s->host[r].hi[1],
                                   s->host[r].lo[2], s->host[r].hi[2], q, s->host[q].lo[0], s->host[q].hi[0],
                                   s->host[q].lo[1], s->host[q].hi[1], s->host[q].lo[2], s->host[q].hi[2],
                                   s->own == PVR_OWN_CELLS ? " (with cell ownership neighbours' boxes are disjoint: "
                                                             "boxes that share their boundary plane want PVR_OWN_POINTS)"
                                                           : "");
        }
    {
        double cells = 0, total = 1;
        for (r = 0; r < s->p; r++) {
            double c = 1;
            for (a = 0; a < 3; a++) c *= (double)(s->region[r].hi[a] - s->region[r].lo[a]);
            cells += c;
        }
        for (a = 0; a < 3; a++) total *= (double)(s->gdims[a] - 1);
        if (cells == total && s->own == PVR_OWN_CELLS) { /* every voxel in one box too (the last planes) */
            double vox = 0, all = 1;
            for (r = 0; r < s->p; r++) vox += (double)box_voxels(&s->host[r]);
            for (a = 0; a < 3; a++) all *= (double)s->gdims[a];
            if (vox != all)
                return pvr_err_set(err, PVR_EINVAL,
                                   "set_block: with cell ownership the boxes hold %.0f of the grid's %.0f voxels: the "
                                   "last voxel plane of some axis is in no block (the last block ends at dims - 1)",
                                   vox, all);
        }
        if (cells != total)
            return pvr_err_set(err, PVR_EINVAL,
                               "set_block: the blocks cover %.0f of the grid's %.0f cells: some part of the grid is in "
                               "no block%s",
                               cells, total,
                               s->own == PVR_OWN_POINTS ? " (with point ownership neighbours share their boundary "
                                                          "plane: disjoint boxes want PVR_OWN_CELLS)"
                                                        : "");
    }
    return PVR_OK;
}

/* --- the k-d tree over the blocks ------------------------------------------- */

typedef struct tree_build {
    const double (*dbox)[6];
    pvr_decomp_node *node;
    int nnodes;
    int *tmp;
    pvr_err *err;
} tree_build;

static int build(tree_build *tb, int *ranks, int n, int depth)
{
    int me = tb->nnodes++, i, lo_n, c, axis = -1;
    double plane = 0.0;
    pvr_decomp_node *nd = &tb->node[me];
    int minr = ranks[0];
    for (i = 1; i < n; i++)
        if (ranks[i] < minr) minr = ranks[i];
    nd->r0 = minr;
    nd->n = n;
    nd->depth = depth;
    nd->lo_child = nd->hi_child = -1;
    nd->axis = -1;
    nd->plane = 0;
    if (n == 1) return me;
    lo_n = pvri_box_split(tb->dbox, ranks, n, tb->tmp, &axis, &plane);
    if (lo_n < 0) {
        char list[160];
        size_t k = 0;
        for (i = 0; i < n && k < sizeof list - 16; i++)
            k += (size_t)snprintf(list + k, sizeof list - k, "%s%d", i ? ", " : "", ranks[i]);
        if (i < n) snprintf(list + k, sizeof list - k, ", ...");
        pvr_err_set(tb->err, PVR_EINVAL,
                    "set_block: no axis-aligned plane separates the blocks of ranks %s (their boxes interlock): pvr "
                    "orders layouts that planes split recursively (slabs, pencils, a x b x c blocks, k-d trees)",
                    list);
        return -1;
    }
    nd->axis = axis;
    nd->plane = (int)plane; /* a box face: an integer */
    if ((c = build(tb, ranks, lo_n, depth + 1)) < 0) return -1;
    tb->node[me].lo_child = c;
    if ((c = build(tb, ranks + lo_n, n - lo_n, depth + 1)) < 0) return -1;
    tb->node[me].hi_child = c;
    return me;
}

static pvr_status build_tree(pvri_insitu *s, pvr_decomp **out, pvr_err *err)
{
    tree_build tb;
    int *ranks = malloc((size_t)s->p * sizeof *ranks), r;
    int(*box)[6] = malloc((size_t)s->p * sizeof *box);
    double(*dbox)[6] = malloc((size_t)s->p * sizeof *dbox);
    pvr_status st;
    memset(&tb, 0, sizeof tb);
    tb.node = calloc((size_t)(2 * s->p), sizeof *tb.node);
    tb.tmp = malloc((size_t)s->p * sizeof *tb.tmp);
    tb.err = err;
    if (!ranks || !box || !dbox || !tb.node || !tb.tmp) {
        st = pvr_err_set(err, PVR_ENOMEM, "set_block: out of memory");
        goto out;
    }
    for (r = 0; r < s->p; r++) {
        ranks[r] = r;
        memcpy(box[r], s->region[r].lo, 3 * sizeof(int));
        memcpy(box[r] + 3, s->region[r].hi, 3 * sizeof(int));
        for (int a = 0; a < 6; a++) dbox[r][a] = box[r][a];
    }
    tb.dbox = (const double(*)[6])dbox;
    if (build(&tb, ranks, s->p, 0) < 0) {
        st = PVR_EINVAL;
        goto out;
    }
    st = pvri_decomp_from_nodes(s->p, tb.nnodes, tb.node, (const int(*)[6])box, out);
    if (st) pvr_err_set(err, st, "set_block: out of memory");
out:
    free(ranks);
    free(box);
    free(dbox);
    free(tb.node);
    free(tb.tmp);
    return st;
}

/* With the host's order the tree only sizes the job: a balanced tree over
 * the ranks, leaves in reverse rank order so that binary-swap never takes
 * it for its own shape and pairs ranks by the (host's) order instead. */
static int build_rank_tree(pvr_decomp_node *node, int *nn, int *next, int n, int depth)
{
    int me = (*nn)++, c;
    node[me].n = n;
    node[me].depth = depth;
    node[me].lo_child = node[me].hi_child = -1;
    node[me].axis = -1;
    node[me].plane = 0;
    node[me].r0 = -1;
    if (n == 1) {
        node[me].r0 = (*next)--;
        return me;
    }
    c = build_rank_tree(node, nn, next, (n + 1) / 2, depth + 1);
    node[me].lo_child = c;
    c = build_rank_tree(node, nn, next, n / 2, depth + 1);
    node[me].hi_child = c;
    return me;
}

static int order_ok(pvri_insitu *s, int *bad_at, int *bad_val)
{
    int i;
    memset(s->seen, 0, (size_t)s->p);
    for (i = 0; i < s->p; i++) {
        int r = s->ord[i];
        if (r < 0 || r >= s->p || s->seen[r]) {
            *bad_at = i;
            *bad_val = r;
            return 0;
        }
        s->seen[r] = 1;
    }
    return 1;
}

/* pvr_decomp_order's hook: the host's order, rank order if it is no
 * permutation (the frame has failed already then, pvri_insitu_check_order) */
static void host_order(void *user, const pvr_camera *cam, int *order)
{
    pvri_insitu *s = user;
    int i, a, v;
    for (i = 0; i < s->p; i++) s->ord[i] = -1;
    s->order_fn(s->order_user, cam, s->ord);
    if (order_ok(s, &a, &v)) memcpy(order, s->ord, (size_t)s->p * sizeof *order);
    else
        for (i = 0; i < s->p; i++) order[i] = i;
}

pvr_status pvri_insitu_check_order(pvri_insitu *s, const pvr_camera *cam, pvr_err *err)
{
    int i, a, v;
    if (!s || !s->order_fn) return PVR_OK;
    for (i = 0; i < s->p; i++) s->ord[i] = -1;
    s->order_fn(s->order_user, cam, s->ord);
    if (order_ok(s, &a, &v)) return PVR_OK;
    return pvr_err_set(err, PVR_EINVAL,
                       "frame: the host's order callback gave %d at place %d: not a permutation of the ranks 0..%d "
                       "(frame abandoned on rank %d)",
                       v, a, s->p - 1, s->rank);
}

static pvr_status order_tree(pvri_insitu *s, pvr_decomp **out, pvr_err *err)
{
    pvr_decomp_node *node = calloc((size_t)(2 * s->p), sizeof *node);
    int(*box)[6] = malloc((size_t)s->p * sizeof *box), nn = 0, r;
    pvr_status st = PVR_ENOMEM;
    s->ord = malloc((size_t)s->p * sizeof *s->ord);
    s->seen = malloc((size_t)s->p);
    if (node && box && s->ord && s->seen) {
        int next = s->p - 1;
        build_rank_tree(node, &nn, &next, s->p, 0);
        for (r = 0; r < s->p; r++) {
            memcpy(box[r], s->region[r].lo, 3 * sizeof(int));
            memcpy(box[r] + 3, s->region[r].hi, 3 * sizeof(int));
        }
        st = pvri_decomp_from_nodes(s->p, nn, node, (const int(*)[6])box, out);
        if (!st) pvri_decomp_set_order(*out, host_order, s);
    }
    free(node);
    free(box);
    if (st) pvr_err_set(err, st, "set_block: out of memory");
    return st;
}

/* --- voxels ------------------------------------------------------------------- */

static const char *host_at(const pvri_insitu *s, int i, int j, int k)
{
    const ins_box *h = &s->host[s->rank];
    return s->data + (ptrdiff_t)(i - (h->lo[0] - s->ghost)) * s->stride[0] +
           (ptrdiff_t)(j - (h->lo[1] - s->ghost)) * s->stride[1] + (ptrdiff_t)(k - (h->lo[2] - s->ghost)) * s->stride[2];
}

/* n host voxels from (i, j, k) along x into dst in the brick's type. */
static void host_row(const pvri_insitu *s, int i, int j, int k, int n, char *dst)
{
    const char *src = host_at(s, i, j, k);
    int m;
    if (s->htype == PVR_BLOCK_FLOAT64) {
        for (m = 0; m < n; m++) {
            double v;
            float f;
            memcpy(&v, src + (ptrdiff_t)m * s->stride[0], sizeof v);
            f = (float)v;
            memcpy(dst + (size_t)m * 4, &f, 4);
        }
    } else if (s->stride[0] == (ptrdiff_t)s->hes) {
        memcpy(dst, src, (size_t)n * s->hes);
    } else {
        for (m = 0; m < n; m++) memcpy(dst + (size_t)m * s->hes, src + (ptrdiff_t)m * s->stride[0], s->hes);
    }
}

static double brick_val(pvr_voxel_type t, const char *p)
{
    switch (t) {
    case PVR_UINT8: return (double)*(const unsigned char *)p;
    case PVR_INT16: { int16_t v; memcpy(&v, p, 2); return v; }
    case PVR_UINT16: { uint16_t v; memcpy(&v, p, 2); return v; }
    default: { float v; memcpy(&v, p, 4); return v; }
    }
}

/* min / max of the finite values of this rank's own voxels (as the brick
 * stores them); lo > hi when it has none. */
static void local_range(const pvri_insitu *s, double mm[2])
{
    const ins_box *h = &s->host[s->rank];
    size_t n = (size_t)(h->hi[0] - h->lo[0] + 1), m;
    char *row = s->row;
    int j, k;
    mm[0] = INFINITY;
    mm[1] = -INFINITY;
    for (k = h->lo[2]; k <= h->hi[2]; k++)
        for (j = h->lo[1]; j <= h->hi[1]; j++) {
            host_row(s, h->lo[0], j, k, (int)n, row);
            for (m = 0; m < n; m++) {
                double v = brick_val(s->btype, row + m * s->bes);
                if (!isfinite(v)) continue;
                if (v < mm[0]) mm[0] = v;
                if (v > mm[1]) mm[1] = v;
            }
        }
}

static pvr_status tfail(pvri_insitu *s, pvr_transport *t, pvr_status st, const char *what, pvr_err *err)
{
    return pvr_err_set(err, st, "%s: rank %d: %s", what, s->rank,
                       t && pvr_transport_errmsg(t)[0] ? pvr_transport_errmsg(t) : pvr_strerror(st));
}

static pvr_status reduce_range(pvri_insitu *s, pvr_transport *t, pvr_err *err)
{
    double mm[2], *all = NULL;
    size_t *lens = NULL;
    pvr_status st = PVR_OK;
    int r;
    if (s->fixed) return PVR_OK;
    local_range(s, mm);
    if (s->p > 1) {
        if (s->rank == 0 && !(lens = calloc((size_t)s->p, sizeof *lens)))
            return pvr_err_set(err, PVR_ENOMEM, "set_block: out of memory");
        st = pvr_gatherv(t, 0, mm, sizeof mm, s->rank == 0 ? (void **)&all : NULL, lens);
        if (!st && s->rank == 0)
            for (r = 0; r < s->p; r++) {
                if (lens[r] != sizeof mm) {
                    st = PVR_EPROTO;
                    break;
                }
                if (all[2 * r] < mm[0]) mm[0] = all[2 * r];
                if (all[2 * r + 1] > mm[1]) mm[1] = all[2 * r + 1];
            }
        free(all);
        free(lens);
        if (st) return tfail(s, t, st, "value range", err);
        if ((st = pvr_bcast(t, 0, mm, sizeof mm))) return tfail(s, t, st, "value range", err);
    }
    /* pvr_volume_range's rules, so a one-process render of the same grid
     * gets the same range */
    if (!(mm[0] <= mm[1])) mm[0] = mm[1] = 0;
    if (mm[1] <= mm[0]) mm[1] = mm[0] + (fabs(mm[0]) * 1e-6 > 1 ? fabs(mm[0]) * 1e-6 : 1);
    s->range[0] = mm[0];
    s->range[1] = mm[1];
    return PVR_OK;
}

/* The exchange plan: what each rank needs from each other one. */
static int need(const pvri_insitu *s, int r, int q, ins_box *b)
{
    ins_box st;
    int slo[3], shi[3];
    if (r == q) return 0;
    pvr_brick_stored_box(s->region[r].lo, s->region[r].hi, s->gdims, slo, shi);
    memcpy(st.lo, slo, sizeof slo);
    memcpy(st.hi, shi, sizeof shi);
    if (box_inside(&st, &s->avail[r])) return 0;
    *b = box_and(&st, &s->host[q]);
    return !box_empty(b) && !box_inside(b, &s->avail[r]);
}

static pvr_status plan(pvri_insitu *s, pvr_err *err)
{
    int q;
    ins_box b;
    s->in = calloc((size_t)s->p, sizeof *s->in);
    s->out = calloc((size_t)s->p, sizeof *s->out);
    s->row = malloc((size_t)(s->host[s->rank].hi[0] - s->host[s->rank].lo[0] + 1) * s->bes);
    if (!s->in || !s->out || !s->row) return pvr_err_set(err, PVR_ENOMEM, "set_block: out of memory");
    for (q = 0; q < s->p; q++) {
        if (need(s, s->rank, q, &b)) {
            ins_piece *pc = &s->in[s->nin++];
            pc->peer = q;
            pc->box = b;
            pc->bytes = box_voxels(&b) * s->bes;
            if (!(pc->buf = malloc(pc->bytes ? pc->bytes : 1)))
                return pvr_err_set(err, PVR_ENOMEM, "set_block: out of memory for ghosts");
        }
        if (need(s, q, s->rank, &b)) {
            ins_piece *pc = &s->out[s->nout++];
            pc->peer = q;
            pc->box = b;
            pc->bytes = box_voxels(&b) * s->bes;
        }
    }
    return PVR_OK;
}

static pvr_status exchange(pvri_insitu *s, pvr_transport *t, pvr_err *err)
{
    size_t maxout = 0;
    char *sbuf = NULL;
    int i, d;
    pvr_status st = PVR_OK;
    if (!s->nin && !s->nout) return PVR_OK;
    for (i = 0; i < s->nout; i++)
        if (s->out[i].bytes > maxout) maxout = s->out[i].bytes;
    if (maxout && !(sbuf = malloc(maxout))) return pvr_err_set(err, PVR_ENOMEM, "ghosts: out of memory");
    for (d = 1; d < s->p && !st; d++) {
        int dst = (s->rank + d) % s->p, src = (s->rank - d + s->p) % s->p;
        ins_piece *po = NULL, *pi = NULL;
        size_t len = 0;
        for (i = 0; i < s->nout; i++)
            if (s->out[i].peer == dst) po = &s->out[i];
        for (i = 0; i < s->nin; i++)
            if (s->in[i].peer == src) pi = &s->in[i];
        if (!po && !pi) continue;
        if (po) { /* pack from the host's voxels */
            const ins_box *b = &po->box;
            size_t row = (size_t)(b->hi[0] - b->lo[0] + 1) * s->bes, m = 0;
            int j, k;
            for (k = b->lo[2]; k <= b->hi[2]; k++)
                for (j = b->lo[1]; j <= b->hi[1]; j++, m += row)
                    host_row(s, b->lo[0], j, k, b->hi[0] - b->lo[0] + 1, sbuf + m);
        }
        st = pvr_sendrecv(t, po ? dst : -1, PVRI_TAG_INSITU_GHOST, sbuf, po ? po->bytes : 0, pi ? src : -1,
                          PVRI_TAG_INSITU_GHOST, pi ? pi->buf : NULL, pi ? pi->bytes : 0, &len);
        if (st) st = tfail(s, t, st, "ghosts", err);
        else if (pi && len != pi->bytes)
            st = pvr_err_set(err, PVR_EPROTO, "ghosts: rank %d sent %zu bytes, expected %zu", src, len, pi->bytes);
    }
    free(sbuf);
    return st;
}

/* The brick's rows: ghosts received first, then the host's voxels. */
static pvr_status fill_row(void *user, int j, int k, void *dst_)
{
    const pvri_insitu *s = user;
    char *dst = dst_;
    const ins_box *av = &s->avail[s->rank];
    int slo[3], shi[3], i;
    pvr_brick_stored_box(s->region[s->rank].lo, s->region[s->rank].hi, s->gdims, slo, shi);
    for (i = 0; i < s->nin; i++) {
        const ins_piece *pc = &s->in[i];
        const ins_box *b = &pc->box;
        int x0, x1;
        if (j < b->lo[1] || j > b->hi[1] || k < b->lo[2] || k > b->hi[2]) continue;
        x0 = b->lo[0] > slo[0] ? b->lo[0] : slo[0];
        x1 = b->hi[0] < shi[0] ? b->hi[0] : shi[0];
        if (x0 > x1) continue;
        memcpy(dst + (size_t)(x0 - slo[0]) * s->bes,
               (const char *)pc->buf +
                   (((size_t)(k - b->lo[2]) * (size_t)(b->hi[1] - b->lo[1] + 1) + (size_t)(j - b->lo[1])) *
                        (size_t)(b->hi[0] - b->lo[0] + 1) +
                    (size_t)(x0 - b->lo[0])) *
                       s->bes,
               (size_t)(x1 - x0 + 1) * s->bes);
    }
    if (j >= av->lo[1] && j <= av->hi[1] && k >= av->lo[2] && k <= av->hi[2]) {
        int x0 = av->lo[0] > slo[0] ? av->lo[0] : slo[0], x1 = av->hi[0] < shi[0] ? av->hi[0] : shi[0];
        if (x0 <= x1) host_row(s, x0, j, k, x1 - x0 + 1, dst + (size_t)(x0 - slo[0]) * s->bes);
    }
    return PVR_OK;
}

/* Exchange, range, brick: what set and update share. */
static pvr_status load(pvr_ctx *c, pvri_insitu *s, pvr_decomp *d, pvr_err *err)
{
    pvr_transport *t = pvri_ctx_transport(c);
    pvr_brick *b = NULL;
    pvr_status st;
    if ((st = exchange(s, t, err))) return st;
    if ((st = reduce_range(s, t, err))) return st;
    st = pvr_brick_create_from_rows(s->gdims, s->spacing, s->origin, s->range, s->region[s->rank].lo,
                                    s->region[s->rank].hi, s->btype, fill_row, s, &b, err);
    if (st) return st;
    pvri_ctx_install(c, s->gdims, s->spacing, s->origin, s->range, d, b);
    return PVR_OK;
}

static void set_strides(pvri_insitu *s, const pvr_block *b)
{
    int a;
    if (b->stride[0] || b->stride[1] || b->stride[2]) {
        for (a = 0; a < 3; a++) s->stride[a] = b->stride[a];
        return;
    }
    s->stride[0] = (ptrdiff_t)s->hes;
    s->stride[1] = s->stride[0] * (b->hi[0] - b->lo[0] + 1 + 2 * b->ghost);
    s->stride[2] = s->stride[1] * (b->hi[1] - b->lo[1] + 1 + 2 * b->ghost);
}

pvr_status pvr_ctx_set_block(pvr_ctx *c, const pvr_block *b, pvr_err *err)
{
    pvr_transport *t;
    pvri_insitu *s;
    double mine[INS_REC], *tab = NULL;
    pvr_decomp *d = NULL;
    pvr_status st;
    pvr_block none;
    if (!c) return pvr_err_set(err, PVR_EINVAL, "set_block: no context");
    t = pvri_ctx_transport(c);
    if (!b) { /* still take part, so the others fail with a message, not a timeout */
        pvr_block_init(&none);
        b = &none;
    }
    pack(b, mine);
    s = calloc(1, sizeof *s);
    if (!s) return pvr_err_set(err, PVR_ENOMEM, "set_block: out of memory");
    s->p = pvr_ctx_size(c);
    s->rank = pvr_ctx_rank(c);
    s->host = calloc((size_t)s->p, sizeof *s->host);
    s->region = calloc((size_t)s->p, sizeof *s->region);
    s->avail = calloc((size_t)s->p, sizeof *s->avail);
    tab = malloc((size_t)s->p * INS_REC * sizeof *tab);
    if (!s->host || !s->region || !s->avail || !tab) {
        st = pvr_err_set(err, PVR_ENOMEM, "set_block: out of memory");
        goto fail;
    }
    if (s->p == 1) {
        memcpy(tab, mine, sizeof mine);
    } else {
        size_t *lens = NULL;
        double *all = NULL;
        int r;
        if (s->rank == 0 && !(lens = calloc((size_t)s->p, sizeof *lens))) {
            st = pvr_err_set(err, PVR_ENOMEM, "set_block: out of memory");
            goto fail;
        }
        st = pvr_gatherv(t, 0, mine, sizeof mine, s->rank == 0 ? (void **)&all : NULL, lens);
        if (!st && s->rank == 0) {
            for (r = 0; r < s->p; r++)
                if (lens[r] != sizeof mine) st = PVR_EPROTO;
            if (!st) memcpy(tab, all, (size_t)s->p * sizeof mine);
        }
        free(all);
        free(lens);
        if (st) {
            st = tfail(s, t, st, "set_block: gathering the blocks", err);
            goto fail;
        }
        if ((st = pvr_bcast(t, 0, tab, (size_t)s->p * sizeof mine))) {
            st = tfail(s, t, st, "set_block: broadcasting the blocks", err);
            goto fail;
        }
    }
    if ((st = check_table(s, tab, err))) goto fail;
    s->order_fn = b->order;
    s->order_user = b->order_user;
    if ((st = s->order_fn ? order_tree(s, &d, err) : build_tree(s, &d, err))) goto fail;
    s->ghost = b->ghost;
    s->data = b->data;
    s->hes = host_size(s->htype);
    s->btype = s->htype == PVR_BLOCK_FLOAT64 ? PVR_FLOAT32 : (pvr_voxel_type)s->htype;
    s->bes = pvr_voxel_size(s->btype);
    set_strides(s, b);
    if ((st = plan(s, err))) goto fail;
    if ((st = load(c, s, d, err))) goto fail;
    d = NULL; /* the context's now */
    pvri_insitu_free(*pvri_ctx_insitu(c));
    *pvri_ctx_insitu(c) = s;
    free(tab);
    return PVR_OK;
fail:
    pvr_decomp_destroy(d);
    pvri_insitu_free(s);
    free(tab);
    return st;
}

pvr_status pvr_ctx_update_block(pvr_ctx *c, const void *data, const double range[2], pvr_err *err)
{
    pvri_insitu *s;
    double h[3] = {0, 0, 0};
    pvr_status st;
    if (!c) return pvr_err_set(err, PVR_EINVAL, "update_block: no context");
    s = *pvri_ctx_insitu(c);
    if (!s) return pvr_err_set(err, PVR_ESTATE, "update_block: call pvr_ctx_set_block first");
    if (s->rank == 0 && range) {
        h[0] = 1;
        h[1] = range[0];
        h[2] = range[1];
    }
    if (s->p > 1 && (st = pvr_bcast(pvri_ctx_transport(c), 0, h, sizeof h)))
        return tfail(s, pvri_ctx_transport(c), st, "update_block", err);
    if (h[0] == 1) {
        if (!isfinite(h[1]) || !isfinite(h[2]) || !(h[1] < h[2]))
            return pvr_err_set(err, PVR_EINVAL, "update_block: rank 0's range [%g, %g] is empty or not finite", h[1],
                               h[2]);
        s->fixed = 1;
        s->range[0] = h[1];
        s->range[1] = h[2];
    }
    if (data) s->data = data;
    return load(c, s, NULL, err);
}

void pvr_ctx_value_range(const pvr_ctx *c, double range[2])
{
    if (!range) return;
    if (!c) {
        range[0] = range[1] = 0;
        return;
    }
    pvri_ctx_range(c, range);
}
