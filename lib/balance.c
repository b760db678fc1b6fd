/*
 * balance.c - bricks re-balanced for a transfer function: the cost-
 * balanced k-d tree from the ranks' macrocell classifications, and the
 * voxels that change owner moved between the ranks (balance.h).
 *
 * Wire formats:
 *   gather to rank 0: 6 int32 (the brick's first macrocell and macrocell
 *     counts; counts of -1: this rank failed) then one byte per macrocell
 *     (1: non-empty), x fastest;
 *   broadcast from rank 0: one status byte (1: go on) then the volume's
 *     macrocell grid, one byte each;
 *   exchange: each box in storage format (the brick's voxel type, float32
 *     normalised), x fastest, on PVRI_TAG_BALANCE; the receiver knows its
 *     size from the two trees and checks it.
 */
#include <stdlib.h>
#include <string.h>
#include "balance.h"
#include "renderi.h"
#include "tags.h"

/* a & b (inclusive boxes) into out; 0 when empty */
static int box_and(const int alo[3], const int ahi[3], const int blo[3], const int bhi[3], int olo[3], int ohi[3])
{
    int a;
    for (a = 0; a < 3; a++) {
        olo[a] = alo[a] > blo[a] ? alo[a] : blo[a];
        ohi[a] = ahi[a] < bhi[a] ? ahi[a] : bhi[a];
        if (olo[a] > ohi[a]) return 0;
    }
    return 1;
}

static int box_in(const int lo[3], const int hi[3], const int blo[3], const int bhi[3])
{
    int a;
    for (a = 0; a < 3; a++)
        if (lo[a] < blo[a] || hi[a] > bhi[a]) return 0;
    return 1;
}

/* The voxels rank r's old brick is the source of: its owned box without
 * its upper planes (a neighbour's lower ones), except on the volume's
 * last plane, so the ranks' boxes tile the voxels once each. */
static void source_box(const pvr_decomp *d, int r, const int gdims[3], int lo[3], int hi[3])
{
    int a;
    pvr_decomp_brick(d, r, lo, hi);
    for (a = 0; a < 3; a++)
        if (hi[a] < gdims[a] - 1) hi[a]--;
}

static void stored_box_of(const pvr_decomp *d, int r, const int gdims[3], int slo[3], int shi[3])
{
    int lo[3], hi[3];
    pvr_decomp_brick(d, r, lo, hi);
    pvr_brick_stored_box(lo, hi, gdims, slo, shi);
}

/* The box rank src sends rank dst: dst's new stored box within src's
 * source box, unless dst's old brick holds all of it. 0: nothing. */
static int exchange_box(const pvr_decomp *od, const pvr_decomp *nd, const int gdims[3], int src, int dst, int lo[3],
                        int hi[3])
{
    int nslo[3], nshi[3], slo[3], shi[3], oslo[3], oshi[3];
    stored_box_of(nd, dst, gdims, nslo, nshi);
    source_box(od, src, gdims, slo, shi);
    if (!box_and(nslo, nshi, slo, shi, lo, hi)) return 0;
    stored_box_of(od, dst, gdims, oslo, oshi);
    return !box_in(lo, hi, oslo, oshi);
}

/* The volume's macrocell grid on every rank (malloc'd, 1 byte each). */
static pvr_status gather_grid(pvr_transport *t, int rank, int p, pvr_brick *b, const pvr_tf *tf,
                              const pvr_render_params *rp, unsigned char **grid_out, pvr_err *err)
{
    int mlo[3], mcd[3], md[3], a, r;
    size_t n, ng, *lens = NULL;
    unsigned char *mine, *all = NULL, *bc;
    pvr_status s, mys;
    pvr_err e2 = {{0}};
    *grid_out = NULL;
    pvr_brick_macrocell_grid(b, mlo, mcd);
    pvr_decomp_macrocells(b->gdims, md);
    n = (size_t)mcd[0] * (size_t)mcd[1] * (size_t)mcd[2];
    ng = (size_t)md[0] * (size_t)md[1] * (size_t)md[2];
    mine = malloc(6 * sizeof(int32_t) + n);
    bc = malloc(1 + ng);
    if (!mine || !bc) {
        free(mine);
        free(bc);
        return pvr_err_set(err, PVR_ENOMEM, "balance: out of memory");
    }
    mys = pvr_brick_nonempty_cells(b, tf, rp, mine + 6 * sizeof(int32_t), NULL, &e2);
    for (a = 0; a < 3; a++) {
        int32_t v0 = mlo[a], v1 = mys ? -1 : mcd[a];
        memcpy(mine + 4 * a, &v0, 4);
        memcpy(mine + 4 * (3 + a), &v1, 4);
    }
    if (rank == 0 && !(lens = calloc((size_t)p, sizeof *lens))) mys = PVR_ENOMEM;
    s = pvr_gatherv(t, 0, mine, 6 * sizeof(int32_t) + (mys ? 0 : n), rank == 0 ? (void **)&all : NULL, lens);
    free(mine);
    if (s) {
        free(bc);
        free(lens);
        return pvr_err_set(err, s, "balance: gathering the macrocells failed on rank %d: %s", rank,
                           pvr_transport_errmsg(t));
    }
    if (rank == 0) {
        size_t off = 0;
        int ok = !mys && all;
        memset(bc, 0, 1 + ng);
        for (r = 0; r < p && ok; r++) {
            int32_t h[6];
            size_t m, i, j, k;
            if (lens[r] < sizeof h) { ok = 0; break; }
            memcpy(h, all + off, sizeof h);
            for (a = 0; a < 3 && ok; a++)
                if (h[3 + a] < 1 || h[a] < 0 || h[a] + h[3 + a] > md[a]) ok = 0;
            if (!ok) break;
            m = (size_t)h[3] * (size_t)h[4] * (size_t)h[5];
            if (lens[r] != sizeof h + m) { ok = 0; break; }
            for (k = 0; k < (size_t)h[5]; k++)
                for (j = 0; j < (size_t)h[4]; j++)
                    for (i = 0; i < (size_t)h[3]; i++)
                        if (all[off + sizeof h + i + (size_t)h[3] * (j + (size_t)h[4] * k)])
                            bc[1 + ((size_t)h[0] + i) + (size_t)md[0] * (((size_t)h[1] + j) + (size_t)md[1] * ((size_t)h[2] + k))] = 1;
            off += lens[r];
        }
        bc[0] = (unsigned char)ok;
    }
    free(all);
    free(lens);
    s = pvr_bcast(t, 0, bc, 1 + ng);
    if (s) {
        free(bc);
        return pvr_err_set(err, s, "balance: broadcasting the macrocells failed on rank %d: %s", rank,
                           pvr_transport_errmsg(t));
    }
    if (bc[0] != 1) {
        free(bc);
        if (mys) return pvr_err_set(err, mys, "balance: %s", e2.msg);
        return pvr_err_set(err, PVR_ECANCELED, "balance: a rank could not classify its macrocells");
    }
    memmove(bc, bc + 1, ng);
    *grid_out = bc;
    return PVR_OK;
}

