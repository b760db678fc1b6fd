/*
 * pvr/frame.h - the distributed frame loop (the paper's host/node loop).
 *
 * A context ties a transport (NULL for one process), a compositing
 * strategy and this rank's brick together. The volume is distributed once
 * (pvr_ctx_distribute: rank 0 reads it, every rank receives its brick plus
 * ghosts and keeps it across frames); then each pvr_ctx_frame broadcasts the
 * view, transfer function and render settings from rank 0 ("update"),
 * renders the local brick ("render"), composites ("composite") and gathers
 * the image to rank 0 ("gather"), timing each phase.
 *
 * Instead of a whole volume, each rank may give the context its own block
 * of the grid (pvr/insitu.h: pvr_ctx_set_block, the in-situ path); frames
 * are the same either way.
 *
 * Collective: every rank calls the same functions in the same order; the
 * arguments that matter are rank 0's (others may pass NULL camera/tf/params
 * and output). A failure on one rank makes the others fail too, by timeout
 * at worst. After an error the context should be destroyed.
 *
 * Thread safety: one context per thread; the renderer itself uses OpenMP.
 */
#ifndef PVR_FRAME_H
#define PVR_FRAME_H

#include <stdint.h>
#include "status.h"
#include "volume.h"
#include "tf.h"
#include "camera.h"
#include "image.h"
#include "render.h"
#include "transport.h"
#include "composite.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct pvr_ctx pvr_ctx;

typedef struct pvr_frame_stats {
    /* this rank */
    double update, render, composite, gather; /* seconds */
    pvr_counters counters;
    pvr_composite_stats comp;
    /* on rank 0 only: over all ranks (times: the maximum, the paper's way) */
    double max_update, max_render, max_composite, max_gather;
    uint64_t total_rays, total_samples;
    uint64_t max_bytes_sent, total_bytes_sent;
    int ranks;
    int ranks_idle;      /* ranks whose brick covered no pixel */
    uint64_t total_bytes_in_place; /* pixel bytes read from peers' shared images */
    /* memory after the frame: this rank's brick (pvr_brick_bytes) and the
     * process's peak resident set size (bytes; 0 where unknown); on rank 0
     * also the sum and maximum over the ranks */
    uint64_t brick_bytes, peak_rss;
    uint64_t total_brick_bytes, max_brick_bytes, max_peak_rss;
    /* balance (pvr_ctx_set_balance): seconds this frame spent re-balancing
     * (0 when the bricks stayed), whether it moved them, the voxels this
     * rank received (rank 0: all ranks'); on rank 0 the mean of the ranks'
     * render times (max_render is the slowest's) */
    double balance;
    int rebalanced;
    uint64_t voxels_moved;
    double mean_render;
    /* the render's CPU seconds (this process's, so a measure of the work
     * where ranks share cores; with one render thread, that thread's);
     * on rank 0 the slowest and the mean over the ranks */
    double render_cpu, max_render_cpu, mean_render_cpu;
} pvr_frame_stats;

/* compositor: "serial", "direct-send", "binary-swap" (NULL: binary-swap). */
pvr_status pvr_ctx_create(pvr_transport *t, const char *compositor, pvr_ctx **out, pvr_err *err);
void pvr_ctx_destroy(pvr_ctx *c);
int pvr_ctx_rank(const pvr_ctx *c);
int pvr_ctx_size(const pvr_ctx *c);
pvr_status pvr_ctx_set_compositor(pvr_ctx *c, const char *compositor);
/* Render threads for this rank (0 = pvr_threads_default(transport): this
 * rank's share of its host's cores); not broadcast. */
void pvr_ctx_set_threads(pvr_ctx *c, int threads);
/* The threads this rank renders with: the set count, else the default. */
int pvr_ctx_threads(const pvr_ctx *c);

/*
 * Default render threads per rank: this rank's share of its host's cores
 * among the job's ranks on that host (pvr_transport_node_size), so p ranks
 * on one node do not each start a thread per core. The cores are those
 * this process may run on (omp_get_num_procs: the affinity mask a launcher
 * set); OMP_NUM_THREADS, when set, is taken as it is. t NULL: one rank
 * (every core). At least 1.
 */
int pvr_threads_default(const pvr_transport *t);
/* The share: cores split over node_size ranks as evenly as can be (the
 * first cores % node_size node ranks get one more), at least 1 each. */
