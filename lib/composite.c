/*
 * composite.c - the compositor registry, the wire format of image pieces,
 * and the final tree gather of pieces to rank 0.
 */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "composite/composite.h"

/* "auto": the strategy the cost model picks for this p and image
 * (model.c, with its default network); resolved in pvr_composite. */
static pvr_status auto_composite(pvri_comp *c, pvr_rect *piece)
{
    (void)c;
    (void)piece;
    return PVR_ESTATE; /* never called: pvr_composite runs the chosen one */
}
static const pvri_compositor_ops pvri_auto_ops = {.name = "auto", .needs_caps = PVR_CAP_TWO_SIDED,
                                                  .composite = auto_composite};

/* The strategies: one row each. Names (pvr_compositor_names), codes and
 * the messages' lists are made from this table. */
static const pvri_compositor_ops *const comp_table[] = {&pvri_serial_ops, &pvri_direct_ops, &pvri_bswap_ops,
                                                        &pvri_radixk_ops, &pvri_auto_ops, NULL};
#define COMP_N (sizeof comp_table / sizeof comp_table[0] - 1)
static const char *comp_names[COMP_N + 1];
static char comp_list[256];
static pthread_once_t comp_once = PTHREAD_ONCE_INIT;

static void comp_init(void)
{
    size_t i, n = 0;
    for (i = 0; i < COMP_N; i++) {
        const pvri_compositor_ops *o = comp_table[i];
        int w;
        comp_names[i] = o->name;
        w = snprintf(comp_list + n, sizeof comp_list - n, "%s%s", i ? ", " : "", o->name);
        if (w > 0 && (size_t)w < sizeof comp_list - n) n += (size_t)w;
        if (o->params) { /* "radix-k:K, radix-k:AxB..." */
            const char *p = o->params;
            while (*p) {
                size_t len = strcspn(p, ",");
                w = snprintf(comp_list + n, sizeof comp_list - n, ", %s:%.*s", o->name, (int)len, p);
                if (w > 0 && (size_t)w < sizeof comp_list - n) n += (size_t)w;
                p += len;
                while (*p == ',' || *p == ' ') p++;
            }
        }
    }
    comp_names[COMP_N] = NULL;
}

const char *const *pvr_compositor_names(void)
{
    pthread_once(&comp_once, comp_init);
    return comp_names;
}

const char *pvri_compositor_list(void)
{
    pthread_once(&comp_once, comp_init);
    return comp_list;
}

/* "name" or, for radix-k, "name:PARAM" with a well-formed PARAM (*param
 * gets it, else NULL). */
static const pvri_compositor_ops *comp_find_param(const char *name, const char **param)
{
    int i;
    *param = NULL;
    for (i = 0; name && comp_table[i]; i++) {
        size_t n = strlen(comp_table[i]->name);
        if (strcmp(comp_table[i]->name, name) == 0) return comp_table[i];
        if (comp_table[i] == &pvri_radixk_ops && strncmp(name, comp_table[i]->name, n) == 0 && name[n] == ':' &&
            name[n + 1]) {
            int target, k[32], m;
            if (pvri_radixk_parse(name + n + 1, &target, k, &m)) return NULL;
            *param = name + n + 1;
            return comp_table[i];
        }
    }
    return NULL;
}

int pvri_compositor_code(const char *name)
{
    const char *param;
    const pvri_compositor_ops *ops = comp_find_param(name, &param);
    int i, target, k[32], m;
    if (!ops) return -1;
    for (i = 0; comp_table[i] != ops; i++) continue;
    if (!param) return i;
    if (pvri_radixk_parse(param, &target, k, &m) || m) return -1; /* AxB..: not in a code */
    return i + PVRI_COMP_CODE_PARAM * target;
}

const char *pvri_compositor_decode(int code, char *buf, size_t n)
{
    int i = code % PVRI_COMP_CODE_PARAM, k = code / PVRI_COMP_CODE_PARAM, nt;
    for (nt = 0; comp_table[nt]; nt++) continue;
    if (code < 0 || i >= nt || (k && comp_table[i] != &pvri_radixk_ops) || (k && k < 2) || k > (1 << 20)) return NULL;
    if (!k) return comp_table[i]->name;
    snprintf(buf, n, "%s:%d", comp_table[i]->name, k);
    return buf;
}

static const pvri_compositor_ops *comp_find(const char *name)
{
    const char *param;
    return comp_find_param(name, &param);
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
    uint64_t u[2];
    memcpy(u, p, sizeof u);
    return ((u[0] | u[1]) & UINT64_C(0x7fffffff7fffffff)) == 0;
}
#define PIECE_EMPTY(p) piece_empty(p)

/* --- wire formats (composite/composite.h) ----------------------------------- */

static unsigned wire_of_flags(unsigned flags)
{
    return flags & PVR_COMPOSITE_WIRE_F16 ? PVRI_PIECE_F16 : flags & PVR_COMPOSITE_WIRE_U8 ? PVRI_PIECE_U8 : 0;
}

size_t pvri_wire_px_bytes(unsigned wire)
{
    return wire == PVRI_PIECE_F16 ? 8 : wire == PVRI_PIECE_U8 ? 4 : 16;
}

/* float -> binary16, round to nearest even (overflow to infinity, NaN kept). */
static uint16_t f32_to_f16(float f)
{
    uint32_t x, a, sign, h;
    memcpy(&x, &f, sizeof x);
    sign = (x >> 16) & 0x8000u;
    a = x & 0x7fffffffu;
    if (a >= 0x38800000u && a < 0x477ff000u) { /* a normal half: the common case */
        uint32_t r = a + 0x0fffu + ((a >> 13) & 1u);
        return (uint16_t)(sign | ((r >> 13) - (112u << 10)));
    }
    if (a >= 0x7f800000u) return (uint16_t)(sign | 0x7c00u | (a > 0x7f800000u ? 0x200u : 0u));
    if (a >= 0x477ff000u) return (uint16_t)(sign | 0x7c00u);
    if (a < 0x33000000u) return (uint16_t)sign; /* below half the smallest subnormal */
    {                                           /* a subnormal half */
        uint32_t m = (a & 0x7fffffu) | 0x800000u, shift = 126u - (a >> 23), rem, mid;
        h = m >> shift;
        rem = m & ((1u << shift) - 1u);
        mid = 1u << (shift - 1u);
        if (rem > mid || (rem == mid && (h & 1u))) h++;
        return (uint16_t)(sign | h);
    }
}

