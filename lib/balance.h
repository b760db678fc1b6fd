/*
 * balance.h - re-balancing the bricks for a transfer function (not
 * installed; lib/balance.c, called by lib/frame.c).
 */
#ifndef PVRI_BALANCE_H
#define PVRI_BALANCE_H

#include <stdint.h>
#include "pvr/decomp.h"
#include "pvr/render.h"
#include "pvr/transport.h"

/*
 * Collective over the p ranks of t (every rank calls it with the same tf
 * and rp). Each rank classifies its brick's macrocells for tf
 * (pvr_brick_nonempty_cells); rank 0 gathers them into the volume's grid
 * (a macrocell is non-empty when any brick holding a part of it finds it
 * so), weighs them and broadcasts the costs; every rank builds the
 * cost-balanced tree (pvr_decomp_create_cost) and, when it
 * differs from *decomp, the ranks move voxels: each rank's new stored box
 * (owned box plus ghosts) is filled from its own old brick where that
 * holds it, and the rest from the old owners, one box per pair of ranks
 * that need one, in p - 1 rounds of a ring shift (pvr_sendrecv). Then
 * *decomp and *brick are replaced (the old ones destroyed). *moved: the
 * voxels this rank received from others (0 when nothing changed);
 * *changed: 1 when the tree changed. Weights (rank 0, kept in *wgrid
 * between calls, one float per macrocell of the volume): times NULL, a
 * non-empty macrocell weighs 1; else times[r] is rank r's measured render
 * time on the current bricks (same TF), and each macrocell's weight is
 * scaled by its brick's time per weight, relative to the volume's. On error the old tree and brick stay
 * (the context should then be destroyed, as after any frame error).
 */
pvr_status pvri_rebalance(pvr_transport *t, int rank, int p, pvr_decomp **decomp, pvr_brick **brick,
                          const pvr_tf *tf, const pvr_render_params *rp, const double *times, float **wgrid,
                          uint64_t *moved, int *changed, pvr_err *err);

#endif