int pvr_threads_share(int cores, int node_size, int node_rank);
/* PVR_COMPOSITE_* flags for compositing and the gather on this rank (0 =
 * sparse pieces allowed, pixels read in place on load/store transports;
 * PVR_COMPOSITE_DENSE sends every piece dense, PVR_COMPOSITE_COPY sends
 * this rank's pieces through the transport). Not broadcast: ranks may
 * differ, a receiver takes every form. On a PVR_CAP_LOADSTORE transport the
 * context's partial image is a shared one (pvr_image_create_shared) and
 * holds the transport's window, unless a window was already exposed. */
void pvr_ctx_set_composite_flags(pvr_ctx *c, unsigned flags);
/* Each rank's partial image in a tint of its own (rank % 8: red, green,
 * blue, yellow, magenta, cyan, orange, violet) before compositing, to show
 * who rendered what. Rank 0's setting is broadcast with every frame. */
void pvr_ctx_set_show_bricks(pvr_ctx *c, int on);

/*
 * Rank 0 calls this instead of its next pvr_ctx_distribute or
 * pvr_ctx_frame to abort the job: the other ranks' call (whichever of the
 * two they are in) returns PVR_ECANCELED. PVR_EINVAL on another rank.
 * (Passing NULL for the volume, or for the camera, TF or params, still
 * aborts the same way.) A rank 0 in one call while another rank is in the
 * other is PVR_EPROTO on that rank, naming both.
 */
pvr_status pvr_ctx_abort(pvr_ctx *c, pvr_err *err);

/*
 * How the k-d tree splits the volume. PVR_BALANCE_CELLS (the default):
 * equal cells, fixed at pvr_ctx_distribute. PVR_BALANCE_COST: planes
 * balancing the estimated render cost, the non-empty macrocells under the
 * frame's TF (pvr_decomp_create_cost): on the first frame, and whenever
 * the TF (or its table size) changes, the ranks classify their bricks and
 * move the voxels whose owner changes (ghosts included) before rendering;
 * images are unchanged (the sample lattice is global). PVR_BALANCE_TIME:
 * the same, then refined by measured work: after a frame whose slowest
 * rank's render CPU time exceeds the mean by 10%, the next frame re-splits
 * with each macrocell's cost scaled by its brick's measured time per cost
 * (at most 4 times per TF; the bricks then depend on timing, the images
 * still do not). Rank 0's setting is broadcast with every frame. A host's
 * own layout (pvr_ctx_set_block) is never re-split.
 */
typedef enum pvr_balance { PVR_BALANCE_CELLS = 0, PVR_BALANCE_COST = 1, PVR_BALANCE_TIME = 2 } pvr_balance;
void pvr_ctx_set_balance(pvr_ctx *c, pvr_balance mode);

/*
 * Distributes the volume: rank 0 passes it (the others NULL). Rank 0 may
 * pass NULL too, to abort the job: every rank then returns PVR_ECANCELED.
 * range (rank 0; NULL = the volume's) is the TF's value range.
 */
pvr_status pvr_ctx_distribute(pvr_ctx *c, const pvr_volume *vol, const double range[2], pvr_err *err);

/* World-space box of the whole volume (valid after distribute, any rank). */
void pvr_ctx_volume_box(const pvr_ctx *c, double lo[3], double hi[3]);
/* This rank's owned box (voxel indices). */
void pvr_ctx_brick_box(const pvr_ctx *c, int lo[3], int hi[3]);

/* One frame. Rank 0's camera, TF and params are the frame's (broadcast);
 * other ranks pass NULL for any of them, or the same ones: a rank that
 * passes all three, differing from rank 0's in any camera, TF or render
 * setting (compared value by value, field by field), gets PVR_EINVAL
 * after the frame, naming the field and both values, and so does rank 0,
 * naming that rank; the image is made with rank 0's, and the other ranks
 * return PVR_OK.
 * out: rank 0's final image (the camera's size); a missing or
 * wrong-size out on rank 0 aborts the frame on every rank (PVR_EINVAL on
 * rank 0, PVR_ECANCELED on the others), as a NULL camera, TF or params do.
 * PVR_OK on any rank means rank 0 holds the frame's complete image (see
 * pvr_gather_image_job). */
pvr_status pvr_ctx_frame(pvr_ctx *c, const pvr_camera *cam, const pvr_tf *tf, const pvr_render_params *rp,
                         pvr_image *out, pvr_frame_stats *stats, pvr_err *err);

#ifdef __cplusplus
}
#endif
#endif
