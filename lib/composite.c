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

/* --- pieces ----------------------------------------------------------------
 * The wire format is described in composite/composite.h. */

static void put32(unsigned char *b, uint32_t u)
{
    b[0] = (unsigned char)u; b[1] = (unsigned char)(u >> 8); b[2] = (unsigned char)(u >> 16); b[3] = (unsigned char)(u >> 24);
}

static uint32_t get32(const unsigned char *b)
{
    return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24;
}

static int geti32(const unsigned char *b)
{
    uint32_t u = get32(b);
    return u <= 0x7fffffffu ? (int)u : -(int)(~u) - 1;
}

/* A pixel is empty when all four channels are 0 (either sign): the OR of
 * their bits, sign bits dropped, is 0. Integer form, so that a scan over
 * empty pixels is one 16-byte load and test each. */
static int piece_empty(const float *p)
{
    uint32_t u[4];
    memcpy(u, p, sizeof u);
    return ((u[0] | u[1] | u[2] | u[3]) & 0x7fffffffu) == 0;
}
#define PIECE_EMPTY(p) piece_empty(p)

size_t pvri_piece_bytes(pvr_rect r)
{
    if (pvr_rect_empty(r)) return PVRI_PIECE_HDR;
    return PVRI_PIECE_HDR + (size_t)(r.x1 - r.x0) * (size_t)(r.y1 - r.y0) * 4 * sizeof(float);
}

static pvr_rect piece_rect(const unsigned char *buf)
{
    pvr_rect r;
    r.x0 = geti32(buf + 4); r.y0 = geti32(buf + 8); r.x1 = geti32(buf + 12); r.y1 = geti32(buf + 16);
    return r;
}

static void piece_header(unsigned char *buf, uint32_t kind, pvr_rect r)
{
    put32(buf, PVRI_PIECE_MAGIC | kind);
    put32(buf + 4, (uint32_t)r.x0); put32(buf + 8, (uint32_t)r.y0);
    put32(buf + 12, (uint32_t)r.x1); put32(buf + 16, (uint32_t)r.y1);
}

/*
 * Predicts from a few rows (1/32 of them, at least one, spread over the
 * rectangle) whether the sparse form would be at most 90% of the dense
 * one. A dense piece costs only this sample: it reads ~3% of its pixels and
 * writes nothing.
 */
static int piece_sparse_pays(const pvr_image *img, pvr_rect r)
{
    const int w = r.x1 - r.x0, h = r.y1 - r.y0;
    int rows = h / 32, k, x;
    uint64_t sparse = 0, dense = 0;
    if (rows < 1) rows = 1;
    for (k = 0; k < rows; k++) {
        int y = r.y0 + (int)((long long)(2 * k + 1) * h / (2 * rows));
        const float *p = img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0);
        uint64_t ne = 0, runs = 0;
        int in = 0;
        for (x = 0; x < w; x++, p += 4) {
            int full = !PIECE_EMPTY(p);
            ne += (uint64_t)full;
            runs += (uint64_t)(full & !in);
            in = full;
        }
        sparse += 4 + 8 * runs + 16 * ne;
        dense += 16 * (uint64_t)w;
    }
    return sparse * 10 <= dense * 9;
}

/* Sparse form of img inside r (non-empty) into buf; returns its length, or
 * 0 as soon as it would reach limit (the dense size). One pass: each run is
 * found by scanning and copied with one memcpy. */
static size_t piece_pack_sparse(const pvr_image *img, pvr_rect r, unsigned char *buf, size_t limit, uint64_t *pixels)
{
    const int w = r.x1 - r.x0;
    size_t n = PVRI_PIECE_HDR;
    uint64_t px = 0;
    int y;
    piece_header(buf, PVRI_PIECE_SPARSE, r);
    for (y = r.y0; y < r.y1; y++) {
        const float *row = img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0);
        unsigned char *cnt = buf + n;
        uint32_t nr = 0;
        int x = 0;
        if (n + 4 >= limit) return 0;
        n += 4;
        while (x < w) {
            int s;
            size_t bytes;
            while (x < w && PIECE_EMPTY(row + 4 * x)) x++;
            if (x == w) break;
            s = x;
            while (x < w && !PIECE_EMPTY(row + 4 * x)) x++;
            bytes = (size_t)(x - s) * 4 * sizeof(float);
            if (n + 8 + bytes >= limit) return 0;
            put32(buf + n, (uint32_t)s);
            put32(buf + n + 4, (uint32_t)(x - s));
            memcpy(buf + n + 8, row + 4 * s, bytes);
            n += 8 + bytes;
            px += (uint64_t)(x - s);
            nr++;
        }
        put32(cnt, nr);
    }
    *pixels = px;
    return n;
}

