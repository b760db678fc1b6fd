/*
 * serial.c - the reference strategy: every rank sends its active pixels to
 * rank 0, which composites them front to back in visibility order.
 *
 * Rank 0 takes the pieces in visibility order and blends each behind what
 * it has accumulated ("under"), so it needs one receive buffer, not p. Its
 * own partial image is set aside first (packed like any piece, so sparse
 * when that is smaller) and blended when its turn comes.
 */
#include <stdlib.h>
#include <string.h>
#include "composite.h"

static pvr_status serial_composite(pvri_comp *c, pvr_rect *piece)
{
    pvr_image *img = c->img;
    pvr_rect full = {0, 0, img->width, img->height}, r;
    size_t cap = pvri_piece_bytes(full), len = 0, mylen;
    unsigned char *buf, *mine;
    pvr_status s = PVR_OK;
    int i;
    if (c->rank != 0) {
        buf = pvri_scratch_get(c->scratch, 0, pvri_piece_bytes(img->active));
        if (!buf) return pvr_err_set(c->err, PVR_ENOMEM, "serial: out of memory");
        s = pvri_comp_sendrecv(c, 0, img->active, -1, PVRI_TAG_COMPOSITE, buf, NULL, 0, &len);
        return s; /* this rank's piece stays empty */
    }
    buf = pvri_scratch_get(c->scratch, 0, cap);
    mine = pvri_scratch_get(c->scratch, 1, pvri_piece_bytes(img->active));
    if (!buf || !mine) {
        return pvr_err_set(c->err, PVR_ENOMEM, "serial: out of memory");
    }
    mylen = pvri_comp_pack(c, img->active, mine);
    pvr_image_clear(img);
    for (i = 0; i < c->p && !s; i++) {
        int src = c->order[i];
        if (src == 0) {
            s = pvri_piece_check(c, 0, mine, mylen, full, &r);
            if (!s) c->st.pixels_composited += pvri_piece_blend(img, r, mine, 0);
        } else {
            s = pvri_comp_sendrecv(c, -1, r, src, PVRI_TAG_COMPOSITE, NULL, buf, cap, &len);
            if (!s) s = pvri_piece_check(c, src, buf, len, full, &r);
            if (!s) c->st.pixels_composited += pvri_comp_blend(c, src, r, buf, 0);
        }
    }
    *piece = img->active;
    return s;
}

const pvri_compositor_ops pvri_serial_ops = {.name = "serial", .needs_caps = PVR_CAP_TWO_SIDED,
                                             .composite = serial_composite};