static float f16_to_f32(uint16_t h)
{
    uint32_t sign = (uint32_t)(h & 0x8000u) << 16, e = (h >> 10) & 0x1fu, m = h & 0x3ffu, x;
    float f;
    if (e == 0) {
        f = (float)m * 5.9604644775390625e-8f; /* m 2^-24 */
        return sign ? -f : f;
    }
    x = e == 31 ? sign | 0x7f800000u | (m << 13) : sign | ((e + 112u) << 23) | (m << 13);
    memcpy(&f, &x, sizeof f);
    return f;
}

static unsigned char f32_to_u8(float f)
{
    float v = f * 255.0f + 0.5f;
    return !(v > 0.0f) ? 0 : v >= 255.0f ? 255 : (unsigned char)v;
}

/* n pixels (4 channels each) from float into the wire format at dst. */
static void wire_encode(unsigned char *dst, const float *src, size_t n, unsigned wire)
{
    size_t i;
    if (wire == PVRI_PIECE_F16) {
        for (i = 0; i < 4 * n; i++) {
            uint16_t h = f32_to_f16(src[i]);
            dst[2 * i] = (unsigned char)h;
            dst[2 * i + 1] = (unsigned char)(h >> 8);
        }
    } else if (wire == PVRI_PIECE_U8) {
        for (i = 0; i < 4 * n; i++) dst[i] = f32_to_u8(src[i]);
    } else {
        memcpy(dst, src, n * 4 * sizeof(float));
    }
}

/* n pixels from the wire format into floats. */
static void wire_decode(float *dst, const unsigned char *src, size_t n, unsigned wire)
{
    size_t i;
    if (wire == PVRI_PIECE_F16) {
        for (i = 0; i < 4 * n; i++) dst[i] = f16_to_f32((uint16_t)(src[2 * i] | src[2 * i + 1] << 8));
    } else if (wire == PVRI_PIECE_U8) {
        for (i = 0; i < 4 * n; i++) dst[i] = (float)src[i] / 255.0f; /* level k decodes to k / 255 exactly */
    } else {
        memcpy(dst, src, n * 4 * sizeof(float));
    }
}