size_t pvri_piece_pack(const pvr_image *img, pvr_rect r, int allow_sparse, unsigned char *buf, uint64_t *pixels,
                       int *sparse)
{
    size_t dense = pvri_piece_bytes(r), row, n;
    uint64_t px = 0;
    int y;
    if (sparse) *sparse = 0;
    if (pvr_rect_empty(r)) {
        r.x0 = r.y0 = r.x1 = r.y1 = 0;
        piece_header(buf, PVRI_PIECE_DENSE, r);
        if (pixels) *pixels = 0;
        return PVRI_PIECE_HDR;
    }
    if (allow_sparse && piece_sparse_pays(img, r) && (n = piece_pack_sparse(img, r, buf, dense, &px)) != 0) {
        if (pixels) *pixels = px;
        if (sparse) *sparse = 1;
        return n;
    }
    piece_header(buf, PVRI_PIECE_DENSE, r);
    buf += PVRI_PIECE_HDR;
    row = (size_t)(r.x1 - r.x0) * 4 * sizeof(float);
    for (y = r.y0; y < r.y1; y++, buf += row)
        memcpy(buf, img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0), row);
    if (pixels) *pixels = (uint64_t)(r.x1 - r.x0) * (uint64_t)(r.y1 - r.y0);
    return dense;
}

pvr_status pvri_piece_validate(const unsigned char *buf, size_t len, pvr_rect region, int peer, pvr_rect *out,
                               pvr_err *err)
{
    pvr_rect r;
    uint32_t fmt, kind;
    size_t pos, w;
    int y;
    if (!buf && len) return pvr_err_set(err, PVR_EINVAL, "composite: no piece buffer");
    if (len < PVRI_PIECE_HDR)
        return pvr_err_set(err, PVR_EPROTO, "composite: %zu-byte piece from rank %d is shorter than its header",
                           len, peer);
    fmt = get32(buf);
    kind = fmt & 0xffffu;
    if ((fmt & 0xffff0000u) != PVRI_PIECE_MAGIC || (kind != PVRI_PIECE_DENSE && kind != PVRI_PIECE_SPARSE))
        return pvr_err_set(err, PVR_EPROTO, "composite: piece from rank %d has an unknown format word 0x%08lx", peer,
                           (unsigned long)fmt);
    r = piece_rect(buf);
    if (!pvr_rect_empty(r) && (r.x0 < region.x0 || r.y0 < region.y0 || r.x1 > region.x1 || r.y1 > region.y1))
        return pvr_err_set(err, PVR_EPROTO,
                           "composite: piece [%d,%d)x[%d,%d) from rank %d lies outside its region [%d,%d)x[%d,%d)",
                           r.x0, r.x1, r.y0, r.y1, peer, region.x0, region.x1, region.y0, region.y1);
    if (pvr_rect_empty(r)) r.x0 = r.y0 = r.x1 = r.y1 = 0;
    if (kind == PVRI_PIECE_DENSE) {
        if (len != pvri_piece_bytes(r))
            return pvr_err_set(err, PVR_EPROTO,
                               "composite: dense piece from rank %d has %zu bytes, its header says %zu", peer, len,
                               pvri_piece_bytes(r));
        *out = r;
        return PVR_OK;
    }
    if (pvr_rect_empty(r))
        return pvr_err_set(err, PVR_EPROTO, "composite: sparse piece from rank %d has an empty rectangle", peer);
    /* Walk the run table; every read is bounded by what is left of len. */
    w = (size_t)(r.x1 - r.x0);
    pos = PVRI_PIECE_HDR;
    for (y = r.y0; y < r.y1; y++) {
        uint32_t nr, i;
        size_t end = 0;
        if (len - pos < 4)
            return pvr_err_set(err, PVR_EPROTO, "composite: sparse piece from rank %d ends before the run count of row %d",
                               peer, y);
        nr = get32(buf + pos);
        pos += 4;
        if (nr > (w + 1) / 2)
            return pvr_err_set(err, PVR_EPROTO,
                               "composite: sparse piece from rank %d: row %d has %lu runs, more than its %zu pixels allow",
                               peer, y, (unsigned long)nr, w);
        for (i = 0; i < nr; i++) {
            size_t s, l;
            if (len - pos < 8)
                return pvr_err_set(err, PVR_EPROTO, "composite: sparse piece from rank %d ends inside run %lu of row %d",
                                   peer, (unsigned long)i, y);
            s = get32(buf + pos);
            l = get32(buf + pos + 4);
            pos += 8;
            if (l == 0)
                return pvr_err_set(err, PVR_EPROTO, "composite: sparse piece from rank %d: run %lu of row %d is empty",
                                   peer, (unsigned long)i, y);
            if (s > w || l > w - s)
                return pvr_err_set(err, PVR_EPROTO,
                                   "composite: sparse piece from rank %d: run %lu of row %d [%zu,+%zu) leaves the %zu-pixel row",
                                   peer, (unsigned long)i, y, s, l, w);
            if (i > 0 && s <= end)
                return pvr_err_set(err, PVR_EPROTO,
                                   "composite: sparse piece from rank %d: run %lu of row %d starts at %zu, not after the "
                                   "previous run's end %zu: runs must be sorted, apart and not overlap",
                                   peer, (unsigned long)i, y, s, end);
            if ((len - pos) / (4 * sizeof(float)) < l)
                return pvr_err_set(err, PVR_EPROTO,
                                   "composite: sparse piece from rank %d: run %lu of row %d needs %zu pixels, %zu bytes are left",
                                   peer, (unsigned long)i, y, l, len - pos);
            pos += l * 4 * sizeof(float);
            end = s + l;
        }
    }
    if (pos != len)
        return pvr_err_set(err, PVR_EPROTO, "composite: sparse piece from rank %d has %zu bytes, its runs account for %zu",
                           peer, len, pos);
    *out = r;
    return PVR_OK;
}

