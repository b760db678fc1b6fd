/*
 * insitu_util.h - helpers of the in-situ suite: a host's layouts (slabs,
 * pencils, a x b x c blocks, even or uneven, any rank numbering, cells or
 * points), host arrays of any type with ghosts and strides filled from an
 * analytic field, and runs of p ranks as threads over the loop transport.
 *
 * Truth: the one-process image of the same grid rendered through
 * pvr_ctx_distribute of a whole volume (the path every other suite checks),
 * never numbers from the in-situ path itself.
 */
#ifndef PVR_TEST_INSITU_UTIL_H
#define PVR_TEST_INSITU_UTIL_H

#include "pvr/pvr.h"

#define IS_MAXP 64

enum { LAY_SLABS = 0, LAY_BLOCKS = 1 };
enum { STRIDE_DENSE = 0, STRIDE_PADDED = 1, STRIDE_ZFAST = 2 };

typedef struct is_layout {
    int n[3];        /* blocks per axis (slabs along z: 1 x 1 x p); n[0] = -1:
                        pvr_decomp_create's k-d tree over n[1] ranks (not a grid) */
    int uneven;      /* cut points uneven (weights 1, 2, 3, ...) */
    unsigned shuffle;/* 0: rank = grid index (x fastest); else a seeded permutation */
    int own;         /* PVR_OWN_POINTS / PVR_OWN_CELLS */
} is_layout;

/* Rank r's box (host convention) in a grid of dims; p = n0 n1 n2. */
void is_layout_box(const is_layout *L, const int dims[3], int r, int lo[3], int hi[3]);
int is_layout_size(const is_layout *L);

/* The field at voxel (i, j, k) of dims at step t, in [0, 1]. */
double is_field(const int dims[3], int i, int j, int k, int t);
/* The field stored in type (an int voxel type quantizes [0, 1] as
 * pvr_volume_open does; PVR_BLOCK_FLOAT64 stays double). */
double is_quantize(int type, double v);

/* The whole volume of the field at step t, the reference's input (float64
 * becomes float32, as the in-situ path converts it). */
pvr_volume *is_volume(int type, const int dims[3], int t);

/* A host array for box [lo, hi] with ghost g: returns the block descriptor
 * (data owned by *mem, free() it) filled at step t; voxels outside the grid
 * are garbage (NaN / the type's maximum). */
void is_block_make(pvr_block *b, void **mem, int type, const int dims[3], const int lo[3], const int hi[3], int g,
                   int own, int stride_mode, int t);
void is_block_fill(const pvr_block *b, void *mem, int stride_mode, int t);

/* p threads over a loop job (loop_flags: PVR_LOOP_*), each with its rank's
 * transport open (timeout 30 s; closed after fn): fn(rank, t, arg). 0 when
 * a transport could not be opened. */
typedef void (*is_rank_fn)(int rank, pvr_transport *t, void *arg);
int is_run(int p, unsigned loop_flags, is_rank_fn fn, void *arg);

double is_diff(const float *a, const float *b, size_t n);

#endif
