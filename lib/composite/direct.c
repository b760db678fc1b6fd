/*
 * direct.c - direct-send: the image is cut into p row strips; rank q owns
 * strip q and receives every other rank's pixels of it, then composites
 * them in visibility order.
 *
 * The exchange runs as p - 1 shifted rounds (round k: send to r + k, receive
 * from r - k), which never deadlocks and keeps one message in flight per
 * rank. Received pieces are kept until all have come and checked; then the
 * strip's own partial stays where it is and the others are blended around
 * it, as serial does: those behind it nearest first under, then those in
 * front nearest first over ("over" is associative). Pieces travel sparse
 * when that is smaller (composite.h) and are blended run by run.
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
    const int p = c->p, me = c->rank;
    pvr_rect mine = direct_strip(img, me, p), r;
    size_t cap = pvri_piece_bytes(mine), maxs = 0, *lens;
    unsigned char *sbuf = NULL, **rbuf, *base;
    pvr_status s = PVR_OK;
    int k, i;
    for (k = 0; k < p; k++) {
        size_t n = pvri_piece_bytes(pvr_rect_intersect(img->active, direct_strip(img, k, p)));
        if (n > maxs) maxs = n;
    }
    rbuf = calloc((size_t)p, sizeof *rbuf);
    lens = calloc((size_t)p, sizeof *lens);
    sbuf = pvri_scratch_get(c->scratch, 0, maxs);
    /* one receive area of p strip pieces, kept in scratch across frames */
    base = cap && (size_t)p > (size_t)-1 / cap ? NULL : pvri_scratch_get(c->scratch, 1, (size_t)p * cap);
    if (!rbuf || !lens || !sbuf || !base) {
        s = pvr_err_set(c->err, PVR_ENOMEM, "direct-send: out of memory");
        goto out;
    }
    for (k = 0; k < p; k++) rbuf[k] = base + (size_t)k * cap;
    for (k = 1; k < p && !s; k++) {
        int dst = (me + k) % p, src = (me - k + p) % p;
        s = pvri_comp_sendrecv(c, dst, pvr_rect_intersect(img->active, direct_strip(img, dst, p)), src,
                               PVRI_TAG_COMPOSITE + 1, sbuf, rbuf[src], cap, &lens[src]);
    }
    if (s) goto out;
    for (k = 0; k < p && !s; k++) /* check everything before touching pixels */
        if (k != me) s = pvri_piece_check(c, k, rbuf[k], lens[k], mine, &r);
    if (s) goto out;
    /* my own part of my strip stays; the rest of the image is not mine any
     * more (peers may still read it in place, so it is left untouched) */
    img->active = pvr_rect_intersect(img->active, mine);
    for (i = c->pos[me] + 1; i < p; i++) { /* behind me, nearest first: under */
        int src = c->order[i];
        pvri_piece_check(c, src, rbuf[src], lens[src], mine, &r);
        c->st.pixels_composited += pvri_comp_blend(c, src, r, rbuf[src], 0);
    }
    for (i = c->pos[me] - 1; i >= 0; i--) { /* in front of me, nearest first: over */
        int src = c->order[i];
        pvri_piece_check(c, src, rbuf[src], lens[src], mine, &r);
        c->st.pixels_composited += pvri_comp_blend(c, src, r, rbuf[src], 1);
    }
    *piece = pvr_rect_intersect(img->active, mine);
out:
    free(rbuf);
    free(lens);
    return s;
}

const pvri_compositor_ops pvri_direct_ops = {.name = "direct-send", .needs_caps = PVR_CAP_TWO_SIDED,
                                             .composite = direct_composite};
