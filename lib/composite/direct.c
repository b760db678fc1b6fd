/*
 * direct.c - direct-send: the image is cut into p row strips; rank q owns
 * strip q and receives every other rank's pixels of it, composited in
 * visibility order.
 *
 * One group round over all p ranks (group.c): p - 1 shifted rounds in
 * visibility order, each piece streamed in chunks and blended as it
 * arrives (behind me nearest first under, in front of me through an
 * accumulator over). Pieces travel sparse when that is smaller
 * (composite.h) and are blended run by run.
 */
#include <stdlib.h>
#include <string.h>
#include "composite.h"

static pvr_rect direct_strip(const pvr_image *img, int q, int p)
{
    pvr_rect r;
    r.x0 = 0;
    r.x1 = img->width;
    r.y0 = (int)((long long)img->height * q / p);
    r.y1 = (int)((long long)img->height * (q + 1) / p);
    return r;
}

static pvr_status direct_composite(pvri_comp *c, pvr_rect *piece)
{
    pvr_image *img = c->img;
    pvr_rect *parts = malloc((size_t)c->p * sizeof *parts), mine = direct_strip(img, c->rank, c->p);
    pvr_status s;
    int j;
    if (!parts) return pvr_err_set(c->err, PVR_ENOMEM, "direct-send: out of memory");
    for (j = 0; j < c->p; j++) parts[j] = direct_strip(img, c->order[j], c->p);
    s = pvri_group_round(c, c->order, c->p, c->pos[c->rank], parts, PVRI_TAG_DIRECT);
    *piece = pvr_rect_intersect(img->active, mine);
    free(parts);
    return s;
}

const pvri_compositor_ops pvri_direct_ops = {.name = "direct-send", .needs_caps = PVR_CAP_TWO_SIDED,
                                             .composite = direct_composite};