void pvri_wire_round_trip(float *px, size_t n, unsigned wire)
{
    unsigned char tmp[64 * 16];
    while (n) {
        size_t k = n < 64 ? n : 64;
        wire_encode(tmp, px, k, wire);
        wire_decode(px, tmp, k, wire);
        px += 4 * k;
        n -= k;
    }
}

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
static size_t piece_pack_sparse(const pvr_image *img, pvr_rect r, unsigned char *buf, size_t limit, uint64_t *pixels,
                                unsigned wire)
{
    const int w = r.x1 - r.x0;
    const size_t bpp = pvri_wire_px_bytes(wire);
    size_t n = PVRI_PIECE_HDR;
    uint64_t px = 0;
    int y;
    piece_header(buf, PVRI_PIECE_SPARSE | wire, r);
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
            bytes = (size_t)(x - s) * bpp;
            if (n + 8 + bytes >= limit) return 0;
            put32(buf + n, (uint32_t)s);
            put32(buf + n + 4, (uint32_t)(x - s));
            wire_encode(buf + n + 8, row + 4 * s, (size_t)(x - s), wire);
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
    if (allow_sparse && piece_sparse_pays(img, r) && (n = piece_pack_sparse(img, r, buf, dense, &px, 0)) != 0) {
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
    uint32_t fmt, kind, wire;
    size_t pos, w, bpp;
    int y;
    if (!buf && len) return pvr_err_set(err, PVR_EINVAL, "composite: no piece buffer");
    if (len < PVRI_PIECE_HDR)
        return pvr_err_set(err, PVR_EPROTO, "composite: %zu-byte piece from rank %d is shorter than its header",
                           len, peer);
    fmt = get32(buf);
    kind = fmt & 0xffu;
    wire = fmt & PVRI_PIECE_WIRE;
    bpp = pvri_wire_px_bytes(wire);
    if ((fmt & 0xffff0000u) != PVRI_PIECE_MAGIC || (kind != PVRI_PIECE_DENSE && kind != PVRI_PIECE_SPARSE) ||
        (fmt & 0xff00u & ~(PVRI_PIECE_MORE | PVRI_PIECE_WIRE)) || wire == PVRI_PIECE_WIRE)
        return pvr_err_set(err, PVR_EPROTO, "composite: piece from rank %d has an unknown format word 0x%08lx", peer,
                           (unsigned long)fmt);
    r = piece_rect(buf);
    if (!pvr_rect_empty(r) && (r.x0 < region.x0 || r.y0 < region.y0 || r.x1 > region.x1 || r.y1 > region.y1))
        return pvr_err_set(err, PVR_EPROTO,
                           "composite: piece [%d,%d)x[%d,%d) from rank %d lies outside its region [%d,%d)x[%d,%d)",
                           r.x0, r.x1, r.y0, r.y1, peer, region.x0, region.x1, region.y0, region.y1);
    if (pvr_rect_empty(r)) r.x0 = r.y0 = r.x1 = r.y1 = 0;
    if (kind == PVRI_PIECE_DENSE) {
        size_t want = PVRI_PIECE_HDR + (pvri_piece_bytes(r) - PVRI_PIECE_HDR) / 16 * bpp;
        if (len != want)
            return pvr_err_set(err, PVR_EPROTO,
                               "composite: dense piece from rank %d has %zu bytes, its header says %zu", peer, len,
                               want);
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
            if ((len - pos) / bpp < l)
                return pvr_err_set(err, PVR_EPROTO,
                                   "composite: sparse piece from rank %d: run %lu of row %d needs %zu pixels, %zu bytes are left",
                                   peer, (unsigned long)i, y, l, len - pos);
            pos += l * bpp;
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

/* d = s over d (front) or d over s; with a threshold ert <= 1, where the
 * front one's alpha has reached it the result is the front one alone: the
 * ray would have stopped there in one process (early termination across
 * bricks). */
static void piece_blend_px(float *d, const float *s, int n, int front, float ert)
{
    int x;
    if (ert <= 1.0f) {
        for (x = 0; x < n; x++, d += 4, s += 4) {
            if (front) {
                float t = 1.0f - s[3];
                if (s[3] >= ert) t = 0.0f;
                d[0] = s[0] + t * d[0]; d[1] = s[1] + t * d[1]; d[2] = s[2] + t * d[2]; d[3] = s[3] + t * d[3];
            } else if (d[3] < ert) {
                float t = 1.0f - d[3];
                d[0] += t * s[0]; d[1] += t * s[1]; d[2] += t * s[2]; d[3] += t * s[3];
            }
        }
        return;
    }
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

void pvri_dst_of_image(pvr_image *img, pvri_dst *d)
{
    d->px = img->px;
    d->width = img->width;
    d->y0 = 0;
    d->active = &img->active;
    d->ert = 2.0f;
}

static float *dst_at(const pvri_dst *d, int x, int y)
{
    return d->px + 4 * ((size_t)(y - d->y0) * (size_t)d->width + (size_t)x);
}

/* Rectangle r of d from src: src holds r's first pixel, its rows src_row
 * floats apart (a dense piece: 4 (x1 - x0); a peer's image of the same
 * size read in place: 4 width). Blended ("front": src over d). */
static void rect_blend(const pvri_dst *d, pvr_rect r, const float *src, size_t src_row, int front)
{
    for (int y = r.y0; y < r.y1; y++, src += src_row)
        piece_blend_px(dst_at(d, r.x0, y), src, r.x1 - r.x0, front, d->ert);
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

/* Blends n pixels in wire format `wire` at src into d: float pixels
 * straight from the buffer, others decoded 64 at a time (blended in float). */
static void blend_wire(float *d, const unsigned char *src, size_t n, unsigned wire, int front, float ert)
{
    float tmp[64 * 4];
    const size_t bpp = pvri_wire_px_bytes(wire);
    if (!wire) {
        piece_blend_px(d, (const float *)(const void *)src, (int)n, front, ert);
        return;
    }
    while (n) {
        size_t k = n < 64 ? n : 64;
        wire_decode(tmp, src, k, wire);
        piece_blend_px(d, tmp, (int)k, front, ert);
        d += 4 * k;
        src += k * bpp;
        n -= k;
    }
}

static uint64_t piece_blend_dst(const pvri_dst *d, pvr_rect r, const unsigned char *buf, int front)
{
    const unsigned char *p = buf + PVRI_PIECE_HDR;
    const unsigned wire = get32(buf) & PVRI_PIECE_WIRE;
    const size_t bpp = pvri_wire_px_bytes(wire);
    uint64_t n = 0;
    int y;
    if (pvr_rect_empty(r)) return 0;
    if ((get32(buf) & 0xffu) == PVRI_PIECE_DENSE) {
        const size_t w = (size_t)(r.x1 - r.x0);
        if (!wire) {
            rect_blend(d, r, (const float *)(const void *)p, 4 * w, front);
        } else {
            for (y = r.y0; y < r.y1; y++, p += w * bpp) blend_wire(dst_at(d, r.x0, y), p, w, wire, front, d->ert);
        }
        n = (uint64_t)(r.x1 - r.x0) * (uint64_t)(r.y1 - r.y0);
    } else {
        for (y = r.y0; y < r.y1; y++) {
            float *row = dst_at(d, r.x0, y);
            uint32_t nr = get32(p), i;
            p += 4;
            for (i = 0; i < nr; i++) {
                uint32_t s = get32(p), l = get32(p + 4);
                blend_wire(row + 4 * (size_t)s, p + 8, l, wire, front, d->ert);
                p += 8 + (size_t)l * bpp;
                n += l;
            }
        }
    }
    if (d->active) *d->active = pvr_rect_union(*d->active, r);
    return n;
}

uint64_t pvri_piece_blend(pvr_image *img, pvr_rect r, const unsigned char *buf, int front)
{
    pvri_dst d;
    pvri_dst_of_image(img, &d);
    return piece_blend_dst(&d, r, buf, front);
}

/*
 * An in-place piece is read where the peer's renderer left it, empty
 * pixels and all (it was never packed). Runs of empty source pixels are
 * skipped with one 16-byte test each, so the destination is neither read
 * nor written there: at 90% empty rows that is a third of the dense
 * blend's traffic. Empty pixels change nothing in either direction, so
 * the bits are the same as the dense blend's.
 */
static void rect_blend_skip(const pvri_dst *d, pvr_rect r, const float *src, size_t src_row, int front)
{
    const int w = r.x1 - r.x0;
    for (int y = r.y0; y < r.y1; y++, src += src_row) {
        float *row = dst_at(d, r.x0, y);
        int x = 0;
        while (x < w) {
            int s;
            while (x < w && PIECE_EMPTY(src + 4 * (size_t)x)) x++;
            s = x;
            while (x < w && !PIECE_EMPTY(src + 4 * (size_t)x)) x++;
            if (x > s) piece_blend_px(row + 4 * (size_t)s, src + 4 * (size_t)s, x - s, front, d->ert);
        }
    }
}

uint64_t pvri_comp_blend(pvri_comp *c, int peer, pvr_rect r, const unsigned char *buf, const pvri_dst *into, int front)
{
    pvr_image *img = c->img;
    pvri_dst dd = *into, *d = &dd;
    uint64_t n;
    dd.ert = c->ert;
    if (pvr_rect_empty(r) || !piece_in_place(buf)) return piece_blend_dst(d, r, buf, front);
    /* the peer's pixels: checked mapped by pvri_piece_check */
    rect_blend_skip(d, r, rect_start(img, r, pvri_comp_peer_pixels(c, peer)), 4 * (size_t)img->width, front);
    if (d->active) *d->active = pvr_rect_union(*d->active, r);
    n = (uint64_t)(r.x1 - r.x0) * (uint64_t)(r.y1 - r.y0);
    c->st.bytes_in_place += n * 4 * sizeof(float);
    return n;
}

uint64_t pvri_acc_over(pvr_image *img, const pvri_dst *acc, pvr_rect r, float ert)
{
    pvri_dst d;
    if (pvr_rect_empty(r)) return 0;
    pvri_dst_of_image(img, &d);
    d.ert = ert;
    rect_blend(&d, r, dst_at(acc, r.x0, r.y0), 4 * (size_t)acc->width, 1);
    img->active = pvr_rect_union(img->active, r);
    return (uint64_t)(r.x1 - r.x0) * (uint64_t)(r.y1 - r.y0);
}

void pvri_piece_copy(pvr_image *img, pvr_rect r, const unsigned char *buf)
{
    const unsigned char *p = buf + PVRI_PIECE_HDR;
    const size_t row = (size_t)(r.x1 - r.x0) * 4 * sizeof(float);
    const unsigned wire = get32(buf) & PVRI_PIECE_WIRE;
    const size_t bpp = pvri_wire_px_bytes(wire);
    int y;
    if (pvr_rect_empty(r)) return;
    if ((get32(buf) & 0xffu) == PVRI_PIECE_DENSE) {
        if (!wire) {
            rect_copy(img, r, (const float *)(const void *)p, 4 * (size_t)(r.x1 - r.x0));
        } else {
            for (y = r.y0; y < r.y1; y++, p += (size_t)(r.x1 - r.x0) * bpp)
                wire_decode(img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0), p, (size_t)(r.x1 - r.x0),
                            wire);
        }
        return;
    }
    for (y = r.y0; y < r.y1; y++) { /* sparse: zeros between the runs */
        float *d = img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)r.x0);
        uint32_t nr = get32(p), i, x = 0;
        p += 4;
        for (i = 0; i < nr; i++) {
            uint32_t s = get32(p), l = get32(p + 4);
            memset(d + 4 * (size_t)x, 0, (size_t)(s - x) * 4 * sizeof(float));
            wire_decode(d + 4 * (size_t)s, p + 8, l, wire);
            p += 8 + (size_t)l * bpp;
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

/* --- streams ----------------------------------------------------------------
 * The chunked form of a piece on the copy path (composite/composite.h). */

size_t pvri_row_worst(int w)
{
    return 4 + 8 * (((size_t)w + 1) / 2) + 16 * (size_t)w;
}

size_t pvri_chunk_bytes_px(double npx)
{
    double b = 4 * npx; /* 16 bytes a pixel, a quarter */
    return !(b > (double)PVRI_CHUNK_MIN) ? PVRI_CHUNK_MIN : b > (double)PVRI_CHUNK_MAX ? PVRI_CHUNK_MAX : (size_t)b;
}

size_t pvri_chunk_bytes(int width, int height)
{
    return pvri_chunk_bytes_px((double)(width > 0 ? width : 0) * (double)(height > 0 ? height : 0));
}

int pvri_band_rows(int w, size_t chunk)
{
    size_t rows = (chunk - PVRI_PIECE_HDR) / pvri_row_worst(w < 1 ? 1 : w);
    return rows < 1 ? 1 : rows > 65536 ? 65536 : (int)rows;
}

size_t pvri_chunk_cap(int width, size_t chunk)
{
    size_t one = PVRI_PIECE_HDR + pvri_row_worst(width < 1 ? 1 : width);
    return one > chunk ? one : chunk;
}

int pvri_stream_chunks(pvr_rect r, size_t chunk)
{
    int rows;
    if (pvr_rect_empty(r)) return 1;
    rows = pvri_band_rows(r.x1 - r.x0, chunk);
    return (r.y1 - r.y0 + rows - 1) / rows;
}

/* Band k of r (r not empty). */
static pvr_rect band_of(pvr_rect r, int k, size_t chunk)
{
    int rows = pvri_band_rows(r.x1 - r.x0, chunk);
    pvr_rect band = r;
    band.y0 = r.y0 + k * rows;
    band.y1 = band.y0 + rows < r.y1 ? band.y0 + rows : r.y1;
    return band;
}

/*
 * A dense band of full image rows is one contiguous block of the image,
 * and the 20 bytes before it are pixels of the rows above: a chunk can be
 * sent from (or received into) the image itself with its header written
 * over those 20 bytes for the length of the call, which saves the copy
 * into (or out of) the chunk buffer. Nobody else touches those bytes
 * meanwhile: copied pieces are never read in place, and a rank works on
 * one call at a time. The wire format is the same, so sender and receiver
 * decide apart. Returns the header's place, or NULL when the band is not
 * of that form.
 */
static unsigned char *band_in_place(pvr_image *img, pvr_rect band)
{
    if (band.x0 != 0 || band.x1 != img->width || (size_t)band.y0 * (size_t)img->width * 16 < PVRI_PIECE_HDR)
        return NULL;
    return (unsigned char *)(img->px + 4 * (size_t)band.y0 * (size_t)img->width) - PVRI_PIECE_HDR;
}

static pvr_rect rect_norm(pvr_rect r)
{
    if (pvr_rect_empty(r)) r.x0 = r.y0 = r.x1 = r.y1 = 0;
    return r;
}

size_t pvri_chunk_pack(const pvr_image *img, pvr_rect r, int k, int allow_sparse, unsigned wire, unsigned char *buf,
                       uint64_t *pixels, int *sparse)
{
    pvr_rect band;
    int n, last;
    size_t len;
    const size_t chunk = pvri_chunk_bytes(img->width, img->height);
    uint64_t px = 0;
    if (sparse) *sparse = 0;
    if (pixels) *pixels = 0;
    if (pvr_rect_empty(r)) return pvri_piece_pack(img, r, 0, buf, pixels, sparse);
    n = pvri_stream_chunks(r, chunk);
    band = band_of(r, k, chunk);
    last = k >= n - 1;
    if (allow_sparse && (len = piece_pack_sparse(img, band, buf, PVRI_PIECE_HDR + (pvri_piece_bytes(band) - PVRI_PIECE_HDR) / 16 * pvri_wire_px_bytes(wire), &px, wire)) != 0) {
        if (sparse) *sparse = 1;
    } else if (!wire) {
        len = pvri_piece_pack(img, band, 0, buf, &px, NULL);
    } else {
        const size_t w = (size_t)(band.x1 - band.x0), bpp = pvri_wire_px_bytes(wire);
        int y;
        piece_header(buf, PVRI_PIECE_DENSE | wire, band);
        len = PVRI_PIECE_HDR;
        for (y = band.y0; y < band.y1; y++, len += w * bpp)
            wire_encode(buf + len, img->px + 4 * ((size_t)y * (size_t)img->width + (size_t)band.x0), w, wire);
        px = (uint64_t)w * (uint64_t)(band.y1 - band.y0);
    }
    if (!last) put32(buf, get32(buf) | PVRI_PIECE_MORE);
    if (pixels) *pixels = px;
    return len;
}

void pvri_stream_begin(pvri_stream_in *in, pvr_rect region)
{
    in->region = region;
    in->next_y = region.y0;
    in->first = 1;
    in->done = 0;
}

pvr_status pvri_stream_accept(pvri_comp *c, pvri_stream_in *in, int peer, const unsigned char *buf, size_t len,
                              pvr_rect *r)
{
    uint32_t fmt = len >= 4 ? get32(buf) : 0;
    int more = (fmt & 0xffff0000u) == PVRI_PIECE_MAGIC && (fmt & PVRI_PIECE_MORE);
    pvr_status s = pvri_piece_check(c, peer, buf, len, in->region, r);
    if (s) return s;
    if ((!in->first && (pvr_rect_empty(*r) || piece_in_place(buf) || r->y0 < in->next_y)) ||
        (more && pvr_rect_empty(*r)))
        return pvr_err_set(c ? c->err : NULL, PVR_EPROTO,
                           "composite: chunk [%d,%d)x[%d,%d) from rank %d does not continue its piece (rows from %d on, "
                           "non-empty, not in place)",
                           r->x0, r->x1, r->y0, r->y1, peer, in->next_y);
    in->first = 0;
    in->next_y = r->y1;
    in->done = !more;
    return PVR_OK;
}

pvr_status pvri_comp_exchange(pvri_comp *c, int dst, pvr_rect send_r, int src, pvr_rect region, int tag,
                              const pvri_dst *into, int front)
{
    const size_t chunk = pvri_chunk_bytes(c->img->width, c->img->height), cap = pvri_chunk_cap(c->img->width, chunk);
    unsigned char *sbuf = NULL, *rbuf = NULL, *raw = NULL, saved[PVRI_PIECE_HDR];
    const unsigned wire = wire_of_flags(c->flags);
    int nsend = 0, k = 0, in_place = 0, allow_sparse = 0;
    pvri_stream_in in;
    pvr_status s;
    in.done = 1;
    if (dst >= 0) {
        send_r = rect_norm(send_r);
        if (!(sbuf = pvri_scratch_get(c->scratch, PVRI_SLOT_SEND, cap)))
            return pvr_err_set(c->err, PVR_ENOMEM, "composite: out of memory");
        in_place = comp_offers_in_place(c, send_r);
        nsend = in_place ? 1 : pvri_stream_chunks(send_r, chunk);
        allow_sparse = !in_place && !(c->flags & PVR_COMPOSITE_DENSE) && !pvr_rect_empty(send_r) &&
                       piece_sparse_pays(c->img, send_r);
        if (in_place && c->done_from) c->done_from[dst] = 1;
    }
    if (src >= 0) {
        if (!(rbuf = pvri_scratch_get(c->scratch, PVRI_SLOT_RECV, cap)))
            return pvr_err_set(c->err, PVR_ENOMEM, "composite: out of memory");
        pvri_stream_begin(&in, region);
    }
    while (k < nsend || !in.done) {
        size_t slen = 0, rlen = 0;
        int sd = k < nsend ? dst : -1, rs = in.done ? -1 : src;
        if (sd >= 0) {
            uint64_t px;
            int sparse = 0;
            if (in_place) {
                piece_header(sbuf, PVRI_PIECE_WINDOW, send_r);
                slen = PVRI_PIECE_HDR;
                px = (uint64_t)(send_r.x1 - send_r.x0) * (uint64_t)(send_r.y1 - send_r.y0);
            } else if (!allow_sparse && !wire && (raw = band_in_place(c->img, band_of(send_r, k, chunk))) != NULL) {
                pvr_rect band = band_of(send_r, k, chunk);
                memcpy(saved, raw, PVRI_PIECE_HDR);
                piece_header(raw, PVRI_PIECE_DENSE | (k + 1 < nsend ? PVRI_PIECE_MORE : 0), band);
                slen = pvri_piece_bytes(band);
                px = (uint64_t)(band.x1 - band.x0) * (uint64_t)(band.y1 - band.y0);
            } else {
                slen = pvri_chunk_pack(c->img, send_r, k, allow_sparse, wire, sbuf, &px, &sparse);
            }
            c->st.bytes_sent += slen;
            c->st.pixels_sent += px;
            c->st.sparse_pieces += (uint64_t)sparse;
            c->st.messages_sent++;
            k++;
        }
        s = pvr_sendrecv(c->t, sd, tag, raw ? raw : sbuf, slen, rs, tag, rbuf, rs >= 0 ? cap : 0, &rlen);
        if (raw) {
            memcpy(raw, saved, PVRI_PIECE_HDR);
            raw = NULL;
        }
        if (s) return pvri_comp_fail(c, s, "exchange");
        if (rs >= 0) {
            pvr_rect r;
            c->st.bytes_recv += rlen;
            if ((s = pvri_stream_accept(c, &in, src, rbuf, rlen, &r))) return s;
            c->st.pixels_composited += pvri_comp_blend(c, src, r, rbuf, into, front);
        }
    }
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

/* The strategy `name` over c (filled in but for order/pos/scratch), with
 * visibility order `order` (p ranks front to back): the part that
 * pvr_composite and pvri_composite_ordered share. */
static pvr_status comp_run(const pvri_compositor_ops *ops, const char *param, pvri_comp *c, const int *order,
                           pvr_rect *piece, pvr_composite_stats *stats)
{
    const pvr_composite_job *job = c->job;
    pvr_image *img = c->img;
    pvr_err *err = c->err;
    pvr_status s;
    int i;
    if (ops == &pvri_auto_ops) { /* the same choice on every rank: p and the size are shared */
        pvri_model m;
        const char *best;
        pvri_model_default(&m);
        best = pvri_model_best(&m, c->p, (double)img->width * (double)img->height,
                               (double)pvri_wire_px_bytes(wire_of_flags(job->flags)));
        ops = comp_find_param(best, &param);
    }
    c->param = param;
    if (c->p == 1) {
        *piece = img->active;
        return PVR_OK;
    }
    if ((pvr_transport_caps(c->t) & ops->needs_caps) != ops->needs_caps) {
        unsigned lack = ops->needs_caps & ~pvr_transport_caps(c->t);
        return pvr_err_set(err, PVR_ENOTSUP, "composite: strategy '%s' needs transport capabilities 0x%x that '%s' lacks",
                           ops->name, lack, pvr_transport_name(c->t));
    }
    c->order = malloc((size_t)c->p * sizeof *c->order);
    c->pos = malloc((size_t)c->p * sizeof *c->pos);
    c->done_to = calloc(2 * (size_t)c->p, 1);
    if (!c->order || !c->pos || !c->done_to) {
        free(c->order);
        free(c->pos);
        free(c->done_to);
        return pvr_err_set(err, PVR_ENOMEM, "composite: out of memory");
    }
    c->done_from = c->done_to + c->p;
    if (order) memcpy(c->order, order, (size_t)c->p * sizeof *c->order);
    else pvr_decomp_order(job->decomp, job->cam, job->spacing, job->origin, c->order);
    for (i = 0; i < c->p; i++) c->pos[c->order[i]] = i;
    c->scratch = job->scratch ? job->scratch : &c->own_scratch;
    s = ops->composite(c, piece);
    if (!s) s = comp_release(c);
    pvr_scratch_free(&c->own_scratch);
    free(c->order);
    free(c->pos);
    free(c->done_to);
    if (stats) {
        stats->bytes_sent += c->st.bytes_sent;
        stats->bytes_recv += c->st.bytes_recv;
        stats->messages_sent += c->st.messages_sent;
        stats->pixels_composited += c->st.pixels_composited;
        stats->pixels_sent += c->st.pixels_sent;
        stats->sparse_pieces += c->st.sparse_pieces;
        stats->bytes_in_place += c->st.bytes_in_place;
    }
    return s;
}

/* The job's flags, ert and strategy name checked; c set up from them. */
static pvr_status comp_setup(const char *name, const pvr_composite_job *job, pvr_image *img, pvr_rect *piece,
                             pvr_err *err, pvri_comp *c, const pvri_compositor_ops **ops, const char **param)
{
    if (!piece) return pvr_err_set(err, PVR_EINVAL, "composite: no piece pointer");
    piece->x0 = piece->y0 = piece->x1 = piece->y1 = 0;
    *ops = comp_find_param(name, param);
    if (!*ops)
        return pvr_err_set(err, PVR_EINVAL, "composite: unknown strategy '%s' (have %s)", name ? name : "(null)",
                           pvri_compositor_list());
    if (!job || !img) return pvr_err_set(err, PVR_EINVAL, "composite: missing argument");
    if (job->flags & ~PVR_COMPOSITE_FLAGS_ALL)
        return pvr_err_set(err, PVR_EINVAL, "composite: unknown flags 0x%x in the job", job->flags & ~PVR_COMPOSITE_FLAGS_ALL);
    if ((job->flags & PVR_COMPOSITE_WIRE_F16) && (job->flags & PVR_COMPOSITE_WIRE_U8))
        return pvr_err_set(err, PVR_EINVAL, "composite: two wire formats in the job's flags");
    if (!(job->ert >= 0) || job->ert > 1e300)
        return pvr_err_set(err, PVR_EINVAL, "composite: ert %g: 0 (off) or a threshold in (0, 1] (1 = off)", job->ert);
    memset(c, 0, sizeof *c);
    c->job = job;
    c->t = job->t;
    c->img = img;
    c->err = err;
    c->flags = job->flags;
    c->ert = job->ert > 0 && job->ert <= 1 ? (float)job->ert : 2.0f;
    c->rank = job->t ? pvr_transport_rank(job->t) : 0;
    return PVR_OK;
}

pvr_status pvr_composite(const char *name, const pvr_composite_job *job, pvr_image *img, pvr_rect *piece,
                         pvr_composite_stats *stats, pvr_err *err)
{
    const char *param = NULL;
    const pvri_compositor_ops *ops = NULL;
    pvri_comp c;
    pvr_status s;
    if ((s = comp_setup(name, job, img, piece, err, &c, &ops, &param))) return s;
    if (!job->decomp || !job->cam) return pvr_err_set(err, PVR_EINVAL, "composite: missing argument");
    c.p = pvr_decomp_size(job->decomp);
    if ((job->t ? pvr_transport_size(job->t) : 1) != c.p)
        return pvr_err_set(err, PVR_EINVAL, "composite: decomposition has %d ranks, transport %d", c.p,
                           job->t ? pvr_transport_size(job->t) : 1);
    if (img->width != job->cam->width || img->height != job->cam->height)
        return pvr_err_set(err, PVR_EINVAL, "composite: image and camera sizes differ");
    return comp_run(ops, param, &c, NULL, piece, stats);
}

pvr_status pvri_composite_ordered(const char *name, const pvr_composite_job *job, const int *order, pvr_image *img,
                                  pvr_rect *piece, pvr_composite_stats *stats, pvr_err *err)
{
    const char *param = NULL;
    const pvri_compositor_ops *ops = NULL;
    pvri_comp c;
    pvr_status s;
    if ((s = comp_setup(name, job, img, piece, err, &c, &ops, &param))) return s;
    if (!order || job->decomp) return pvr_err_set(err, PVR_EINVAL, "composite: an order and no decomposition");
    c.p = job->t ? pvr_transport_size(job->t) : 1;
    return comp_run(ops, param, &c, order, piece, stats);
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
                               pvr_image *out, int root, pvr_composite_stats *stats, pvr_err *err);

pvr_status pvr_gather_image_ex(pvr_transport *t, pvr_image *img, pvr_rect piece, unsigned flags, pvr_image *out,
                               pvr_composite_stats *stats, pvr_err *err)
{
    pvr_scratch own;
    pvr_status s;
    memset(&own, 0, sizeof own);
    s = gather_image(t, img, piece, flags, &own, out, 0, stats, err);
    pvr_scratch_free(&own);
    return s;
}

pvr_status pvr_gather_image_job(const pvr_composite_job *job, pvr_image *img, pvr_rect piece, pvr_image *out,
                                pvr_composite_stats *stats, pvr_err *err)
{
    pvr_scratch own;
    pvr_status s;
    if (!job) return pvr_err_set(err, PVR_EINVAL, "gather: no job");
    if (job->scratch) return gather_image(job->t, img, piece, job->flags, job->scratch, out, 0, stats, err);
    memset(&own, 0, sizeof own);
    s = gather_image(job->t, img, piece, job->flags, &own, out, 0, stats, err);
    pvr_scratch_free(&own);
    return s;
}

pvr_status pvri_gather_image_root(const pvr_composite_job *job, pvr_image *img, pvr_rect piece, int root,
                                  pvr_image *out, pvr_composite_stats *stats, pvr_err *err)
{
    pvr_scratch own;
    pvr_status s;
    int p = job && job->t ? pvr_transport_size(job->t) : 1;
    if (!job) return pvr_err_set(err, PVR_EINVAL, "gather: no job");
    if (root < 0 || root >= p) return pvr_err_set(err, PVR_EINVAL, "gather: root %d is not a rank of %d", root, p);
    if (job->scratch) return gather_image(job->t, img, piece, job->flags, job->scratch, out, root, stats, err);
    memset(&own, 0, sizeof own);
    s = gather_image(job->t, img, piece, job->flags, &own, out, root, stats, err);
    pvr_scratch_free(&own);
    return s;
}

/*
 * The gather ("rank 0" below is `root`, 0 but for pvri_gather_image_root).
 * Three steps, each ending the same way on every rank:
 *   1. Every rank but 0 announces its piece with one header (pvr_gatherv
 *      up the binomial tree): PVRI_PIECE_WINDOW when rank 0 may read it in
 *      place, else a dense header whose rectangle says which chunks follow
 *      (pvri_stream_chunks). Rank 0 checks every announcement (inside the
 *      image, no two rectangles overlapping) and broadcasts its answer, go
 *      or stop: a bad announcement, or a failure on rank 0 alone, ends the
 *      gather there on every rank, before any pixel travels.
 *   2. On go, every rank with a copied piece sends its chunks to rank 0
 *      (straight to it, not up the tree: nothing is relayed), and rank 0
 *      takes them rank by rank, each checked against its announced band and
 *      copied into out from the receive buffer while in cache; in-place
 *      pieces are copied straight from the peer's shared image. A bad chunk
 *      fails the gather, but rank 0 still takes every announced chunk, so
 *      no sender is left waiting and nothing is left queued.
 *   3. The verdict (see pvr_gather_image_ex): rank 0 says whether it holds
 *      the complete image; it is also the release of in-place pieces.
 */
static pvr_status gather_image(pvr_transport *t, pvr_image *img, pvr_rect piece, unsigned flags, pvr_scratch *scratch,
                               pvr_image *out, int root, pvr_composite_stats *stats, pvr_err *err)
{
    pvri_comp c;
    unsigned char ann[PVRI_PIECE_HDR], *all = NULL, *buf = NULL;
    size_t *lens = NULL, off = 0, cap, chunk;
    pvr_rect full, *rs = NULL;
    pvr_status s, bad = PVR_OK;
    int p, rank, i, in_place = 0, annlen = 0, *xs = NULL, stop;
    const unsigned wire = wire_of_flags(flags);
    unsigned char *inpl = NULL;
    if (!img) return pvr_err_set(err, PVR_EINVAL, "gather: no image");
    if (flags & ~PVR_COMPOSITE_FLAGS_ALL)
        return pvr_err_set(err, PVR_EINVAL, "gather: unknown flags 0x%x", flags & ~PVR_COMPOSITE_FLAGS_ALL);
    if ((flags & PVR_COMPOSITE_WIRE_F16) && (flags & PVR_COMPOSITE_WIRE_U8))
        return pvr_err_set(err, PVR_EINVAL, "gather: two wire formats in the flags");
    full.x0 = full.y0 = 0; full.x1 = img->width; full.y1 = img->height;
    p = t ? pvr_transport_size(t) : 1;
    rank = t ? pvr_transport_rank(t) : 0;
    piece = rect_norm(pvr_rect_intersect(piece, full));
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
     * from rank 0's answer instead of waiting for this rank until their
     * timeout. */
    if (rank == root && (!out || out->width != img->width || out->height != img->height))
        bad = pvr_err_set(err, PVR_EINVAL, "gather: rank %d needs an output image of the same size", root);
    memset(&c, 0, sizeof c);
    c.t = t; c.rank = rank; c.p = p; c.img = img; c.err = err; c.flags = flags; c.scratch = scratch;
    chunk = pvri_chunk_bytes(img->width, img->height);
    cap = pvri_chunk_cap(img->width, chunk);
    if (!(buf = pvri_scratch_get(scratch, rank == root ? PVRI_SLOT_RECV : PVRI_SLOT_SEND, cap)) && !bad)
        bad = pvr_err_set(err, PVR_ENOMEM, "gather: out of memory");
    if (rank != root && buf) { /* no memory: an empty block, which rank 0 rejects */
        in_place = comp_offers_in_place(&c, piece);
        piece_header(ann, in_place ? PVRI_PIECE_WINDOW : PVRI_PIECE_DENSE, piece);
        annlen = PVRI_PIECE_HDR;
    }
    if (rank == root && (!(lens = calloc((size_t)p, sizeof *lens)) || !(rs = calloc((size_t)p, sizeof *rs)) ||
                      !(inpl = calloc((size_t)p, 1)) || !(xs = malloc(2 * (size_t)p * sizeof *xs)))) {
        free(lens);
        free(rs);
        free(inpl);
        return pvr_err_set(err, PVR_ENOMEM, "gather: out of memory");
    }
    s = pvr_gatherv(t, root, ann, (size_t)annlen, rank == root ? (void **)&all : NULL, lens);
    if (stats && rank != root) {
        stats->bytes_sent += (uint64_t)annlen;
        stats->messages_sent++;
    }
    if (s) {
        free(lens);
        free(rs);
        free(inpl);
        free(xs);
        free(all);
        return pvri_comp_fail(&c, s, "gather");
    }
    s = bad;
    if (rank == root && !s) {
        /* step 1: every announcement checked, nothing drawn yet */
        for (i = 0; i < p && !s; i++) {
            int j;
            if (i == root) {
                rs[i] = piece;
            } else if (lens[i] != PVRI_PIECE_HDR) {
                s = pvr_err_set(err, PVR_EPROTO, "gather: rank %d announced its piece in %zu bytes, not %d", i,
                                lens[i], PVRI_PIECE_HDR);
            } else if (piece_in_place(all + off)) {
                s = pvri_piece_check(&c, i, all + off, lens[i], full, &rs[i]);
                inpl[i] = 1;
            } else if (get32(all + off) != (PVRI_PIECE_MAGIC | PVRI_PIECE_DENSE)) {
                s = pvr_err_set(err, PVR_EPROTO, "gather: rank %d announced its piece with format word 0x%08lx", i,
                                (unsigned long)get32(all + off));
            } else {
                rs[i] = rect_norm(piece_rect(all + off));
                if (!pvr_rect_empty(rs[i]) &&
                    (rs[i].x0 < 0 || rs[i].y0 < 0 || rs[i].x1 > full.x1 || rs[i].y1 > full.y1))
                    s = pvr_err_set(err, PVR_EPROTO, "gather: piece [%d,%d)x[%d,%d) of rank %d lies outside the image",
                                    rs[i].x0, rs[i].x1, rs[i].y0, rs[i].y1, i);
            }
            for (j = 0; j < i && !s; j++)
                if (!pvr_rect_empty(rs[i]) && !pvr_rect_empty(rs[j]) && !pvr_rect_empty(pvr_rect_intersect(rs[i], rs[j])))
                    s = pvr_err_set(err, PVR_EPROTO, "gather: piece [%d,%d)x[%d,%d) of rank %d overlaps rank %d's",
                                    rs[i].x0, rs[i].x1, rs[i].y0, rs[i].y1, i, j);
            off += lens[i];
        }
    }
    {
        /* go = 0, stop = 1; anything else was damaged on the way: such a
         * rank cannot know whether rank 0 goes on, so it sends its chunks
         * (rank 0 may be waiting for them), fails, and still waits for the
         * verdict (rank 0 may be reading its image in place) */
        unsigned char go = s ? 1 : 0;
        pvr_status bs = pvr_bcast(t, root, &go, 1);
        if (bs && !s) s = pvri_comp_fail(&c, bs, "gather");
        if (!s && go == 1) s = pvr_err_set(err, PVR_EPROTO, "gather: rank %d refused the pieces (see its error)", root);
        if (!s && go > 1) {
            s = pvr_err_set(err, PVR_EPROTO, "gather: rank %d's answer to the pieces arrived damaged (%u)", root, go);
            stop = 0;
        } else {
            stop = s != PVR_OK;
        }
    }
    free(all);
    all = NULL;
    if (stop) goto verdict;
    /* step 2 */
    if (rank != root) {
        if (!in_place) {
            int n = pvri_stream_chunks(piece, chunk), k, allow = !(flags & PVR_COMPOSITE_DENSE) && !pvr_rect_empty(piece) &&
                                                        piece_sparse_pays(img, piece);
            for (k = 0; k < n; k++) {
                uint64_t px = 0;
                int sparse = 0;
                size_t len;
                unsigned char *raw = NULL, saved[PVRI_PIECE_HDR];
                pvr_status ss;
                if (!allow && !wire && !pvr_rect_empty(piece) && (raw = band_in_place(img, band_of(piece, k, chunk))) != NULL) {
                    pvr_rect band = band_of(piece, k, chunk);
                    memcpy(saved, raw, PVRI_PIECE_HDR);
                    piece_header(raw, PVRI_PIECE_DENSE | (k + 1 < n ? PVRI_PIECE_MORE : 0), band);
                    len = pvri_piece_bytes(band);
                    px = (uint64_t)(band.x1 - band.x0) * (uint64_t)(band.y1 - band.y0);
                } else {
                    len = pvri_chunk_pack(img, piece, k, allow, wire, buf, &px, &sparse);
                }
                ss = pvr_send(t, root, PVRI_TAG_GATHER, raw ? raw : buf, len);
                if (raw) memcpy(raw, saved, PVRI_PIECE_HDR);
                if (ss) {
                    s = pvri_comp_fail(&c, ss, "gather");
                    break;
                }
                if (stats) {
                    stats->bytes_sent += len;
                    stats->messages_sent++;
                    stats->pixels_sent += px;
                    stats->sparse_pieces += (uint64_t)sparse;
                }
            }
        } else if (stats) {
            stats->pixels_sent += (uint64_t)(piece.x1 - piece.x0) * (uint64_t)(piece.y1 - piece.y0);
        }
    } else {
        pvr_rect act = {0, 0, 0, 0};
        pvr_status bad_piece = PVR_OK;
        gather_clear_rest(out, rs, p, xs);
        if (out != img) rect_copy(out, rs[root], rect_start(out, rs[root], img->px), 4 * (size_t)out->width);
        act = rs[root];
        for (i = 0; i < p && !s; i++) {
            int n, k;
            if (i == root) continue;
            if (inpl[i]) {
                if (!pvr_rect_empty(rs[i]) && !bad_piece) {
                    rect_copy(out, rs[i], rect_start(out, rs[i], pvri_comp_peer_pixels(&c, i)), 4 * (size_t)out->width);
                    if (stats) stats->bytes_in_place += pvri_piece_bytes(rs[i]) - PVRI_PIECE_HDR;
                }
                act = pvr_rect_union(act, rs[i]);
                continue;
            }
            n = pvri_stream_chunks(rs[i], chunk);
            for (k = 0; k < n && !s; k++) {
                size_t len = 0;
                pvr_rect band = pvr_rect_empty(rs[i]) ? rs[i] : band_of(rs[i], k, chunk), got;
                unsigned char *into = bad_piece ? NULL : band_in_place(out, band), saved[PVRI_PIECE_HDR];
                const unsigned char *chunk = buf;
                /* a full-width band lands in out where it belongs (a dense
                 * chunk of it fits exactly; a sparse one is smaller and is
                 * moved to buf before it is drawn) */
                if (into) memcpy(saved, into, PVRI_PIECE_HDR);
                s = into ? pvr_recv(t, i, PVRI_TAG_GATHER, into, pvri_piece_bytes(band), &len)
                         : pvr_recv(t, i, PVRI_TAG_GATHER, buf, cap, &len);
                if (s) {
                    if (into) memcpy(into, saved, PVRI_PIECE_HDR);
                    s = pvri_comp_fail(&c, s, "gather");
                    break;
                }
                if (stats) stats->bytes_recv += len;
                if (into) {
                    if (len == pvri_piece_bytes(band) && get32(into) == (PVRI_PIECE_MAGIC | PVRI_PIECE_DENSE | (k + 1 < n ? PVRI_PIECE_MORE : 0))) {
                        bad_piece = pvri_piece_validate(into, len, band, i, &got, err);
                        if (!bad_piece && (got.x0 != band.x0 || got.x1 != band.x1 || got.y0 != band.y0 || got.y1 != band.y1))
                            bad_piece = pvr_err_set(err, PVR_EPROTO, "gather: chunk %d of %d from rank %d is not its band",
                                                    k, n, i);
                        memcpy(into, saved, PVRI_PIECE_HDR);
                        continue; /* drawn already */
                    }
                    memmove(buf, into, len);
                    memcpy(into, saved, PVRI_PIECE_HDR);
                }
                if (bad_piece) continue; /* drained, not drawn */
                bad_piece = pvri_piece_validate(chunk, len, band, i, &got, err);
                if (!bad_piece && (got.x0 != band.x0 || got.x1 != band.x1 || got.y0 != band.y0 || got.y1 != band.y1 ||
                                   !(get32(chunk) & PVRI_PIECE_MORE) != (k == n - 1)))
                    bad_piece = pvr_err_set(err, PVR_EPROTO,
                                            "gather: chunk %d of %d from rank %d is [%d,%d)x[%d,%d), not its band "
                                            "[%d,%d)x[%d,%d)",
                                            k, n, i, got.x0, got.x1, got.y0, got.y1, band.x0, band.x1, band.y0, band.y1);
                if (!bad_piece) pvri_piece_copy(out, got, chunk);
            }
            act = pvr_rect_union(act, rs[i]);
        }
        if (!s) s = bad_piece;
        if (!s) out->active = act;
    }
verdict:
    /* step 3, the verdict, on every path from here: rank 0 tells whether it
     * accepted every piece and holds the final image, so no rank returns OK
     * for a frame rank 0 could not finish (a sent piece alone proves
     * nothing). It is also the release of the in-place pieces: nobody reads
     * a shared image after it. A rank whose transport failed cannot hear it
     * and keeps its own error; rank 0 with a failed transport cannot send
     * it, and the others fail when its absence becomes known (the peer is
     * lost, or the timeout). */
    {
        unsigned char ok = s ? 1 : 0;
        pvr_status bs = pvr_bcast(t, root, &ok, 1);
        if (bs && !s) s = pvri_comp_fail(&c, bs, "gather verdict");
        if (!s && ok) s = pvr_err_set(err, PVR_EPROTO, "gather: rank %d could not complete the image (see its error)", root);
    }
    free(lens);
    free(rs);
    free(inpl);
    free(xs);
    return s;
}