const float *pvri_comp_peer_pixels(pvri_comp *c, int peer)
{
    size_t need;
    if (!c || !c->img || !c->t || !(pvr_transport_caps(c->t) & PVR_CAP_LOADSTORE)) return NULL;
    need = (size_t)c->img->width * (size_t)c->img->height * 4 * sizeof(float);
    if (pvr_transport_window_len(c->t) < need) return NULL;
    if (peer == c->rank) return NULL; /* our own pieces never come in place */
    return (const float *)pvr_transport_peer_window(c->t, peer);
}

pvr_status pvri_piece_check(pvri_comp *c, int peer, const unsigned char *buf, size_t len, pvr_rect region,
                            pvr_rect *out)
{
    if (c && buf && len == PVRI_PIECE_HDR && get32(buf) == (PVRI_PIECE_MAGIC | PVRI_PIECE_WINDOW)) {
        pvr_rect r = piece_rect(buf);
        if (pvr_rect_empty(r) || r.x0 < region.x0 || r.y0 < region.y0 || r.x1 > region.x1 || r.y1 > region.y1)
            return pvr_err_set(c->err, PVR_EPROTO,
                               "composite: in-place piece [%d,%d)x[%d,%d) from rank %d is empty or lies outside its "
                               "region [%d,%d)x[%d,%d)",
                               r.x0, r.x1, r.y0, r.y1, peer, region.x0, region.x1, region.y0, region.y1);
        if (!pvri_comp_peer_pixels(c, peer))
            return pvr_err_set(c->err, PVR_EPROTO,
                               "composite: rank %d sent an in-place piece, but no shared image of this size of it is "
                               "mapped here",
                               peer);
        if (c->done_to) c->done_to[peer] = 1;
        *out = r;
        return PVR_OK;
    }
    return pvri_piece_validate(buf, len, region, peer, out, c ? c->err : NULL);
}

static int piece_in_place(const unsigned char *buf)
{
    return get32(buf) == (PVRI_PIECE_MAGIC | PVRI_PIECE_WINDOW);
}

