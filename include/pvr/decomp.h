/*
 * pvr/decomp.h - k-d decomposition of a volume over p ranks, and the
 * visibility order of its bricks.
 *
 * The tree: a node holding n ranks splits its box across one axis (the
 * longest, in voxels) into a low child with ceil(n/2) ranks and a high child
 * with floor(n/2), at the voxel plane that divides the cells in the same
 * proportion. Ranks are numbered in leaf order (low to high). For p a power
 * of two this is the paper's alternating block subdivision; for any other p
 * the tree is a balanced binary tree of depth floor(log2 p) whose deepest
 * nodes hold one or two ranks, which is what binary-swap's fold needs
 * (see lib/composite/bswap.c).
 *
 * Bricks own sample regions lo <= p < hi per axis in index space (closed on
 * the volume's last plane); see render.h. Neighbouring bricks share their
 * boundary voxel plane; ghosts are added by pvr_brick_stored_box.
 *
 * Ownership: create/destroy. Thread safety: read-only after creation.
 */
#ifndef PVR_DECOMP_H
#define PVR_DECOMP_H

#include <stdint.h>
#include "status.h"
#include "camera.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct pvr_decomp pvr_decomp;

/* PVR_EINVAL when p < 1 or the volume has too few cells to give every
 * rank at least one cell (the message says so). */
pvr_status pvr_decomp_create(const int gdims[3], int p, pvr_decomp **out, pvr_err *err);

/*
 * The same tree, its planes balancing an estimated cost instead of cells.
 * mcost holds a cost per macrocell (PVR_DECOMP_MC^3 cells, aligned to
 * multiples of PVR_DECOMP_MC in voxel indices, as the bricks' macrocells;
 * pvr_decomp_macrocells gives their counts; x fastest); a cell costs what
 * its macrocell does (e.g. 1 for a macrocell the TF leaves non-empty, 0
 * for an empty one). A node of n ranks (nl in the low child) splits its
 * longest axis at the plane whose low side's cost is nearest nl / n of the
 * node's (|cost_low * n - cost * nl| least; ties: the plane nearest the
 * cells' one), each side keeping at least as many cells along the axis as
 * it has ranks. A node whose box costs nothing, or whose axis has fewer
 * cells than ranks, splits as pvr_decomp_create does. NULL mcost: that
 * tree. mcost is read only during the call.
 */
#define PVR_DECOMP_MC 8
void pvr_decomp_macrocells(const int gdims[3], int mdims[3]);
pvr_status pvr_decomp_create_cost(const int gdims[3], int p, const uint32_t *mcost, pvr_decomp **out,
                                  pvr_err *err);
/* 1 when both trees have the same nodes and boxes. */
int pvr_decomp_same(const pvr_decomp *a, const pvr_decomp *b);
void pvr_decomp_destroy(pvr_decomp *d);
int pvr_decomp_size(const pvr_decomp *d);
/* Owned box of rank r (inclusive voxel indices). */
void pvr_decomp_brick(const pvr_decomp *d, int r, int lo[3], int hi[3]);

/*
 * Front-to-back order of the ranks' bricks for a camera, from the tree:
 * at each split the child on the eye's side (perspective) or the side the
 * view comes from (orthographic) goes first. spacing/origin map voxel
 * indices to world units. order must hold p entries.
 */
void pvr_decomp_order(const pvr_decomp *d, const pvr_camera *cam, const double spacing[3],
                      const double origin[3], int *order);

/* --- tree access for compositors ----------------------------------------- */

/* Number of tree nodes; node 0 is the root. */
int pvr_decomp_nodes(const pvr_decomp *d);
/* Node i: ranks [r0, r0 + n); children (or -1 for a leaf); split axis and
 * plane (voxel index). */
typedef struct pvr_decomp_node {
    int r0, n;
    int lo_child, hi_child;
    int axis, plane;
    int depth;
} pvr_decomp_node;
void pvr_decomp_node_get(const pvr_decomp *d, int i, pvr_decomp_node *out);
/* 1 when the low child of node i is in front for this camera. */
int pvr_decomp_low_first(const pvr_decomp *d, int i, const pvr_camera *cam, const double spacing[3],
                         const double origin[3]);

#ifdef __cplusplus
}
#endif
#endif
