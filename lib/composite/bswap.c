/*
 * bswap.c - binary-swap compositing (Ma et al.; the paper's Figure 2).
 *
 * The k-d tree (decomp.c) is a balanced binary tree of depth
 * D = floor(log2 p) whose depth-D nodes hold one rank or two sibling
 * ranks. Scheme for any p:
 *   1. Fold: in a depth-D node with two ranks, the second sends its active
 *      pixels to the first, which blends them in the node's visibility
 *      order. Siblings' bricks are adjacent in every view, so this is legal.
 *      The p - 2^D folded ranks hold nothing afterwards.
 *   2. Swap: the 2^D remaining ranks, indexed e = 0 .. 2^D - 1 in leaf
 *      order, run D stages. In stage s the partners are e and e ^ (1 << s),
 *      the two halves of their depth D-1-s ancestor; bit s of e says which
 *      half (low or high child) a rank is in. Both split their current
 *      region across its longer side, the low one keeps the first half,
 *      they swap the other halves (only the pixels inside the senders'
 *      active rectangles) and blend front over back, the front side being
 *      the ancestor's child nearer the eye.
 * After stage D - 1 every remaining rank owns 1/2^D of the image.
 * A tree of another shape or rank numbering (a host's layout, see
 * pvr/insitu.h), or no tree at all (an explicit order: pvri_composite_ordered,
 * pvr/compositor.h), runs the same scheme over the frame's visibility order
 * (bswap_by_order below).
 * Every exchanged piece travels sparse when that is smaller (empty pixels
 * neither sent nor blended; see composite.h) unless the job says
 * PVR_COMPOSITE_DENSE, streamed in chunks that are blended as they arrive.
 */
#include <stdlib.h>
#include <string.h>
#include "composite.h"

typedef struct bswap_tree {
    int D, np2;
    int *leaf;   /* depth-D nodes in leaf order (np2 entries) */
    int *parent; /* per node */
} bswap_tree;

/* *k < 0 afterwards when the tree is not of that shape (a leaf above
 * depth D, more than np2 depth-D nodes). */
static void bswap_collect(const pvr_decomp *d, int node, int D, bswap_tree *bt, int *k)
{
    pvr_decomp_node nd;
    if (*k < 0) return;
    pvr_decomp_node_get(d, node, &nd);
    if (nd.depth == D) {
        if (*k >= bt->np2) {
            *k = -1;
            return;
        }
        bt->leaf[(*k)++] = node;
        return;
    }
    if (nd.lo_child < 0 || nd.hi_child < 0) {
        *k = -1;
        return;
    }
    bswap_collect(d, nd.lo_child, D, bt, k);
    bswap_collect(d, nd.hi_child, D, bt, k);
}

/* 1 when the depth-D nodes hold ranks 0 .. p-1 in leaf order, one rank
 * each (a leaf) or two sibling leaves r0, r0 + 1: what the tree-based
 * scheme below assumes. pvr_decomp_create's trees are; a host's layout
 * (pvr_ctx_set_block: any rank numbering, unbalanced trees) may not be. */
static int bswap_tree_fits(const pvr_decomp *d, const bswap_tree *bt, int p)
{
    int e, next = 0;
    for (e = 0; e < bt->np2; e++) {
        pvr_decomp_node nd, a, b;
        pvr_decomp_node_get(d, bt->leaf[e], &nd);
        if (nd.r0 != next || nd.n < 1 || nd.n > 2) return 0;
        if (nd.n == 1 && nd.lo_child >= 0) return 0;
        if (nd.n == 2) {
            if (nd.lo_child < 0 || nd.hi_child < 0) return 0;
            pvr_decomp_node_get(d, nd.lo_child, &a);
            pvr_decomp_node_get(d, nd.hi_child, &b);
            if (a.lo_child >= 0 || b.lo_child >= 0 || a.r0 != nd.r0 || b.r0 != nd.r0 + 1 || a.n != 1 || b.n != 1)
                return 0;
        }
        next += nd.n;
    }
    return next == p;
}

static pvr_status bswap_tree_build(const pvr_decomp *d, int p, bswap_tree *bt)
{
    int nn = pvr_decomp_nodes(d), i, k = 0;
    bt->D = 0;
    while ((2 << bt->D) <= p) bt->D++;
    bt->np2 = 1 << bt->D;
    bt->leaf = malloc((size_t)bt->np2 * sizeof(int));
    bt->parent = malloc((size_t)nn * sizeof(int));
    if (!bt->leaf || !bt->parent) return PVR_ENOMEM;
    bt->parent[0] = -1;
    for (i = 0; i < nn; i++) {
        pvr_decomp_node nd;
        pvr_decomp_node_get(d, i, &nd);
        if (nd.lo_child >= 0) {
            bt->parent[nd.lo_child] = i;
            bt->parent[nd.hi_child] = i;
        }
    }
    bswap_collect(d, 0, bt->D, bt, &k);
    return k == bt->np2 && bswap_tree_fits(d, bt, p) ? PVR_OK : PVR_ESTATE;
}

/*
 * The same scheme over the frame's visibility order instead of the tree,
 * for trees of any shape and rank numbering: pairs of neighbours in the
 * order fold (positions 2i + 1 into 2i, for the first p - 2^D pairs), the
 * 2^D remaining ranks are indexed e in order, and stage s pairs e with
 * e ^ (1 << s). Every group a stage combines is a run of consecutive
 * positions, so blending the lower e in front is exact for any layout;
 * partners change with the view.
 */