static void piece_blend_px(float *d, const float *s, int n, int front)
{
    int x;
    if (front) {
        for (x = 0; x < n; x++, d += 4, s += 4) {
            float t = 1.0f - s[3];
            d[0] = s[0] + t * d[0]; d[1] = s[1] + t * d[1]; d[2] = s[2] + t * d[2]; d[3] = s[3] + t * d[3];
        }
    } else {
        for (x = 0; x < n; x++, d += 4, s += 4) {
            float t = 1.0f - d[3];
            d[0] += t * s[0]; d[1] += t * s[1]; d[2] += t * s[2]; d[3] += t * s[3];
        }
    }
}

/* Rectangle r of img from src: src holds r's first pixel, its rows
 * src_row floats apart (a dense piece: 4 (x1 - x0); a peer's image of the
 * same size read in place: 4 width). Blended ("front": src over img) or
 * copied. */
static void rect_blend(pvr_image *img, pvr_rect r, const float *src, size_t src_row, int front)
{
    for (int y = r.y0; y < r.y1; y++, src += src_row)
        piece_blend_px(img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0), src, r.x1 - r.x0, front);
}

static void rect_copy(pvr_image *img, pvr_rect r, const float *src, size_t src_row)
{
    for (int y = r.y0; y < r.y1; y++, src += src_row)
        memcpy(img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0), src,
               (size_t)(r.x1 - r.x0) * 4 * sizeof(float));
}

/* Where rectangle r starts in an image of img's size. */
static const float *rect_start(const pvr_image *img, pvr_rect r, const float *px)
{
    return px + 4 * ((size_t)r.y0 * (size_t)img->width + (size_t)r.x0);
}

uint64_t pvri_piece_blend(pvr_image *img, pvr_rect r, const unsigned char *buf, int front)
{
    const unsigned char *p = buf + PVRI_PIECE_HDR;
    uint64_t n = 0;
    int y;
    if (pvr_rect_empty(r)) return 0;
    if ((get32(buf) & 0xffffu) == PVRI_PIECE_DENSE) {
        rect_blend(img, r, (const float *)(const void *)p, 4 * (size_t)(r.x1 - r.x0), front);
        n = (uint64_t)(r.x1 - r.x0) * (uint64_t)(r.y1 - r.y0);
    } else {
        for (y = r.y0; y < r.y1; y++) {
            float *d = img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0);
            uint32_t nr = get32(p), i;
            p += 4;
            for (i = 0; i < nr; i++) {
                uint32_t s = get32(p), l = get32(p + 4);
                piece_blend_px(d + 4 * (size_t)s, (const float *)(const void *)(p + 8), (int)l, front);
                p += 8 + (size_t)l * 4 * sizeof(float);
                n += l;
            }
        }
    }
    img->active = pvr_rect_union(img->active, r);
    return n;
}

uint64_t pvri_comp_blend(pvri_comp *c, int peer, pvr_rect r, const unsigned char *buf, int front)
{
    pvr_image *img = c->img;
    uint64_t n;
    if (pvr_rect_empty(r) || !piece_in_place(buf)) return pvri_piece_blend(img, r, buf, front);
    /* the peer's pixels: checked mapped by pvri_piece_check */
    rect_blend(img, r, rect_start(img, r, pvri_comp_peer_pixels(c, peer)), 4 * (size_t)img->width, front);
    img->active = pvr_rect_union(img->active, r);
    n = (uint64_t)(r.x1 - r.x0) * (uint64_t)(r.y1 - r.y0);
    c->st.bytes_in_place += n * 4 * sizeof(float);
    return n;
}

void pvri_piece_copy(pvr_image *img, pvr_rect r, const unsigned char *buf)
{
    const unsigned char *p = buf + PVRI_PIECE_HDR;
    const size_t row = (size_t)(r.x1 - r.x0) * 4 * sizeof(float);
    int y;
    if (pvr_rect_empty(r)) return;
    if ((get32(buf) & 0xffffu) == PVRI_PIECE_DENSE) {
        rect_copy(img, r, (const float *)(const void *)p, 4 * (size_t)(r.x1 - r.x0));
        return;
    }
    for (y = r.y0; y < r.y1; y++) { /* sparse: zeros between the runs */
        float *d = img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0);
        uint32_t nr = get32(p), i, x = 0;
        p += 4;
        for (i = 0; i < nr; i++) {
            uint32_t s = get32(p), l = get32(p + 4);
            memset(d + 4 * (size_t)x, 0, (size_t)(s - x) * 4 * sizeof(float));
            memcpy(d + 4 * (size_t)s, p + 8, (size_t)l * 4 * sizeof(float));
            p += 8 + (size_t)l * 4 * sizeof(float);
            x = s + l;
        }
        memset(d + 4 * (size_t)x, 0, row - (size_t)x * 4 * sizeof(float));
    }
}

