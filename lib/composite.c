/*
 * composite.c - the compositor registry, the wire format of image pieces,
 * and the final tree gather of pieces to rank 0.
 */
#include <stdlib.h>
#include <string.h>
#include "composite/composite.h"

static const pvri_compositor_ops *const comp_table[] = {&pvri_serial_ops, &pvri_direct_ops, &pvri_bswap_ops,
                                                        NULL};
static const char *const comp_names[] = {"serial", "direct-send", "binary-swap", NULL};

const char *const *pvr_compositor_names(void) { return comp_names; }

static const pvri_compositor_ops *comp_find(const char *name)
{
    int i;
    for (i = 0; name && comp_table[i]; i++)
        if (strcmp(comp_table[i]->name, name) == 0) return comp_table[i];
    return NULL;
}

int pvr_compositor_available(const char *name) { return comp_find(name) != NULL; }

/* --- pieces ---------------------------------------------------------------- */

static void put32(unsigned char *b, int v)
{
    unsigned u = (unsigned)v;
    b[0] = (unsigned char)u; b[1] = (unsigned char)(u >> 8); b[2] = (unsigned char)(u >> 16); b[3] = (unsigned char)(u >> 24);
}

static int get32(const unsigned char *b)
{
    unsigned u = (unsigned)b[0] | (unsigned)b[1] << 8 | (unsigned)b[2] << 16 | (unsigned)b[3] << 24;
    return (int)u;
}

size_t pvri_piece_bytes(pvr_rect r)
{
    if (pvr_rect_empty(r)) return PVRI_PIECE_HDR;
    return PVRI_PIECE_HDR + (size_t)(r.x1 - r.x0) * (size_t)(r.y1 - r.y0) * 4 * sizeof(float);
}

void pvri_piece_pack(const pvr_image *img, pvr_rect r, unsigned char *buf)
{
    int y;
    size_t row;
    if (pvr_rect_empty(r)) r.x0 = r.y0 = r.x1 = r.y1 = 0;
    put32(buf, r.x0); put32(buf + 4, r.y0); put32(buf + 8, r.x1); put32(buf + 12, r.y1);
    buf += PVRI_PIECE_HDR;
    row = (size_t)(r.x1 - r.x0) * 4 * sizeof(float);
    for (y = r.y0; y < r.y1; y++, buf += row)
        memcpy(buf, img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0), row);
}

pvr_status pvri_piece_check(pvri_comp *c, int peer, const unsigned char *buf, size_t len, pvr_rect region,
                            pvr_rect *out)
{
    pvr_rect r;
    if (len < PVRI_PIECE_HDR)
        return pvr_err_set(c->err, PVR_EPROTO, "composite: %zu-byte piece from rank %d is shorter than its header",
                           len, peer);
    r.x0 = get32(buf); r.y0 = get32(buf + 4); r.x1 = get32(buf + 8); r.y1 = get32(buf + 12);
    if (!pvr_rect_empty(r) && (r.x0 < region.x0 || r.y0 < region.y0 || r.x1 > region.x1 || r.y1 > region.y1))
        return pvr_err_set(c->err, PVR_EPROTO,
                           "composite: piece [%d,%d)x[%d,%d) from rank %d lies outside its region [%d,%d)x[%d,%d)",
                           r.x0, r.x1, r.y0, r.y1, peer, region.x0, region.x1, region.y0, region.y1);
    if (pvr_rect_empty(r)) r.x0 = r.y0 = r.x1 = r.y1 = 0;
    if (len != pvri_piece_bytes(r))
        return pvr_err_set(c->err, PVR_EPROTO, "composite: piece from rank %d has %zu bytes, its header says %zu",
                           peer, len, pvri_piece_bytes(r));
    *out = r;
    return PVR_OK;
}

