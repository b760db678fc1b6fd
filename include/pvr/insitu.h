/*
 * pvr/insitu.h - the in-situ path: render the host's own blocks.
 *
 * A host application (a simulation) whose ranks each hold one block of a
 * global grid gives a context that block instead of a whole volume on
 * rank 0 (pvr_ctx_distribute). pvr takes the host's layout as it is:
 *
 *   - any layout of non-overlapping boxes that tiles the grid and that
 *     axis-aligned planes separate recursively: slabs, pencils, a x b x c
 *     blocks of uneven sizes, k-d layouts, with any rank numbering (any
 *     tiling at all with an order callback of the host's, pvr_block.order). pvr
 *     builds a k-d tree over the blocks (split on the planes between them)
 *     and orders them front to back for every view from it. Layouts no
 *     plane separates (a pinwheel), overlapping blocks and holes are
 *     refused with a message naming the ranks;
 *   - ownership stated as points or cells, so both conventions are
 *     seam-free (see pvr_ownership);
 *   - voxels in the host's memory, through a pointer and strides, in the
 *     host's type (uint8, int16, uint16, float32 kept as they are; float64
 *     converted to float32);
 *   - any ghost width, 0 included: pvr needs 2 voxels around the region a
 *     brick owns (3 above it with cell ownership) and fetches what the host
 *     does not hold from the ranks that own it, over the context's
 *     transport;
 *   - the value range fixed by the caller, or reduced by pvr over all
 *     ranks (min and max of the finite values) at every set and update.
 *
 * Then pvr_ctx_frame renders exactly as after pvr_ctx_distribute: at any p
 * and for any layout the image equals the one-process image of the same
 * grid up to float rounding (1e-5 with early termination off).
 *
 * Every rank's brick is a copy of its block (plus ghosts) in pvr's layout;
 * pvr_ctx_update_block re-reads it for the next time step (and exchanges
 * the ghosts again) without re-checking or re-ordering the layout.
 *
 * Collective: every rank of the context's transport calls each function.
 * A bad block on any rank fails the call on every rank with the same
 * message (after the gather of the descriptors); see each function.
 */
#ifndef PVR_INSITU_H
#define PVR_INSITU_H

#include <stddef.h>
#include "status.h"
#include "frame.h"

#ifdef __cplusplus
extern "C" {
#endif

/*
 * How a block's box [lo, hi] (inclusive global voxel indices) relates to
 * its neighbours'.
 *   PVR_OWN_POINTS: neighbours share their boundary voxel plane (one block's
 *     hi is the next one's lo), pvr's own convention: the block owns the
 *     cells between its voxels, [lo, hi] (hi > lo on every axis).
 *   PVR_OWN_CELLS: neighbours are disjoint (one block's hi + 1 is the next
 *     one's lo), the convention of most simulation codes: each voxel
 *     belongs to one block; the block owns the cells from lo up to the next
 *     block's first voxel, [lo, hi + 1] (clamped to the grid's last plane),
 *     so the voxel plane hi + 1 is a ghost pvr fetches when the host does
 *     not hold it.
 */
typedef enum pvr_ownership { PVR_OWN_POINTS = 0, PVR_OWN_CELLS = 1 } pvr_ownership;

/*
 * A host's own visibility order: fills order with the p ranks front to back
 * for cam (its eye, forward direction, ortho flag; world units as the
 * block's spacing and origin give them). It must be deterministic and give
 * the same order on every rank. With it pvr uses this order for every
 * frame instead of its k-d tree, so any non-overlapping tiling is accepted
 * (no plane test); a result that is not a permutation of 0 .. p-1 fails
 * the frame on every rank with PVR_EINVAL.
 */
typedef void (*pvr_block_order_fn)(void *user, const pvr_camera *cam, int *order);

/* Host voxel types: pvr_voxel_type's values, plus float64. */
#define PVR_BLOCK_FLOAT64 16

typedef struct pvr_block {
    int gdims[3];          /* the whole grid, voxels per axis (>= 2), the same on every rank */
    double spacing[3];     /* world units per voxel step (> 0), the same on every rank */
    double origin[3];      /* world position of voxel (0,0,0), the same on every rank */
    int lo[3], hi[3];      /* this rank's box, inclusive global voxel indices */
    pvr_ownership own;     /* the same on every rank */
    int type;              /* a pvr_voxel_type (PVR_UINT8, PVR_INT16, PVR_UINT16,
                              PVR_FLOAT32) or PVR_BLOCK_FLOAT64 */
    int ghost;             /* ghost voxels the host array holds on every side of the box
                              (>= 0); only those inside the grid are ever read */
    const void *data;      /* the host array: the address of the voxel at global index
                              (lo[0] - ghost, lo[1] - ghost, lo[2] - ghost), whether or
                              not that voxel lies in the grid */
    ptrdiff_t stride[3];   /* BYTES between neighbouring voxels along x, y, z (any
                              order, any sign). All 0: a dense array of the box plus
                              ghosts, x fastest: (hi - lo + 1 + 2 ghost) voxels per axis */
    int fixed_range;       /* 1: range is the TF's value range (rank 0's is used; every
                              rank should pass the same); 0: pvr reduces min/max of the
                              blocks' finite values over every rank */
    double range[2];       /* with fixed_range: lo < hi, finite */
    pvr_block_order_fn order; /* NULL (pvr orders the blocks) or the host's order; every
                                 rank must pass one or none */
    void *order_user;      /* passed to order */
} pvr_block;

/* Fills the defaults: spacing 1, origin 0, points, float32, ghost 0,
 * dense strides, range reduced. */
void pvr_block_init(pvr_block *b);

/*
 * Collective. Gathers every rank's descriptor, checks it (the grid,
 * spacing, origin, ownership and range mode agree; every box lies in the
 * grid and owns at least one cell per axis; no two boxes overlap; the boxes
 * cover the grid; planes separate them into a k-d tree), builds the
 * visibility order, exchanges the ghosts the hosts do not hold and makes
 * this rank's brick. Any failure is PVR_EINVAL on every rank with a
 * message naming the rank(s) and the problem (an out-of-memory or a
 * transport failure: that status, on the rank that saw it and, at worst by
 * timeout, on the others). The host's data is read during the call only.
 */
pvr_status pvr_ctx_set_block(pvr_ctx *c, const pvr_block *b, pvr_err *err);

/*
 * Collective. The next time step: data (NULL: the pointer given before,
 * whose voxels changed in place) is read again with the block's geometry,
 * strides and type, ghosts are exchanged again, and the value range is
 * reduced again unless fixed; range (rank 0's; NULL: keep the mode of
 * pvr_ctx_set_block) fixes it from now on. The layout, its k-d tree and the
 * exchange plan are kept. PVR_ESTATE before pvr_ctx_set_block.
 */
pvr_status pvr_ctx_update_block(pvr_ctx *c, const void *data, const double range[2], pvr_err *err);

/* The value range in use (after set/update), the same on every rank. */
void pvr_ctx_value_range(const pvr_ctx *c, double range[2]);

#ifdef __cplusplus
}
#endif
#endif