void *pvri_scratch_get(pvr_scratch *s, int slot, size_t n)
{
    if (!s || slot < 0 || slot >= PVR_SCRATCH_SLOTS) return NULL;
    if (n == 0) n = 1;
    if (s->cap[slot] < n) {
        free(s->buf[slot]);
        s->buf[slot] = malloc(n);
        s->cap[slot] = s->buf[slot] ? n : 0;
    }
    return s->buf[slot];
}

void pvr_scratch_free(pvr_scratch *s)
{
    int i;
    if (!s) return;
    for (i = 0; i < PVR_SCRATCH_SLOTS; i++) {
        free(s->buf[i]);
        s->buf[i] = NULL;
        s->cap[i] = 0;
    }
}

pvr_status pvri_comp_fail(pvri_comp *c, pvr_status s, const char *what)
{
    return pvr_err_set(c->err, s, "composite: %s on rank %d: %s", what, c->rank,
                       c->t && pvr_transport_errmsg(c->t)[0] ? pvr_transport_errmsg(c->t) : pvr_strerror(s));
}

/* A piece of r goes in place: our image is our window on a load/store
 * transport. Also when it would pay off sparse: reading the dense
 * rectangle in place (one read) beat packing runs and passing them through
 * the shm rings (three copies) at every emptiness measured, 50% to 90%
 * empty rows at p = 2 and 4 (pvr-bench composite --modes sparse,dense). */
static int comp_offers_in_place(pvri_comp *c, pvr_rect r)
{
    const pvr_image *img = c->img;
    return img->shared && img->shared == c->t && !pvr_rect_empty(r) && !(c->flags & PVR_COMPOSITE_COPY) &&
           (pvr_transport_caps(c->t) & PVR_CAP_LOADSTORE) &&
           pvr_transport_peer_window(c->t, c->rank) == (void *)img->px;
}

/* The piece of r to send: its rectangle alone when it goes in place, else
 * packed (sparse when allowed and smaller). Returns the bytes in buf;
 * *in_place, *px and *sparse say which and what it carries. */
static size_t comp_piece_out(pvri_comp *c, pvr_rect r, unsigned char *buf, int *in_place, uint64_t *px, int *sparse)
{
    *in_place = comp_offers_in_place(c, r);
    if (*in_place) {
        piece_header(buf, PVRI_PIECE_WINDOW, r);
        *px = (uint64_t)(r.x1 - r.x0) * (uint64_t)(r.y1 - r.y0);
        *sparse = 0;
        return PVRI_PIECE_HDR;
    }
    return pvri_piece_pack(c->img, r, !(c->flags & PVR_COMPOSITE_DENSE), buf, px, sparse);
}

pvr_status pvri_comp_sendrecv(pvri_comp *c, int dst, pvr_rect send_r, int src, int tag, unsigned char *sbuf,
                              unsigned char *rbuf, size_t rcap, size_t *rlen)
{
    size_t slen = 0;
    pvr_status s;
    if (dst >= 0) {
        uint64_t px;
        int sparse, in_place;
        slen = comp_piece_out(c, send_r, sbuf, &in_place, &px, &sparse);
        if (in_place && c->done_from) c->done_from[dst] = 1;
        c->st.bytes_sent += slen;
        c->st.pixels_sent += px;
        c->st.sparse_pieces += (uint64_t)sparse;
        c->st.messages_sent++;
    }
    s = pvr_sendrecv(c->t, dst, tag, sbuf, slen, src, tag, rbuf, rcap, rlen);
    if (s) return pvri_comp_fail(c, s, "exchange");
    if (src >= 0) c->st.bytes_recv += *rlen;
    return PVR_OK;
}

/* --- the entry point ------------------------------------------------------- */

/* In-place pieces: tell every rank whose image we read that we are done,
 * then wait until every rank that may read ours says so (the DONEs are
 * small messages, sent before any is awaited, so no cycle can block). */
