/*
 * serial.c - the reference strategy: every rank sends its active pixels to
 * rank 0, which composites them in visibility order.
 *
 * Rank 0 starts from its own partial image where it is: the pieces behind
 * it, nearest first, are blended under what it holds (img = img over
 * piece), then the pieces in front of it, nearest first, over it (img =
 * piece over img). "over" is associative, so this is the front-to-back
 * composite (up to float rounding, well inside the 1e-5 the tests allow
 * against a one-process render) without setting rank 0's image aside and
 * clearing it: at p = 2 that was half the work. Pieces stream in chunks
 * (composite.h), each blended as it arrives.
 */
#include <stdlib.h>
#include <string.h>
#include "composite.h"

static pvr_status serial_composite(pvri_comp *c, pvr_rect *piece)
{
    pvr_image *img = c->img;
    pvr_rect full = {0, 0, img->width, img->height}, none = {0, 0, 0, 0};
    pvri_dst d;
    pvr_status s = PVR_OK;
    int i, me;
    pvri_dst_of_image(img, &d);
    if (c->rank != 0) /* this rank's piece stays empty */
        return pvri_comp_exchange(c, 0, img->active, -1, none, PVRI_TAG_COMPOSITE, NULL, 0);
    me = c->pos[0];
    for (i = me + 1; i < c->p && !s; i++) /* behind */
        s = pvri_comp_exchange(c, -1, none, c->order[i], full, PVRI_TAG_COMPOSITE, &d, 0);
    for (i = me - 1; i >= 0 && !s; i--) /* in front */
        s = pvri_comp_exchange(c, -1, none, c->order[i], full, PVRI_TAG_COMPOSITE, &d, 1);
    *piece = img->active;
    return s;
}

const pvri_compositor_ops pvri_serial_ops = {.name = "serial", .needs_caps = PVR_CAP_TWO_SIDED,
                                             .composite = serial_composite};
