/*
 * pvr/composite.h - sort-last compositing strategies over a transport.
 *
 * Every rank holds a full-size partial image whose active rectangle bounds
 * its non-zero pixels. A strategy combines the partial images in
 * visibility order (front to back, from the k-d tree and the camera) and
 * leaves each rank owning a disjoint piece of the final image: the piece's
 * rectangle and, in the same image buffer, its pixels. pvr_gather_image then
 * brings the pieces to rank 0 through the tree gather.
 *
 * Strategies: "serial" (everything to rank 0, composited there in order),
 * "direct-send" (p row strips; each rank composites one strip from every
 * rank's part of it), "binary-swap" (log2 p pairwise exchanges between k-d
 * siblings; the extra ranks of a non-power-of-two p fold into their sibling
 * first). Each sends only the pixels inside the senders' active rectangles
 * and counts what it sends.
 *
 * Sparse pieces: a piece whose rectangle holds enough empty pixels (all four
 * channels 0) travels run-length encoded, only its non-empty pixels on the
 * wire, and is blended run by run without being expanded; a dense piece
 * stays dense (a small row sample decides, and the packer falls back to
 * dense whenever the sparse form would not be smaller). Empty pixels leave
 * the destination unchanged in both "over" directions, so the final image
 * is the same, bit for bit, with or without sparse pieces.
 * PVR_COMPOSITE_DENSE in the job's flags turns the sparse form off.
 *
 * Pixels read in place: on a transport with PVR_CAP_LOADSTORE (shm) an image
 * made by pvr_image_create_shared lives in the rank's window, which every
 * rank of the job has mapped. A rank whose image is shared sends a piece
 * as its rectangle alone; the receiver blends the pixels straight out
 * of the sender's image (one read instead of pack, copy through the
 * transport, unpack) and acknowledges when done, so every strategy, and the
 * gather, still returns only when no peer reads this rank's image any more.
 * Sparse pieces are not used then: one read in place costs less than
 * packing runs and copying them through shared memory at every emptiness
 * measured. Each rank decides per piece; ranks with private images and
 * shared ones mix freely.
 * PVR_COMPOSITE_COPY in the job's flags turns reading in place off.
 *
 * Thread safety: one call per transport at a time.
 */
#ifndef PVR_COMPOSITE_H
#define PVR_COMPOSITE_H

#include <stdint.h>
#include "status.h"
#include "image.h"
#include "camera.h"
#include "decomp.h"
#include "transport.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct pvr_composite_stats {
    uint64_t bytes_sent, bytes_recv;   /* payload + headers, this rank */
    uint64_t messages_sent;
    uint64_t pixels_composited;        /* pixels blended by this rank (non-empty
                                          ones only, for sparse pieces) */
    uint64_t pixels_sent;              /* pixels carried by the pieces this rank
                                          sent: every pixel of a dense piece's
                                          rectangle, only the non-empty pixels of
                                          a sparse piece */
    uint64_t sparse_pieces;            /* pieces sent sparse (of messages_sent) */
    uint64_t bytes_in_place;           /* pixel bytes this rank read straight from
                                          peers' shared images instead of receiving
                                          them (load/store transports; not in
                                          bytes_recv) */
} pvr_composite_stats;

/* pvr_composite_job.flags */
#define PVR_COMPOSITE_DENSE 1u /* send every piece dense (no sparse encoding) */
#define PVR_COMPOSITE_COPY 2u  /* never read pixels in place: pieces of shared
                                  images travel through the transport too */
/* The wire format of pixels sent through the transport (the default is
 * float32, exact): float16 (half the bytes; each value rounded to nearest
 * even) or 8-bit (a quarter; premultiplied values rounded to k/255,
 * clamped to [0,1]). Blended in float either way; pixels read in place stay
 * float32. At most one of the two; every rank of a job must set the same. */
#define PVR_COMPOSITE_WIRE_F16 4u
#define PVR_COMPOSITE_WIRE_U8 8u
/* pvr_ctx frames terminate rays across bricks (job.ert = the render's
 * ert); this flag keeps every brick's part whole (per-brick termination
 * only), as frames were before. */
#define PVR_COMPOSITE_NO_ERT 16u
#define PVR_COMPOSITE_FLAGS_ALL                                                                                  \
    (PVR_COMPOSITE_DENSE | PVR_COMPOSITE_COPY | PVR_COMPOSITE_WIRE_F16 | PVR_COMPOSITE_WIRE_U8 | PVR_COMPOSITE_NO_ERT)

