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
 *
 * With an explicit visibility order and no k-d tree (pvri_composite_ordered,
 * the compositor-only API) the same scheme runs on order positions: the
 * tree is the same balanced split of the positions 0 .. p-1 (ceil / floor
 * halves), position q is played by rank order[q], and every low child is
 * in front. Consecutive positions are adjacent in the visibility order, so
 * every blend is still between neighbours in that order ("over" is
 * associative), whatever the order is.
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

static void bswap_collect(const pvr_decomp *d, int node, int D, bswap_tree *bt, int *k)
{
    pvr_decomp_node nd;
    pvr_decomp_node_get(d, node, &nd);
    if (nd.depth == D) {
        bt->leaf[(*k)++] = node;
        return;
    }
    bswap_collect(d, nd.lo_child, D, bt, k);
    bswap_collect(d, nd.hi_child, D, bt, k);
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
    return k == bt->np2 ? PVR_OK : PVR_ESTATE;
}

/* The position tree's depth-D nodes, in order: leaf e holds positions
 * q0[e] .. q0[e] + n[e] - 1. */
static void bswap_positions(int q, int n, int depth, int D, int *q0, int *nn, int *k)
{
    if (depth == D) {
        q0[*k] = q;
        nn[(*k)++] = n;
        return;
    }
    bswap_positions(q, (n + 1) / 2, depth + 1, D, q0, nn, k);
    bswap_positions(q + (n + 1) / 2, n / 2, depth + 1, D, q0, nn, k);
}

static void bswap_halves(pvr_rect region, int iam_low, pvr_rect *keep, pvr_rect *give)
{
    *keep = *give = region;
    if (region.x1 - region.x0 >= region.y1 - region.y0) {
        int mid = region.x0 + (region.x1 - region.x0) / 2;
        if (iam_low) { keep->x1 = mid; give->x0 = mid; } else { keep->x0 = mid; give->x1 = mid; }
    } else {
        int mid = region.y0 + (region.y1 - region.y0) / 2;
        if (iam_low) { keep->y1 = mid; give->y0 = mid; } else { keep->y0 = mid; give->y1 = mid; }
    }
}

/* binary-swap over order positions (no k-d tree). */
static pvr_status bswap_ordered(pvri_comp *c, pvr_rect *piece)
{
    pvr_image *img = c->img;
    pvr_rect region = {0, 0, img->width, img->height}, none = {0, 0, 0, 0};
    pvri_dst d;
    pvr_status s = PVR_OK;
    int D = 0, np2, *q0, *nn, k = 0, e, pos = c->pos[c->rank], st;
    while ((2 << D) <= c->p) D++;
    np2 = 1 << D;
    q0 = malloc(2 * (size_t)np2 * sizeof *q0);
    if (!q0) return pvr_err_set(c->err, PVR_ENOMEM, "binary-swap: out of memory");
    nn = q0 + np2;
    bswap_positions(0, c->p, 0, D, q0, nn, &k);
    for (e = 0; e < np2 - 1 && !(pos >= q0[e] && pos < q0[e] + nn[e]); e++) continue;
    pvri_dst_of_image(img, &d);
    if (nn[e] == 2) { /* fold: the one behind into the one in front */
        if (pos == q0[e] + 1) {
            s = pvri_comp_exchange(c, c->order[q0[e]], img->active, -1, none, PVRI_TAG_FOLD, NULL, 0);
            goto out;
        }
        s = pvri_comp_exchange(c, -1, none, c->order[q0[e] + 1], region, PVRI_TAG_FOLD, &d, 0);
        if (s) goto out;
    }
    for (st = 0; st < D; st++) {
        int iam_low = !((e >> st) & 1), partner = c->order[q0[e ^ (1 << st)]];
        pvr_rect keep, give, send_r;
        bswap_halves(region, iam_low, &keep, &give);
        send_r = pvr_rect_intersect(img->active, give);
        img->active = pvr_rect_intersect(img->active, keep);
        /* the low half (lower positions) is in front */
        s = pvri_comp_exchange(c, partner, send_r, partner, keep, PVRI_TAG_BSWAP(st), &d, !iam_low);
        if (s) goto out;
        region = keep;
    }
    *piece = pvr_rect_intersect(img->active, region);
out:
    free(q0);
    return s;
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

    if (!job->decomp) return bswap_ordered(c, piece);
    pvri_dst_of_image(img, &d);
    if ((s = bswap_tree_build(job->decomp, c->p, &bt))) {
        s = pvr_err_set(c->err, s, "binary-swap: cannot build the swap tree");
        goto out;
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
