/*
 * group.c - one round of direct-send inside a group of ranks, the step that
 * direct-send (one group of p) and radix-k (groups of k per round) share.
 *
 * The k members, listed front to back, hold partial images of one region
 * cut into k parts; member g keeps part g and receives every other
 * member's pixels of it. The exchange runs as k - 1 shifted rounds in
 * visibility order: in round t member g receives from member g + t (mod k)
 * and sends to member g - t, so every round is a permutation (no deadlock,
 * one stream in flight per rank) and each piece is blended chunk by chunk
 * as it arrives (pvri_comp_exchange), never stored whole. Member g hears
 * first the members behind it, nearest first, and blends each under what
 * it holds; then those in front of it, front-most first: with one of them
 * (g = 1) that one goes straight over, with more they are blended into an
 * accumulator (front to back, each under the last) which goes over the
 * part at the end. "over" is associative, so the result is the ordered
 * composite up to float rounding.
 */
#include <stdlib.h>
#include <string.h>
#include "composite.h"

pvr_status pvri_group_round(pvri_comp *c, const int *members, int k, int g, const pvr_rect *parts, int tag)
{
    pvr_image *img = c->img;
    pvr_rect orig = img->active, mine = parts[g], facc = {0, 0, 0, 0};
    pvri_dst d, f;
    pvr_status s = PVR_OK;
    int t;
    pvri_dst_of_image(img, &d);
    f.px = NULL;
    if (g >= 2 && !pvr_rect_empty(mine)) {
        size_t rowpx = (size_t)img->width, rows = (size_t)(mine.y1 - mine.y0);
        if (!(f.px = pvri_scratch_get(c->scratch, PVRI_SLOT_ACC, rowpx * rows * 4 * sizeof(float))))
            return pvr_err_set(c->err, PVR_ENOMEM, "composite: out of memory");
        f.width = img->width;
        f.y0 = mine.y0;
        f.active = &facc;
        f.ert = c->ert;
        for (int y = mine.y0; y < mine.y1; y++)
            memset(f.px + 4 * ((size_t)(y - mine.y0) * rowpx + (size_t)mine.x0), 0,
                   (size_t)(mine.x1 - mine.x0) * 4 * sizeof(float));
    }
    /* what stays mine; the rest of the image is not (peers may still read
     * it in place, so it is left as it is and sent from orig) */
    img->active = pvr_rect_intersect(orig, mine);
    for (t = 1; t < k && !s; t++) {
        int from = (g + t) % k, to = (g - t + k) % k;
        const pvri_dst *into = &d;
        int front = 0;
        if (g + t >= k) { /* a member in front of me */
            if (g == 1) front = 1;
            else into = &f;
        }
        s = pvri_comp_exchange(c, members[to], pvr_rect_intersect(orig, parts[to]), members[from], mine, tag, into,
                               front);
    }
    if (!s && f.px && !pvr_rect_empty(facc))
        c->st.pixels_composited += pvri_acc_over(img, &f, facc, c->ert);
    return s;
}