/*
 * Reusable scratch memory for compositing and gathering: image-sized
 * buffers that would otherwise be allocated and freed (and page-faulted in
 * anew) every frame — measured at two thirds of binary-swap's time at
 * p = 2. Zero-initialise one, pass it in every job of a context, free it
 * with pvr_scratch_free. One scratch per context; not thread-safe.
 */
#define PVR_SCRATCH_SLOTS 4
typedef struct pvr_scratch {
    void *buf[PVR_SCRATCH_SLOTS];
    size_t cap[PVR_SCRATCH_SLOTS];
} pvr_scratch;
void pvr_scratch_free(pvr_scratch *s);

typedef struct pvr_composite_job {
    pvr_transport *t;            /* may be NULL when the decomposition has 1 rank */
    const pvr_decomp *decomp;    /* the k-d tree the bricks came from */
    const pvr_camera *cam;       /* for the visibility order */
    double spacing[3], origin[3];/* voxel index -> world units */
    unsigned flags;              /* PVR_COMPOSITE_*; 0 = sparse pieces allowed */
    pvr_scratch *scratch;        /* NULL: buffers are allocated per call */
    double ert;                  /* early termination across bricks: where the
                                    part in front has reached this opacity, the
                                    part behind it is dropped (not blended), as
                                    the ray would have stopped there in one
                                    process; the render's ert (pvr_render_params)
                                    is the natural value. 0 or >= 1: off */
} pvr_composite_job;

/*
 * Collective over t: an image of width x height whose pixels live in t's
 * one-sided window, so that compositors read them in place (see above).
 * Exposes a window of width * height * 16 bytes on every rank (zeroed).
 * PVR_ENOTSUP when t lacks PVR_CAP_LOADSTORE (use pvr_image_create then),
 * PVR_ESTATE when t already has a window exposed, PVR_EINVAL for bad sizes;
 * a failed expose fails t. pvr_image_destroy on it frees the handle and
 * leaves the window exposed (it is not collective): pvr_transport_unexpose
 * (collective) or the transport's close releases the memory. Destroy the
 * image before closing t.
 */
pvr_status pvr_image_create_shared(pvr_transport *t, int width, int height, pvr_image **out);

/* NULL-terminated list of strategy names. */
const char *const *pvr_compositor_names(void);
int pvr_compositor_available(const char *name);

/*
 * Runs strategy `name` on this rank's image img (in: the local partial
 * image; out: holds the final pixels of *piece). Collective over the job's
 * ranks. stats may be NULL; counts are added.
 */
pvr_status pvr_composite(const char *name, const pvr_composite_job *job, pvr_image *img, pvr_rect *piece,
                         pvr_composite_stats *stats, pvr_err *err);

/*
 * Tree gather of every rank's piece to rank 0. On rank 0, out (same size as
 * img; may be img itself) receives the final image; other ranks pass NULL.
 * Pieces from peers are checked: a rectangle outside the image, pieces that
 * overlap, or a length that does not match give PVR_EPROTO.
 *
 * Ends with rank 0's verdict, broadcast to every rank (one byte down the
 * binomial tree): PVR_OK on any rank means rank 0 accepted every piece and
 * holds the complete final image. A failure anywhere in a frame (a failed
 * transport call, a bad piece, a rank that never came) therefore makes
 * every rank's gather (or its composite before it) return an error: the
 * rank that saw it at once, the others when the verdict says so or its
 * absence becomes known (the lost peer, or the transport's timeout). The
 * one exception is a failure while the verdict itself travels: a rank whose
 * own part of the broadcast fails returns an error although rank 0's image
 * is complete; still no rank returns OK with the image missing or wrong.
 * (tests/inproc injects a failure at every transport call of every rank
 * and checks exactly this.) A failure of one rank alone before any message
 * (rank 0's out missing or of another size: PVR_EINVAL; no memory for the
 * piece) does not leave the others waiting: that rank still takes part and
 * the verdict fails the gather everywhere.
 */
/* The gather with the job's flags and scratch (see pvr_gather_image_ex). */
pvr_status pvr_gather_image_job(const pvr_composite_job *job, pvr_image *img, pvr_rect piece, pvr_image *out,
                                pvr_composite_stats *stats, pvr_err *err);
pvr_status pvr_gather_image(pvr_transport *t, pvr_image *img, pvr_rect piece, pvr_image *out,
                            pvr_composite_stats *stats, pvr_err *err);
/* The same with PVR_COMPOSITE_* flags (pvr_gather_image uses 0). */
pvr_status pvr_gather_image_ex(pvr_transport *t, pvr_image *img, pvr_rect piece, unsigned flags, pvr_image *out,
                               pvr_composite_stats *stats, pvr_err *err);

#ifdef __cplusplus
}
#endif
#endif