static pvr_status comp_release(pvri_comp *c)
{
    pvr_status s = PVR_OK;
    int r;
    for (r = 0; r < c->p && !s; r++)
        if (c->done_to[r]) s = pvr_send(c->t, r, PVRI_TAG_DONE, NULL, 0);
    for (r = 0; r < c->p && !s; r++) {
        size_t len = 0;
        if (c->done_from[r]) s = pvr_recv(c->t, r, PVRI_TAG_DONE, NULL, 0, &len);
    }
    return s ? pvri_comp_fail(c, s, "in-place release") : PVR_OK;
}

pvr_status pvr_image_create_shared(pvr_transport *t, int width, int height, pvr_image **out)
{
    pvr_image *img;
    void *base = NULL;
    size_t n;
    pvr_status s;
    if (!out) return PVR_EINVAL;
    *out = NULL;
    if (!t || width < 1 || height < 1 || width > 65536 || height > 65536) return PVR_EINVAL;
    if (!(pvr_transport_caps(t) & PVR_CAP_LOADSTORE)) return PVR_ENOTSUP;
    if (pvr_transport_window_len(t)) return PVR_ESTATE;
    if (!pvri_mul_size((size_t)width * (size_t)height, 4 * sizeof(float), &n)) return PVR_EOVERFLOW;
    if (!(img = calloc(1, sizeof *img))) return PVR_ENOMEM;
    if ((s = pvr_transport_expose(t, n, &base)) != PVR_OK) {
        free(img);
        return s;
    }
    img->width = width;
    img->height = height;
    img->px = base; /* zero-filled by the backend */
    img->shared = t;
    *out = img;
    return PVR_OK;
}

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
    if (job->flags & ~PVR_COMPOSITE_FLAGS_ALL)
        return pvr_err_set(err, PVR_EINVAL, "composite: unknown flags 0x%x in the job", job->flags & ~PVR_COMPOSITE_FLAGS_ALL);
    memset(&c, 0, sizeof c);
    c.job = job;
    c.t = job->t;
    c.img = img;
    c.err = err;
    c.flags = job->flags;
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
    c.done_to = calloc(2 * (size_t)c.p, 1);
    if (!c.order || !c.pos || !c.done_to) {
        free(c.order);
        free(c.pos);
        free(c.done_to);
        return pvr_err_set(err, PVR_ENOMEM, "composite: out of memory");
    }
    c.done_from = c.done_to + c.p;
    pvr_decomp_order(job->decomp, job->cam, job->spacing, job->origin, c.order);
    for (i = 0; i < c.p; i++) c.pos[c.order[i]] = i;
    c.scratch = job->scratch ? job->scratch : &c.own_scratch;
    s = ops->composite(&c, piece);
    if (!s) s = comp_release(&c);
    pvr_scratch_free(&c.own_scratch);
    free(c.order);
    free(c.pos);
    free(c.done_to);
    if (stats) {
        stats->bytes_sent += c.st.bytes_sent;
        stats->bytes_recv += c.st.bytes_recv;
        stats->messages_sent += c.st.messages_sent;
        stats->pixels_composited += c.st.pixels_composited;
        stats->pixels_sent += c.st.pixels_sent;
        stats->sparse_pieces += c.st.sparse_pieces;
        stats->bytes_in_place += c.st.bytes_in_place;
    }
    return s;
}

/* --- the final gather -------------------------------------------------------- */

pvr_status pvr_gather_image(pvr_transport *t, pvr_image *img, pvr_rect piece, pvr_image *out,
                            pvr_composite_stats *stats, pvr_err *err)
{
    return pvr_gather_image_ex(t, img, piece, 0, out, stats, err);
}

/* Zeroes every pixel of out outside the n disjoint rectangles rs, row by
 * row (xs: room for 2n ints): the gather writes each pixel once. */
static void gather_clear_rest(pvr_image *out, const pvr_rect *rs, int n, int *xs)
{
    int y, i, k;
    for (y = 0; y < out->height; y++) {
        float *row = out->px + 4 * (size_t)y * (size_t)out->width;
        int m = 0, x = 0;
        for (i = 0; i < n; i++) {
            if (pvr_rect_empty(rs[i]) || y < rs[i].y0 || y >= rs[i].y1) continue;
            /* insertion by x0 (pieces are few) */
            for (k = m; k > 0 && xs[2 * (k - 1)] > rs[i].x0; k--) {
                xs[2 * k] = xs[2 * (k - 1)];
                xs[2 * k + 1] = xs[2 * (k - 1) + 1];
            }
            xs[2 * k] = rs[i].x0;
            xs[2 * k + 1] = rs[i].x1;
            m++;
        }
        for (k = 0; k < m; k++) {
            if (xs[2 * k] > x) memset(row + 4 * (size_t)x, 0, (size_t)(xs[2 * k] - x) * 4 * sizeof(float));
            x = xs[2 * k + 1];
        }
        if (out->width > x) memset(row + 4 * (size_t)x, 0, (size_t)(out->width - x) * 4 * sizeof(float));
    }
}

