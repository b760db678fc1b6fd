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
    uint64_t pixels_composited;        /* pixels blended by this rank */
} pvr_composite_stats;

typedef struct pvr_composite_job {
    pvr_transport *t;            /* may be NULL when the decomposition has 1 rank */
    const pvr_decomp *decomp;    /* the k-d tree the bricks came from */
    const pvr_camera *cam;       /* for the visibility order */
    double spacing[3], origin[3];/* voxel index -> world units */
} pvr_composite_job;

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
 */
pvr_status pvr_gather_image(pvr_transport *t, pvr_image *img, pvr_rect piece, pvr_image *out,
                            pvr_composite_stats *stats, pvr_err *err);

#ifdef __cplusplus
}
#endif
#endif
