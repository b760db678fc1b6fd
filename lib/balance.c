/*
 * balance.c - bricks re-balanced for a transfer function: the cost-
 * balanced k-d tree from the ranks' macrocell classifications, and the
 * voxels that change owner moved between the ranks (balance.h).
 *
 * Wire formats:
 *   gather to rank 0: 6 int32 (the brick's first macrocell and macrocell
 *     counts; counts of -1: this rank failed) then one byte per macrocell
 *     (1: non-empty), x fastest;
 *   broadcast from rank 0: a uint32 status (1: go on) then the volume's
 *     macrocell costs, one uint32 each (0: empty);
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

/* Rank 0: the weights of the volume's macrocells. Without times, a
 * non-empty macrocell weighs 1. With the ranks' measured times of the
 * current bricks (the same TF), each weight is scaled by its brick's time
 * over the brick's weight (relative to the whole volume's), so the next
 * split sees what each region cost; a macrocell belongs to the brick
 * holding its middle cell. */
static void weigh(const unsigned char *ne, const int md[3], const int gdims[3], const pvr_decomp *od, int p,
                  const double *times, int have_w, float *w)
{
    size_t ng = (size_t)md[0] * (size_t)md[1] * (size_t)md[2], m;
    double *W, T = 0, WT = 0;
    int r, a, i, j, k;
    if (!times || !have_w || !(W = calloc((size_t)p, sizeof *W))) {
        for (m = 0; m < ng; m++) w[m] = ne[m];
        return;
    }
    for (r = 0; r < p; r++) { /* W_r: the weight of brick r's cells */
        int lo[3], hi[3], m0[3], m1[3];
        pvr_decomp_brick(od, r, lo, hi);
        for (a = 0; a < 3; a++) {
            m0[a] = lo[a] / PVR_DECOMP_MC;
            m1[a] = (hi[a] - 1) / PVR_DECOMP_MC;
        }
        for (k = m0[2]; k <= m1[2]; k++)
            for (j = m0[1]; j <= m1[1]; j++)
                for (i = m0[0]; i <= m1[0]; i++) {
                    const int mm[3] = {i, j, k};
                    double cells = 1;
                    for (a = 0; a < 3; a++) {
                        int c0 = mm[a] * PVR_DECOMP_MC > lo[a] ? mm[a] * PVR_DECOMP_MC : lo[a];
                        int c1 = (mm[a] + 1) * PVR_DECOMP_MC < hi[a] ? (mm[a] + 1) * PVR_DECOMP_MC : hi[a];
                        cells *= c1 - c0;
                    }
                    W[r] += cells * w[(size_t)i + (size_t)md[0] * ((size_t)j + (size_t)md[1] * (size_t)k)];
                }
        T += times[r] > 0 ? times[r] : 0;
        WT += W[r];
    }
    for (k = 0; k < md[2]; k++)
        for (j = 0; j < md[1]; j++)
            for (i = 0; i < md[0]; i++) {
                const int mm[3] = {i, j, k};
                int c[3];
                m = (size_t)i + (size_t)md[0] * ((size_t)j + (size_t)md[1] * (size_t)k);
                if (!ne[m]) {
                    w[m] = 0;
                    continue;
                }
                for (a = 0; a < 3; a++) {
                    c[a] = mm[a] * PVR_DECOMP_MC + PVR_DECOMP_MC / 2;
                    if (c[a] > gdims[a] - 2) c[a] = gdims[a] - 2;
                }
                for (r = 0; r < p; r++) {
                    int lo[3], hi[3];
                    pvr_decomp_brick(od, r, lo, hi);
                    if (c[0] >= lo[0] && c[0] < hi[0] && c[1] >= lo[1] && c[1] < hi[1] && c[2] >= lo[2] && c[2] < hi[2])
                        break;
                }
                if (w[m] <= 0) w[m] = 1; /* newly non-empty */
                if (r < p && W[r] > 0 && T > 0 && times[r] > 0) w[m] = (float)(w[m] * (times[r] / W[r]) / (T / WT));
            }
    free(W);
}

