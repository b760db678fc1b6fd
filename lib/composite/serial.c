/*
 * serial.c - the reference strategy: every rank sends its active pixels to
 * rank 0, which composites them in visibility order.
 *
 * Rank 0 starts from its own partial image where it is and needs one
 * receive buffer: the pieces behind it, nearest first, are blended under
 * what it holds (img = img over piece), then the pieces in front of it,
 * nearest first, over it (img = piece over img). "over" is associative, so
 * this is the front-to-back composite (up to float rounding, well inside
 * the 1e-5 the tests allow against a one-process render) without setting
 * rank 0's image aside and clearing it: at p = 2 that was half the work.
 */
#include <stdlib.h>
#include <string.h>
#include "composite.h"

static pvr_status serial_take(pvri_comp *c, int src, unsigned char *buf, size_t cap, int front)
{
    pvr_rect full = {0, 0, c->img->width, c->img->height}, r = {0, 0, 0, 0};
    size_t len = 0;
    pvr_status s = pvri_comp_sendrecv(c, -1, r, src, PVRI_TAG_COMPOSITE, NULL, buf, cap, &len);
    if (!s) s = pvri_piece_check(c, src, buf, len, full, &r);
    if (!s) c->st.pixels_composited += pvri_comp_blend(c, src, r, buf, front);
    return s;
}

static pvr_status serial_composite(pvri_comp *c, pvr_rect *piece)
{
    pvr_image *img = c->img;
    pvr_rect full = {0, 0, img->width, img->height};
    size_t cap = pvri_piece_bytes(full), len = 0;
    unsigned char *buf;
    pvr_status s = PVR_OK;
    int i, me;
    if (c->rank != 0) {
        buf = pvri_scratch_get(c->scratch, 0, pvri_piece_bytes(img->active));
        if (!buf) return pvr_err_set(c->err, PVR_ENOMEM, "serial: out of memory");
        s = pvri_comp_sendrecv(c, 0, img->active, -1, PVRI_TAG_COMPOSITE, buf, NULL, 0, &len);
        return s; /* this rank's piece stays empty */
    }
    buf = pvri_scratch_get(c->scratch, 0, cap);
    if (!buf) return pvr_err_set(c->err, PVR_ENOMEM, "serial: out of memory");
    me = c->pos[0];
    for (i = me + 1; i < c->p && !s; i++) s = serial_take(c, c->order[i], buf, cap, 0); /* behind */
    for (i = me - 1; i >= 0 && !s; i--) s = serial_take(c, c->order[i], buf, cap, 1);    /* in front */
    *piece = img->active;
    return s;
}

const pvri_compositor_ops pvri_serial_ops = {.name = "serial", .needs_caps = PVR_CAP_TWO_SIDED,
                                             .composite = serial_composite};