static pvr_status bswap_by_order(pvri_comp *c, pvr_rect *piece)
{
    pvr_image *img = c->img;
    pvr_rect region = {0, 0, img->width, img->height}, none = {0, 0, 0, 0};
    pvri_dst d;
    pvr_status s = PVR_OK;
    int D = 0, np2, extra, pos = c->pos[c->rank], e, st;
    while ((2 << D) <= c->p) D++;
    np2 = 1 << D;
    extra = c->p - np2;
    pvri_dst_of_image(img, &d);
    if (pos < 2 * extra) {
        if (pos & 1) return pvri_comp_exchange(c, c->order[pos - 1], img->active, -1, none, PVRI_TAG_FOLD, NULL, 0);
        s = pvri_comp_exchange(c, -1, none, c->order[pos + 1], region, PVRI_TAG_FOLD, &d, 0); /* behind us */
        if (s) return s;
        e = pos / 2;
    } else {
        e = pos - extra;
    }
    for (st = 0; st < D; st++) {
        int iam_low = !((e >> st) & 1), pe = e ^ (1 << st);
        int partner = pe < extra ? c->order[2 * pe] : c->order[pe + extra];
        pvr_rect keep = region, give = region, send_r;
        if (region.x1 - region.x0 >= region.y1 - region.y0) {
            int mid = region.x0 + (region.x1 - region.x0) / 2;
            if (iam_low) { keep.x1 = mid; give.x0 = mid; } else { keep.x0 = mid; give.x1 = mid; }
        } else {
            int mid = region.y0 + (region.y1 - region.y0) / 2;
            if (iam_low) { keep.y1 = mid; give.y0 = mid; } else { keep.y0 = mid; give.y1 = mid; }
        }
        send_r = pvr_rect_intersect(img->active, give);
        img->active = pvr_rect_intersect(img->active, keep);
        /* the low half comes first in the order: in front */
        s = pvri_comp_exchange(c, partner, send_r, partner, keep, PVRI_TAG_BSWAP(st), &d, !iam_low);
        if (s) return s;
        region = keep;
    }
    *piece = pvr_rect_intersect(img->active, region);
    return PVR_OK;
}

static pvr_status bswap_composite(pvri_comp *c, pvr_rect *piece)
{
    const pvr_composite_job *job = c->job;
    pvr_image *img = c->img;
    pvr_rect region = {0, 0, img->width, img->height}, none = {0, 0, 0, 0};
    bswap_tree bt = {0, 0, NULL, NULL};
    pvr_decomp_node nd;
    pvri_dst d;
    pvr_status s;
    int e, node = -1, st;

    if (!job->decomp) return bswap_by_order(c, piece); /* an explicit order (pvri_composite_ordered) */
    pvri_dst_of_image(img, &d);
    if ((s = bswap_tree_build(job->decomp, c->p, &bt))) {
        free(bt.leaf);
        free(bt.parent);
        if (s == PVR_ESTATE) return bswap_by_order(c, piece); /* not the shape above */
        return pvr_err_set(c->err, s, "binary-swap: cannot build the swap tree");
    }
    for (e = 0; e < bt.np2; e++) { /* my depth-D node */
        pvr_decomp_node_get(job->decomp, bt.leaf[e], &nd);
        if (c->rank >= nd.r0 && c->rank < nd.r0 + nd.n) {
            node = bt.leaf[e];
            break;
        }
    }
    if (node < 0) {
        s = pvr_err_set(c->err, PVR_ESTATE, "binary-swap: rank %d is in no leaf", c->rank);
        goto out;
    }
    /* 1. fold */
    if (nd.n == 2) {
        int low_first = pvr_decomp_low_first(job->decomp, node, job->cam, job->spacing, job->origin);
        if (c->rank == nd.r0 + 1) {
            s = pvri_comp_exchange(c, nd.r0, img->active, -1, none, PVRI_TAG_FOLD, NULL, 0);
            goto out; /* folded away: no piece */
        }
        /* the sender is the high child: in front unless the low side is */
        s = pvri_comp_exchange(c, -1, none, nd.r0 + 1, region, PVRI_TAG_FOLD, &d, !low_first);
        if (s) goto out;
    }
    /* 2. swap */
    for (st = 0; st < bt.D; st++) {
        int anc = bt.leaf[e], k, iam_low = !((e >> st) & 1), pe = e ^ (1 << st), partner, low_first, front;
        pvr_rect keep = region, give = region, send_r;
        for (k = 0; k <= st; k++) anc = bt.parent[anc];
        low_first = pvr_decomp_low_first(job->decomp, anc, job->cam, job->spacing, job->origin);
        pvr_decomp_node_get(job->decomp, bt.leaf[pe], &nd);
        partner = nd.r0;
        if (region.x1 - region.x0 >= region.y1 - region.y0) {
            int mid = region.x0 + (region.x1 - region.x0) / 2;
            if (iam_low) { keep.x1 = mid; give.x0 = mid; } else { keep.x0 = mid; give.x1 = mid; }
        } else {
            int mid = region.y0 + (region.y1 - region.y0) / 2;
            if (iam_low) { keep.y1 = mid; give.y0 = mid; } else { keep.y0 = mid; give.y1 = mid; }
        }
        /* the half I give is sent from where it is; the half I keep is what
         * I hold from now on, and the received half blends into it */
        send_r = pvr_rect_intersect(img->active, give);
        img->active = pvr_rect_intersect(img->active, keep);
        front = low_first ? !iam_low : iam_low; /* is the received half in front? */
        s = pvri_comp_exchange(c, partner, send_r, partner, keep, PVRI_TAG_BSWAP(st), &d, front);
        if (s) goto out;
        region = keep;
    }
    *piece = pvr_rect_intersect(img->active, region);
out:
    free(bt.leaf);
    free(bt.parent);
    return s;
}

const pvri_compositor_ops pvri_bswap_ops = {.name = "binary-swap", .needs_caps = PVR_CAP_TWO_SIDED,
                                            .composite = bswap_composite};
