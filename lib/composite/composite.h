/*
 * composite.h - internal interface between lib/composite.c (registry,
 * wrappers) and the strategies in lib/composite/<name>.c.
 */
#ifndef PVRI_COMPOSITE_H
#define PVRI_COMPOSITE_H

#include "pvri.h"
#include "pvr/composite.h"

/* Tags used by compositing (below the collectives' reserved range). */
#define PVRI_TAG_COMPOSITE 0x3f000000
#define PVRI_TAG_FOLD (PVRI_TAG_COMPOSITE + 0x100)

typedef struct pvri_comp {
    const pvr_composite_job *job;
    pvr_transport *t;
    int rank, p;
    int *order;          /* p ranks, front to back */
    int *pos;            /* pos[rank] = place in order */
    pvr_image *img;
    pvr_composite_stats st;
    pvr_err *err;
} pvri_comp;

typedef struct pvri_compositor_ops {
    const char *name;
    unsigned needs_caps;
    pvr_status (*composite)(pvri_comp *c, pvr_rect *piece);
} pvri_compositor_ops;

extern const pvri_compositor_ops pvri_serial_ops, pvri_direct_ops, pvri_bswap_ops;

/* --- pieces: a rectangle of pixels on the wire ---------------------------
 * Header: 4 little-endian int32 (x0, y0, x1, y1), then the rectangle's
 * RGBA float pixels row by row. */
#define PVRI_PIECE_HDR 16
size_t pvri_piece_bytes(pvr_rect r);
/* Packs img's pixels inside r into buf (pvri_piece_bytes(r) bytes). */
void pvri_piece_pack(const pvr_image *img, pvr_rect r, unsigned char *buf);
/* Validates a received piece against the region it may cover: PVR_EPROTO
 * with a message naming the peer when the header or length is wrong. */
pvr_status pvri_piece_check(pvri_comp *c, int peer, const unsigned char *buf, size_t len, pvr_rect region,
                            pvr_rect *r);
/*
 * Blends a checked piece into img: front != 0 means the piece is in front of
 * what img holds (img = piece over img), else behind (img = img over piece).
 * Returns pixels blended.
 */
uint64_t pvri_piece_blend(pvr_image *img, pvr_rect r, const unsigned char *buf, int front);

/* Sends img's part inside r (may be empty) to dst / receives and blends.
 * Helpers that count bytes. */
pvr_status pvri_comp_sendrecv(pvri_comp *c, int dst, pvr_rect send_r, int src, int tag, unsigned char *sbuf,
                              unsigned char *rbuf, size_t rcap, size_t *rlen);
pvr_status pvri_comp_fail(pvri_comp *c, pvr_status s, const char *what);

#endif