pvr_status pvri_rebalance(pvr_transport *t, int rank, int p, pvr_decomp **decomp, pvr_brick **brick,
                          const pvr_tf *tf, const pvr_render_params *rp, uint64_t *moved, int *changed,
                          pvr_err *err)
{
    pvr_brick *ob = *brick, *nb = NULL;
    pvr_decomp *od = *decomp, *nd = NULL;
    unsigned char *grid = NULL;
    uint32_t *cost;
    size_t ng, i;
    pvr_status s;
    int md[3], lo[3], hi[3], l2[3], h2[3], k;
    *moved = 0;
    *changed = 0;
    if (p < 2 || !ob || !od) return PVR_OK;
    if ((s = gather_grid(t, rank, p, ob, tf, rp, &grid, err))) return s;
    pvr_decomp_macrocells(ob->gdims, md);
    ng = (size_t)md[0] * (size_t)md[1] * (size_t)md[2];
    /* every rank builds the same tree from the same grid (no failure may
     * be rank-local past this point without the exchange timing out on
     * the others, so allocation failures end the job as any would) */
    cost = malloc((ng ? ng : 1) * sizeof *cost);
    if (!cost) {
        free(grid);
        return pvr_err_set(err, PVR_ENOMEM, "balance: out of memory");
    }
    for (i = 0; i < ng; i++) cost[i] = grid[i];
    free(grid);
    s = pvr_decomp_create_cost(ob->gdims, p, cost, &nd, err);
    free(cost);
    if (s) return s;
    if (pvr_decomp_same(od, nd)) {
        pvr_decomp_destroy(nd);
        return PVR_OK;
    }
    pvr_decomp_brick(nd, rank, lo, hi);
    if ((s = pvri_brick_new(ob, lo, hi, &nb, err))) {
        pvr_decomp_destroy(nd);
        return s;
    }
    if (box_and(nb->slo, nb->shi, ob->slo, ob->shi, l2, h2)) pvri_brick_copy_box(ob, nb, l2, h2);
    for (k = 1; k < p && !s; k++) {
        int to = (rank + k) % p, from = (rank - k + p) % p, slo[3], shi[3], rlo[3], rhi[3];
        int snd = exchange_box(od, nd, ob->gdims, rank, to, slo, shi);
        int rcv = exchange_box(od, nd, ob->gdims, from, rank, rlo, rhi);
        size_t sl = snd ? pvri_box_voxels(slo, shi) * ob->esize : 0, rl = rcv ? pvri_box_voxels(rlo, rhi) * ob->esize : 0;
        size_t got = 0;
        void *sb = snd ? malloc(sl) : NULL, *rb = rcv ? malloc(rl) : NULL;
        if (!snd && !rcv) continue;
        if ((snd && !sb) || (rcv && !rb)) {
            s = pvr_err_set(err, PVR_ENOMEM, "balance: out of memory for %zu + %zu bytes", sl, rl);
        } else {
            if (snd) pvri_brick_get_box(ob, slo, shi, sb);
            s = pvr_sendrecv(t, snd ? to : -1, PVRI_TAG_BALANCE, sb, sl, rcv ? from : -1, PVRI_TAG_BALANCE, rb, rl,
                             &got);
            if (s)
                pvr_err_set(err, s, "balance: moving voxels (rank %d to %d, %d to %d) failed: %s", rank, to, from,
                            rank, pvr_transport_errmsg(t));
            else if (rcv && got != rl)
                s = pvr_err_set(err, PVR_EPROTO, "balance: rank %d sent %zu bytes, expected %zu", from, got, rl);
            else if (rcv) {
                pvri_brick_put_box(nb, rlo, rhi, rb);
                *moved += pvri_box_voxels(rlo, rhi);
            }
        }
        free(sb);
        free(rb);
    }
    if (!s) s = pvri_brick_finish_stored(nb, err);
    if (s) {
        pvr_brick_destroy(nb);
        pvr_decomp_destroy(nd);
        return s;
    }
    pvr_brick_destroy(ob);
    pvr_decomp_destroy(od);
    *brick = nb;
    *decomp = nd;
    *changed = 1;
    return PVR_OK;
}