static pvr_status gather_image(pvr_transport *t, pvr_image *img, pvr_rect piece, unsigned flags, pvr_scratch *scratch,
                               pvr_image *out, pvr_composite_stats *stats, pvr_err *err);

pvr_status pvr_gather_image_ex(pvr_transport *t, pvr_image *img, pvr_rect piece, unsigned flags, pvr_image *out,
                               pvr_composite_stats *stats, pvr_err *err)
{
    pvr_scratch own;
    pvr_status s;
    memset(&own, 0, sizeof own);
    s = gather_image(t, img, piece, flags, &own, out, stats, err);
    pvr_scratch_free(&own);
    return s;
}

pvr_status pvr_gather_image_job(const pvr_composite_job *job, pvr_image *img, pvr_rect piece, pvr_image *out,
                                pvr_composite_stats *stats, pvr_err *err)
{
    pvr_scratch own;
    pvr_status s;
    if (!job) return pvr_err_set(err, PVR_EINVAL, "gather: no job");
    if (job->scratch) return gather_image(job->t, img, piece, job->flags, job->scratch, out, stats, err);
    memset(&own, 0, sizeof own);
    s = gather_image(job->t, img, piece, job->flags, &own, out, stats, err);
    pvr_scratch_free(&own);
    return s;
}