uint64_t pvri_piece_blend(pvr_image *img, pvr_rect r, const unsigned char *buf, int front)
{
    const float *s = (const float *)(const void *)(buf + PVRI_PIECE_HDR);
    int x, y;
    if (pvr_rect_empty(r)) return 0;
    for (y = r.y0; y < r.y1; y++) {
        float *d = img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0);
        if (front) {
            for (x = r.x0; x < r.x1; x++, d += 4, s += 4) {
                float t = 1.0f - s[3];
                d[0] = s[0] + t * d[0]; d[1] = s[1] + t * d[1]; d[2] = s[2] + t * d[2]; d[3] = s[3] + t * d[3];
            }
        } else {
            for (x = r.x0; x < r.x1; x++, d += 4, s += 4) {
                float t = 1.0f - d[3];
                d[0] += t * s[0]; d[1] += t * s[1]; d[2] += t * s[2]; d[3] += t * s[3];
            }
        }
    }
    img->active = pvr_rect_union(img->active, r);
    return (uint64_t)(r.x1 - r.x0) * (uint64_t)(r.y1 - r.y0);
}

pvr_status pvri_comp_fail(pvri_comp *c, pvr_status s, const char *what)
{
    return pvr_err_set(c->err, s, "composite: %s on rank %d: %s", what, c->rank,
                       c->t && pvr_transport_errmsg(c->t)[0] ? pvr_transport_errmsg(c->t) : pvr_strerror(s));
}

pvr_status pvri_comp_sendrecv(pvri_comp *c, int dst, pvr_rect send_r, int src, int tag, unsigned char *sbuf,
                              unsigned char *rbuf, size_t rcap, size_t *rlen)
{
    size_t slen = 0;
    pvr_status s;
    if (dst >= 0) {
        slen = pvri_piece_bytes(send_r);
        pvri_piece_pack(c->img, send_r, sbuf);
        c->st.bytes_sent += slen;
        c->st.messages_sent++;
    }
    s = pvr_sendrecv(c->t, dst, tag, sbuf, slen, src, tag, rbuf, rcap, rlen);
    if (s) return pvri_comp_fail(c, s, "exchange");
    if (src >= 0) c->st.bytes_recv += *rlen;
    return PVR_OK;
}

/* --- the entry point ------------------------------------------------------- */

pvr_status pvr_composite(const char *name, const pvr_composite_job *job, pvr_image *img, pvr_rect *piece,
                         pvr_composite_stats *stats, pvr_err *err)
{
    const pvri_compositor_ops *ops = comp_find(name);
    pvri_comp c;
    pvr_status s;
    int i;
    if (!piece) return pvr_err_set(err, PVR_EINVAL, "composite: no piece pointer");
    piece->x0 = piece->y0 = piece->x1 = piece->y1 = 0;
    if (!ops)
        return pvr_err_set(err, PVR_EINVAL, "composite: unknown strategy '%s' (have serial, direct-send, binary-swap)",
                           name ? name : "(null)");
    if (!job || !job->decomp || !job->cam || !img) return pvr_err_set(err, PVR_EINVAL, "composite: missing argument");
    memset(&c, 0, sizeof c);
    c.job = job;
    c.t = job->t;
    c.img = img;
    c.err = err;
    c.p = pvr_decomp_size(job->decomp);
    c.rank = job->t ? pvr_transport_rank(job->t) : 0;
    if ((job->t ? pvr_transport_size(job->t) : 1) != c.p)
        return pvr_err_set(err, PVR_EINVAL, "composite: decomposition has %d ranks, transport %d", c.p,
                           job->t ? pvr_transport_size(job->t) : 1);
    if (img->width != job->cam->width || img->height != job->cam->height)
        return pvr_err_set(err, PVR_EINVAL, "composite: image and camera sizes differ");
    if (c.p == 1) {
        *piece = img->active;
        return PVR_OK;
    }
    c.order = malloc((size_t)c.p * sizeof *c.order);
    c.pos = malloc((size_t)c.p * sizeof *c.pos);
    if (!c.order || !c.pos) {
        free(c.order);
        free(c.pos);
        return pvr_err_set(err, PVR_ENOMEM, "composite: out of memory");
    }
    pvr_decomp_order(job->decomp, job->cam, job->spacing, job->origin, c.order);
    for (i = 0; i < c.p; i++) c.pos[c.order[i]] = i;
    s = ops->composite(&c, piece);
    free(c.order);
    free(c.pos);
    if (stats) {
        stats->bytes_sent += c.st.bytes_sent;
        stats->bytes_recv += c.st.bytes_recv;
        stats->messages_sent += c.st.messages_sent;
        stats->pixels_composited += c.st.pixels_composited;
    }
    return s;
}

/* --- the final gather -------------------------------------------------------- */