/* The volume's macrocell costs on every rank (malloc'd). */
static pvr_status gather_grid(pvr_transport *t, int rank, int p, pvr_brick *b, const pvr_decomp *od,
                              const pvr_tf *tf, const pvr_render_params *rp, const double *times, float **wgrid,
                              uint32_t **cost_out, pvr_err *err)
{
    int mlo[3], mcd[3], md[3], a, r;
    size_t n, ng, *lens = NULL, m;
    unsigned char *mine, *all = NULL, *ne = NULL;
    uint32_t *bc;
    pvr_status s, mys;
    pvr_err e2 = {{0}};
    *cost_out = NULL;
    pvr_brick_macrocell_grid(b, mlo, mcd);
    pvr_decomp_macrocells(b->gdims, md);
    n = (size_t)mcd[0] * (size_t)mcd[1] * (size_t)mcd[2];
    ng = (size_t)md[0] * (size_t)md[1] * (size_t)md[2];
    mine = malloc(6 * sizeof(int32_t) + n);
    bc = malloc((1 + ng) * sizeof *bc);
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
    if (rank == 0 && (!(lens = calloc((size_t)p, sizeof *lens)) || !(ne = calloc(ng ? ng : 1, 1)))) mys = PVR_ENOMEM;
    if (rank == 0 && !mys && !*wgrid && !(*wgrid = calloc(ng ? ng : 1, sizeof **wgrid))) mys = PVR_ENOMEM;
    s = pvr_gatherv(t, 0, mine, 6 * sizeof(int32_t) + (mys ? 0 : n), rank == 0 ? (void **)&all : NULL, lens);
    free(mine);
    if (s) {
        free(bc);
        free(lens);
        free(ne);
        return pvr_err_set(err, s, "balance: gathering the macrocells failed on rank %d: %s", rank,
                           pvr_transport_errmsg(t));
    }
    if (rank == 0) {
        size_t off = 0;
        int ok = !mys && all;
        float wmax = 0;
        memset(bc, 0, (1 + ng) * sizeof *bc);
        for (r = 0; r < p && ok; r++) {
            int32_t h[6];
            size_t i, j, k;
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
                            ne[((size_t)h[0] + i) + (size_t)md[0] * (((size_t)h[1] + j) + (size_t)md[1] * ((size_t)h[2] + k))] = 1;
            off += lens[r];
        }
        if (ok) {
            /* weights, then costs in 1 .. 2^20 for the non-empty */
            weigh(ne, md, b->gdims, od, p, times, times != NULL, *wgrid);
            for (m = 0; m < ng; m++)
                if ((*wgrid)[m] > wmax) wmax = (*wgrid)[m];
            for (m = 0; m < ng; m++)
                bc[1 + m] = !ne[m] ? 0 : 1 + (uint32_t)((double)(*wgrid)[m] / (wmax > 0 ? wmax : 1) * 1048575.0);
        }
        bc[0] = (uint32_t)ok;
    }
    free(all);
    free(lens);
    free(ne);
    s = pvr_bcast(t, 0, bc, (1 + ng) * sizeof *bc);
    if (s) {
        free(bc);
        return pvr_err_set(err, s, "balance: broadcasting the macrocells failed on rank %d: %s", rank,
                           pvr_transport_errmsg(t));
    }
    if (bc[0] != 1) {
        free(bc);
        if (mys) return pvr_err_set(err, mys, "balance: %s", e2.msg[0] ? e2.msg : pvr_strerror(mys));
        return pvr_err_set(err, PVR_ECANCELED, "balance: a rank could not classify its macrocells");
    }
    memmove(bc, bc + 1, ng * sizeof *bc);
    *cost_out = bc;
    return PVR_OK;
}

pvr_status pvri_rebalance(pvr_transport *t, int rank, int p, pvr_decomp **decomp, pvr_brick **brick,
                          const pvr_tf *tf, const pvr_render_params *rp, const double *times, float **wgrid,
                          uint64_t *moved, int *changed, pvr_err *err)
{
    pvr_brick *ob = *brick, *nb = NULL;
    pvr_decomp *od = *decomp, *nd = NULL;
    uint32_t *cost = NULL;
    pvr_status s;
    int lo[3], hi[3], l2[3], h2[3], k;
    *moved = 0;
    *changed = 0;
    if (p < 2 || !ob || !od) return PVR_OK;
    /* every rank builds the same tree from the same costs */
    if ((s = gather_grid(t, rank, p, ob, od, tf, rp, times, wgrid, &cost, err))) return s;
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