static pvr_status gather_image(pvr_transport *t, pvr_image *img, pvr_rect piece, unsigned flags, pvr_scratch *scratch,
                               pvr_image *out, pvr_composite_stats *stats, pvr_err *err)
{
    pvri_comp c;
    unsigned char *sbuf, *all = NULL;
    size_t slen, *lens = NULL, off = 0;
    pvr_rect full;
    pvr_status s, bad = PVR_OK;
    uint64_t px = 0;
    int p, rank, i, sparse = 0, in_place_piece;
    if (!img) return pvr_err_set(err, PVR_EINVAL, "gather: no image");
    if (flags & ~PVR_COMPOSITE_FLAGS_ALL)
        return pvr_err_set(err, PVR_EINVAL, "gather: unknown flags 0x%x", flags & ~PVR_COMPOSITE_FLAGS_ALL);
    full.x0 = full.y0 = 0; full.x1 = img->width; full.y1 = img->height;
    p = t ? pvr_transport_size(t) : 1;
    rank = t ? pvr_transport_rank(t) : 0;
    piece = pvr_rect_intersect(piece, full);
    if (p == 1) {
        if (out && (out->width != img->width || out->height != img->height))
            return pvr_err_set(err, PVR_EINVAL, "gather: the output image differs in size");
        if (out && out != img) {
            pvr_image_clear(out);
            memcpy(out->px, img->px, (size_t)img->width * (size_t)img->height * 4 * sizeof(float));
        }
        if (out) out->active = piece;
        return PVR_OK;
    }
    /* A failure of one rank alone (rank 0's output, memory) does not return
     * at once: the rank still takes part, so that the others hear of it
     * from the verdict instead of waiting for this rank until their
     * timeout. */
    if (rank == 0 && (!out || out->width != img->width || out->height != img->height))
        bad = pvr_err_set(err, PVR_EINVAL, "gather: rank 0 needs an output image of the same size");
    memset(&c, 0, sizeof c);
    c.t = t; c.rank = rank; c.p = p; c.img = img; c.err = err; c.flags = flags;
    if (rank == 0) {
        /* Rank 0's own piece never travels: an empty block, its rectangle
         * known here. */
        slen = 0;
        sbuf = NULL;
    } else if (!(sbuf = pvri_scratch_get(scratch, 2, pvri_piece_bytes(piece)))) {
        bad = pvr_err_set(err, PVR_ENOMEM, "gather: out of memory");
        slen = 0; /* an empty block: rank 0 rejects it, and says so */
    } else {
        slen = comp_piece_out(&c, piece, sbuf, &in_place_piece, &px, &sparse);
    }
    if (rank == 0 && !(lens = calloc((size_t)p, sizeof *lens))) return pvr_err_set(err, PVR_ENOMEM, "gather: out of memory");
    s = pvr_gatherv(t, 0, sbuf, slen, rank == 0 ? (void **)&all : NULL, lens);
    if (stats && rank != 0) {
        stats->bytes_sent += slen;
        stats->messages_sent++;
        stats->pixels_sent += px;
        stats->sparse_pieces += (uint64_t)sparse;
    }
    if (s) {
        free(lens);
        free(all);
        return pvri_comp_fail(&c, s, "gather");
    }
    s = bad;
    if (rank == 0 && !s) {
        /* Every piece is checked (inside the image, format and length, and
         * no two rectangles overlapping: strategies own disjoint pieces)
         * before any pixel is copied. Then the pixels outside every piece
         * are cleared and each piece copied in, rank 0's own straight from
         * img (nothing when out is img) and in-place pieces straight from
         * the peer's shared image: every final pixel is written once. */
        pvr_rect *rs = malloc((size_t)p * sizeof *rs), act = {0, 0, 0, 0};
        int *xs = malloc(2 * (size_t)p * sizeof *xs), j;
        if (!rs || !xs) s = pvr_err_set(err, PVR_ENOMEM, "gather: out of memory");
        for (i = 0; i < p && !s; i++) {
            if (i == 0) {
                rs[0] = piece;
            } else if (lens[i] % 4 || off % 4) { /* pixels are read in place as floats */
                s = pvr_err_set(err, PVR_EPROTO, "gather: the %zu-byte piece of rank %d is not a whole number of words",
                                lens[i], i);
                break;
            } else {
                s = pvri_piece_check(&c, i, all + off, lens[i], full, &rs[i]);
            }
            for (j = 0; j < i && !s; j++)
                if (!pvr_rect_empty(rs[i]) && !pvr_rect_empty(rs[j]) && !pvr_rect_empty(pvr_rect_intersect(rs[i], rs[j])))
                    s = pvr_err_set(err, PVR_EPROTO, "gather: piece [%d,%d)x[%d,%d) of rank %d overlaps rank %d's",
                                    rs[i].x0, rs[i].x1, rs[i].y0, rs[i].y1, i, j);
            off += lens[i];
        }
        if (!s) {
            gather_clear_rest(out, rs, p, xs);
            off = 0;
            for (i = 0; i < p; i++) {
                if (i == 0) {
                    if (out != img) rect_copy(out, rs[0], rect_start(out, rs[0], img->px), 4 * (size_t)out->width);
                } else if (lens[i] == PVRI_PIECE_HDR && piece_in_place(all + off)) {
                    rect_copy(out, rs[i], rect_start(out, rs[i], pvri_comp_peer_pixels(&c, i)),
                              4 * (size_t)out->width);
                    if (stats) stats->bytes_in_place += pvri_piece_bytes(rs[i]) - PVRI_PIECE_HDR;
                } else {
                    pvri_piece_copy(out, rs[i], all + off);
                }
                act = pvr_rect_union(act, rs[i]);
                off += lens[i];
            }
            out->active = act;
            if (stats) stats->bytes_recv += off;
        }
        free(rs);
        free(xs);
    }
    /* The verdict, on every path: rank 0 tells whether it accepted every
     * piece and holds the final image, so no rank returns OK for a frame
     * rank 0 could not finish (a sent piece alone proves nothing). It is
     * also the release of the in-place pieces: nobody reads a shared image
     * after it. A rank whose transport failed cannot hear it and keeps its
     * own error; rank 0 with a failed transport cannot send it, and the
     * others fail when its absence becomes known (the peer is lost, or the
     * timeout). */
    {
        unsigned char ok = s ? 1 : 0;
        pvr_status bs = pvr_bcast(t, 0, &ok, 1);
        if (bs && !s) s = pvri_comp_fail(&c, bs, "gather verdict");
        if (!s && ok) s = pvr_err_set(err, PVR_EPROTO, "gather: rank 0 could not complete the image (see its error)");
    }
    free(lens);
    free(all);
    return s;
}
