/*
 * pvr/compositor.h - pvr as a compositor only: each rank brings its own
 * RGBA image (a layer it drew however it likes), the host says in which
 * order the layers lie, and pvr composites them with any strategy and
 * delivers the result to any rank.
 *
 *     pvr_compositor *pc;
 *     pvr_compositor_create(t, width, height, "auto", &pc, &err);
 *     per frame, on every rank:
 *         pvr_layer in = {PVR_PIXELS_RGBA8, NULL, my_rgba8, NULL, 0, NULL, NULL};
 *         pvr_output out = {0, PVR_PIXELS_RGBA8, NULL, result, bg};
 *         pvr_compositor_run(pc, &in, order, &out, NULL, &err);
 *     pvr_compositor_destroy(pc);
 *
 * No volume, camera or k-d tree is involved: the visibility order is
 * either an explicit list of the ranks front to back (the same on every
 * rank: checked), or derived by pvr from one depth value per rank (its
 * layer's distance from the eye; nearer in front; an allgather of the
 * values, ties broken by rank number), or from one world-space bounding
 * box per rank and the camera: pvr allgathers the boxes and splits them
 * recursively by axis-aligned planes that leave every box on one side
 * (the in-situ path's k-d tree over host blocks, lib/insitu.c); at each
 * plane the side holding the eye (perspective) or the side the view
 * direction leaves from (orthographic) is in front. Slabs, pencils, any
 * a x b x c grid of blocks and any k-d layout are ordered correctly for
 * every eye position; boxes no plane separates (interlocking) fail the
 * run with PVR_EINVAL naming the ranks. Any order is legal for every
 * strategy: serial, direct-send and radix-k blend by order position;
 * binary-swap pairs order positions (the rank at position q plays the
 * k-d tree's leaf q), so every blend is between neighbours in the order.
 *
 * Pixels: float RGBA with colour premultiplied by alpha (pvr_image's own
 * format), or 8-bit RGBA, premultiplied or straight; rows top first, 4
 * values a pixel, width * height pixels. A layer may say which rectangle
 * holds its non-zero pixels (only those are sent), or be the whole image.
 * Float layers are composited in place, with no copy (as pvr_composite
 * does: the layer is the working buffer, its contents afterwards are
 * undefined); 8-bit layers are converted once into a float working image
 * the compositor keeps (only the active rectangle is converted, and only
 * the previous frame's written area is cleared). A float pvr_image made
 * by pvr_image_create_shared on a load/store transport (shm, loop) is
 * read in place by its peers, as in pvr_composite.
 *
 * The result goes to rank `root`, as float premultiplied or 8-bit RGBA
 * (premultiplied or straight), optionally over a background colour.
 *
 * Checks, every frame (an allgather of one 128-byte record per rank: up to
 * p = 8 sent straight to every peer, p - 1 sendrecv rounds; above, a tree
 * gather and broadcast): every rank passes the same image size, strategy,
 * flags, root and order (or every rank a depth, or every rank a box and
 * the same camera); an explicit order must be
 * a permutation of 0 .. p-1. A rank whose own arguments are wrong still
 * takes part in the check, so every rank returns PVR_EINVAL (the rank at
 * fault with the reason, the others naming it) instead of leaving its
 * peers waiting, and the next run works. Transport failures are reported
 * as by pvr_composite / pvr_gather_image. The check costs 3 .. 270 us a
 * frame on shm and loop at p = 2 and 4 on a loaded 2-core machine
 * (pvr-bench compositor; README).
 *
 * Thread safety: one call per compositor and transport at a time.
 */
#ifndef PVR_COMPOSITOR_H
#define PVR_COMPOSITOR_H

#include "status.h"
#include "image.h"
#include "transport.h"
#include "composite.h"
#include "camera.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Pixel formats of layers and of the delivered image. */
#define PVR_PIXELS_F32 0            /* float RGBA, colour premultiplied by alpha */
#define PVR_PIXELS_RGBA8 1          /* 8-bit RGBA, premultiplied: value k means k/255 */
#define PVR_PIXELS_RGBA8_STRAIGHT 2 /* 8-bit RGBA, straight (unassociated) alpha */

/* This rank's layer. */
typedef struct pvr_layer {
    int format;             /* PVR_PIXELS_* */
    pvr_image *image;       /* PVR_PIXELS_F32 only: a pvr_image of the compositor's
                               size, composited in place; or NULL and pixels */
    void *pixels;           /* width * height * 4 floats (F32; composited in place:
                               pixels outside `active` must be 0) or bytes (8-bit;
                               only read) */
    const pvr_rect *active; /* the rectangle holding every non-zero pixel (nothing
                               outside it is read); NULL: the image's own active
                               rectangle for `image`, the whole image for `pixels` */
    double depth;           /* only when the order is NULL and bounds NULL: distance
                               of this layer from the eye (finite; smaller is in
                               front) */
    const double *bounds;   /* or, when the order is NULL: the world-space box of
                               what this rank drew, {xlo, ylo, zlo, xhi, yhi, zhi}
                               (finite, lo <= hi); the boxes of all ranks must not
                               overlap (shared faces are fine) */
    const pvr_camera *camera; /* with bounds: the view (the same on every rank) */
} pvr_layer;

/* Where the result goes. Every rank passes the same root; the rest is
 * only read on the root. */
typedef struct pvr_output {
    int root;                /* the rank that receives the image */
    int format;              /* PVR_PIXELS_* */
    pvr_image *image;        /* F32 only: receives the image (the compositor's
                                size; may be this rank's layer image); or NULL */
    void *pixels;            /* else width * height * 4 floats or bytes */
    const float *background; /* straight RGBA in [0, 1] the result is composited
                                over (colour += (1 - alpha) bg); NULL: none, the
                                result as it is (transparent where nothing was) */
} pvr_output;

typedef struct pvr_compositor pvr_compositor;

/*
 * A compositor for images of width x height over t (NULL: one rank), with
 * strategy `strategy` (a name of pvr_compositor_names(), "radix-k:K" too).
 * Not collective. PVR_EINVAL (err says why) for a bad size or strategy.
 */
pvr_status pvr_compositor_create(pvr_transport *t, int width, int height, const char *strategy,
                                 pvr_compositor **out, pvr_err *err);
void pvr_compositor_destroy(pvr_compositor *c);
/* PVR_COMPOSITE_DENSE, _COPY, _WIRE_F16 or _WIRE_U8 (composite.h) for the
 * following runs; the same on every rank (checked by run). */
pvr_status pvr_compositor_set_flags(pvr_compositor *c, unsigned flags, pvr_err *err);

/*
 * Collective over the compositor's transport: composites every rank's
 * layer in visibility order `order` (p ranks, front to back, the same on
 * every rank) or, when order is NULL on every rank, in the order of the
 * layers' bounds (with layer->camera) or of their depth values, and
 * delivers the result to out->root. stats (may be NULL) gets this rank's
 * traffic added (compositing and delivery; summed over the ranks with
 * pvr_stats_add_composite + pvr_stats_reduce, stats.h).
 */
pvr_status pvr_compositor_run(pvr_compositor *c, const pvr_layer *layer, const int *order, const pvr_output *out,
                              pvr_composite_stats *stats, pvr_err *err);

/* The order of the last successful run (p ranks, front to back), e.g. the
 * one derived from depths. order must hold p entries. */
pvr_status pvr_compositor_last_order(const pvr_compositor *c, int *order);

#ifdef __cplusplus
}
#endif
#endif