pvr_status pvr_gather_image(pvr_transport *t, pvr_image *img, pvr_rect piece, pvr_image *out,
                            pvr_composite_stats *stats, pvr_err *err)
{
    pvri_comp c;
    unsigned char *sbuf, *all = NULL;
    size_t slen, *lens = NULL, off = 0;
    pvr_rect full = {0, 0, img->width, img->height}, r;
    pvr_status s;
    int p, rank, i;
    if (!img) return pvr_err_set(err, PVR_EINVAL, "gather: no image");
    p = t ? pvr_transport_size(t) : 1;
    rank = t ? pvr_transport_rank(t) : 0;
    piece = pvr_rect_intersect(piece, full);
    if (p == 1) {
        if (out && out != img) {
            pvr_image_clear(out);
            memcpy(out->px, img->px, (size_t)img->width * (size_t)img->height * 4 * sizeof(float));
        }
        if (out) out->active = piece;
        return PVR_OK;
    }
    if (rank == 0 && (!out || out->width != img->width || out->height != img->height))
        return pvr_err_set(err, PVR_EINVAL, "gather: rank 0 needs an output image of the same size");
    memset(&c, 0, sizeof c);
    c.t = t; c.rank = rank; c.p = p; c.img = img; c.err = err;
    slen = pvri_piece_bytes(piece);
    sbuf = malloc(slen);
    if (!sbuf) return pvr_err_set(err, PVR_ENOMEM, "gather: out of memory");
    pvri_piece_pack(img, piece, sbuf);
    if (rank == 0 && !(lens = calloc((size_t)p, sizeof *lens))) {
        free(sbuf);
        return pvr_err_set(err, PVR_ENOMEM, "gather: out of memory");
    }
    s = pvr_gatherv(t, 0, sbuf, slen, rank == 0 ? (void **)&all : NULL, lens);
    if (stats && rank != 0) { stats->bytes_sent += slen; stats->messages_sent++; }
    free(sbuf);
    if (s) {
        free(lens);
        return pvri_comp_fail(&c, s, "gather");
    }
    if (rank == 0) {
        /* Every piece is checked (inside the image, length, no overlap via a
         * coverage mask) before any pixel is copied. */
        unsigned char *mask = calloc((size_t)img->width * (size_t)img->height, 1);
        pvr_image *dst = out;
        pvr_rect act = {0, 0, 0, 0};
        if (!mask) { free(lens); free(all); return pvr_err_set(err, PVR_ENOMEM, "gather: out of memory"); }
        for (i = 0; i < p && !s; i++) {
            int x, y;
            s = pvri_piece_check(&c, i, all + off, lens[i], full, &r);
            if (s) break;
            for (y = r.y0; y < r.y1 && !s; y++)
                for (x = r.x0; x < r.x1; x++) {
                    unsigned char *m = &mask[(size_t)y * (size_t)img->width + (size_t)x];
                    if (*m) {
                        s = pvr_err_set(err, PVR_EPROTO, "gather: piece of rank %d overlaps another at %d,%d", i, x, y);
                        break;
                    }
                    *m = 1;
                }
            off += lens[i];
        }
        if (!s) {
            /* Copy the peers' pieces in (rank 0's own piece, when dst is img,
             * is already in place), then zero what no piece covers: those
             * are stale partial pixels. */
            int x, y;
            off = 0;
            for (i = 0; i < p; i++) {
                size_t row;
                pvri_piece_check(&c, i, all + off, lens[i], full, &r);
                row = (size_t)(r.x1 - r.x0) * 4 * sizeof(float);
                if (!(i == 0 && dst == img))
                    for (y = r.y0; y < r.y1; y++)
                        memcpy(dst->px + 4 * ((size_t)y * (size_t)dst->width + (size_t)r.x0),
                               all + off + PVRI_PIECE_HDR + (size_t)(y - r.y0) * row, row);
                act = pvr_rect_union(act, r);
                off += lens[i];
            }
            for (y = 0; y < dst->height; y++)
                for (x = 0; x < dst->width; x++)
                    if (!mask[(size_t)y * (size_t)dst->width + (size_t)x])
                        memset(dst->px + 4 * ((size_t)y * (size_t)dst->width + (size_t)x), 0, 4 * sizeof(float));
            dst->active = act;
            if (stats) stats->bytes_recv += off;
        }
        free(mask);
    }
    free(lens);
    free(all);
    return s;
}
