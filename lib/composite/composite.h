/*
 * composite.h - internal interface between lib/composite.c (registry,
 * wrappers, the piece wire format) and the strategies in
 * lib/composite/<name>.c.
 */
#ifndef PVRI_COMPOSITE_H
#define PVRI_COMPOSITE_H

#include "pvri.h"
#include "pvr/composite.h"

/* Tags used by compositing (below the collectives' reserved range). */
#define PVRI_TAG_COMPOSITE 0x3f000000
#define PVRI_TAG_FOLD (PVRI_TAG_COMPOSITE + 0x100)
#define PVRI_TAG_DONE (PVRI_TAG_COMPOSITE + 0x101) /* "I have read your image" */

typedef struct pvri_comp {
    const pvr_composite_job *job;
    pvr_transport *t;
    int rank, p;
    unsigned flags;      /* PVR_COMPOSITE_* of the job */
    int *order;          /* p ranks, front to back */
    int *pos;            /* pos[rank] = place in order */
    pvr_image *img;
    pvr_composite_stats st;
    pvr_err *err;
    pvr_scratch *scratch;  /* the job's, or own_scratch */
    pvr_scratch own_scratch;
    /* In-place pieces (PVRI_PIECE_WINDOW): done_to[r] = we read rank r's
     * image and owe it a DONE; done_from[r] = r may be reading ours. NULL
     * in the gather, which releases everyone with one broadcast. */
    unsigned char *done_to, *done_from;
} pvri_comp;

typedef struct pvri_compositor_ops {
    const char *name;
    unsigned needs_caps;
    pvr_status (*composite)(pvri_comp *c, pvr_rect *piece);
} pvri_compositor_ops;

extern const pvri_compositor_ops pvri_serial_ops, pvri_direct_ops, pvri_bswap_ops;

/* --- pieces: a rectangle of pixels on the wire ---------------------------
 * All fields are little-endian uint32/int32, every offset a multiple of 4.
 *
 * Header (PVRI_PIECE_HDR bytes): format word (PVRI_PIECE_MAGIC | kind), then
 * the rectangle x0, y0, x1, y1 (int32, half-open; all 0 when empty).
 *
 * kind PVRI_PIECE_DENSE: the rectangle's RGBA float pixels row by row.
 *
 * kind PVRI_PIECE_SPARSE: for each row y0 .. y1-1 of the rectangle:
 *     u32 nruns, then nruns runs, each
 *         u32 start (column relative to x0), u32 length (>= 1),
 *         length RGBA float pixels;
 *   runs lie inside the row, sorted and not overlapping. Pixels outside the
 *   runs are empty (all four channels 0), which both over directions leave
 *   the destination unchanged for, so a sparse piece blends to the same
 *   bits as its dense form. The runs are written in one pass and blended
 *   where they lie, never expanded.
 *
 * kind PVRI_PIECE_WINDOW: the header alone. The pixels of the rectangle
 *   are in the sender's shared image (pvr_image_create_shared) at their
 *   place, to be read there by the receiver through the transport's
 *   load/store window; the receiver owes the sender a PVRI_TAG_DONE message
 *   once it has read them. Only pvri_piece_check with a load/store transport
 *   accepts it; pvri_piece_validate (a piece on its own) does not.
 *
 * A packer chooses per piece: sparse only when a row sample predicts it at
 * most 90% of the dense size (a dense piece costs only the sample), and it
 * falls back to dense as soon as the sparse form would reach the dense
 * size, so a piece is never larger than pvri_piece_bytes(rect).
 */
#define PVRI_PIECE_HDR 20
#define PVRI_PIECE_MAGIC 0x50560000u /* "PV" in the high half */
#define PVRI_PIECE_DENSE 0u
#define PVRI_PIECE_SPARSE 1u
#define PVRI_PIECE_WINDOW 2u

/* Bytes of the dense form of r: the most any piece of r takes. */
size_t pvri_piece_bytes(pvr_rect r);

/*
 * Packs img's pixels inside r into buf, which must hold pvri_piece_bytes(r)
 * bytes; sparse when allowed and smaller. Returns the bytes written;
 * *pixels (may be NULL) gets the pixels carried (every pixel of a dense
 * piece, the non-empty ones of a sparse piece) and *sparse (may be NULL)
 * whether the sparse form was chosen.
 */
size_t pvri_piece_pack(const pvr_image *img, pvr_rect r, int allow_sparse, unsigned char *buf, uint64_t *pixels,
                       int *sparse);

/*
 * Validates a piece from rank `peer` (len bytes) against the region it may
 * cover: format word, rectangle inside region, for sparse pieces the whole
 * run table (runs inside their row, sorted, not overlapping, lengths >= 1,
 * pixel bytes as counted) and the exact total length. PVR_EPROTO with a
 * message naming the peer when anything is wrong; reads nothing beyond
 * buf[len - 1] and does not need buf aligned. *r gets the rectangle.
 */
pvr_status pvri_piece_validate(const unsigned char *buf, size_t len, pvr_rect region, int peer, pvr_rect *r,
                               pvr_err *err);
/* The same, reporting into c->err (c may be NULL); with c on a load/store
 * transport it also accepts PVRI_PIECE_WINDOW pieces (the peer's window
 * must be mapped and hold an image of our size) and notes the DONE owed. */
pvr_status pvri_piece_check(pvri_comp *c, int peer, const unsigned char *buf, size_t len, pvr_rect region,
                            pvr_rect *r);
/* pvri_piece_blend for a checked piece from `peer`, in-place ones too;
 * counts bytes read in place. */
uint64_t pvri_comp_blend(pvri_comp *c, int peer, pvr_rect r, const unsigned char *buf, int front);
/* Pixels of rank peer's shared image as mapped here, or NULL. */
const float *pvri_comp_peer_pixels(pvri_comp *c, int peer);

/*
 * Blends a checked piece (rectangle r, buf 4-byte aligned) into img: front
 * != 0 means the piece is in front of what img holds (img = piece over
 * img), else behind (img = img over piece). Sparse pieces are blended run
 * by run. img's active rectangle grows by r. Returns pixels blended.
 */
uint64_t pvri_piece_blend(pvr_image *img, pvr_rect r, const unsigned char *buf, int front);

/* Replaces img's pixels inside r with a checked piece's (pixels between
 * the runs of a sparse piece become 0). */
void pvri_piece_copy(pvr_image *img, pvr_rect r, const unsigned char *buf);

/* Sends img's part inside send_r (may be empty) to dst (-1: none) and
 * receives a piece from src (-1: none) into rbuf; counts bytes, pixels and
 * messages. sbuf holds pvri_piece_bytes(send_r). A dense piece of a shared
 * image goes as a PVRI_PIECE_WINDOW header (dst then owes us a DONE). */
pvr_status pvri_comp_sendrecv(pvri_comp *c, int dst, pvr_rect send_r, int src, int tag, unsigned char *sbuf,
                              unsigned char *rbuf, size_t rcap, size_t *rlen);
pvr_status pvri_comp_fail(pvri_comp *c, pvr_status s, const char *what);

/* A buffer of at least n bytes in scratch slot `slot` (0 .. PVR_SCRATCH_SLOTS
 * - 1), kept across calls in the job's scratch, or in the call's own scratch
 * freed when pvr_composite returns. NULL when out of memory. Contents are
 * undefined. */
void *pvri_scratch_get(pvr_scratch *s, int slot, size_t n);

#endif
