/*
 * test_codec.c - the piece wire format in one process: sparse round trips
 * (pack, validate, blend, copy) against the image itself and against the
 * dense form, the dense / sparse choice, and malformed pieces rejected with
 * PVR_EPROTO naming the peer (truncations at every length, bad run tables,
 * random byte flips that must never crash).
 */
#include <criterion/criterion.h>
#include <stdlib.h>
#include <string.h>
#include "composite/composite.h"

static unsigned long long tc_seed = 12345;

static unsigned tc_rand(void)
{
    tc_seed = tc_seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return (unsigned)(tc_seed >> 33);
}

static pvr_image *tc_image(int w, int h)
{
    pvr_image *img;
    cr_assert_eq(pvr_image_create(w, h, &img), PVR_OK);
    return img;
}

static void tc_px(float *p)
{
    float a = 0.05f + 0.9f * (float)(tc_rand() % 1000) / 999.0f;
    p[0] = a * (float)(tc_rand() % 1000) / 999.0f;
    p[1] = a * (float)(tc_rand() % 1000) / 999.0f;
    p[2] = a * (float)(tc_rand() % 1000) / 999.0f;
    p[3] = a;
}

/* Each pixel non-empty with probability fill/100, in runs of random length. */
static void tc_fill(pvr_image *img, int fill)
{
    int w = pvr_image_width(img), h = pvr_image_height(img), x, y;
    float *px = pvr_image_pixels(img);
    pvr_rect all = {0, 0, w, h};
    pvr_image_clear(img);
    for (y = 0; y < h; y++) {
        x = 0;
        while (x < w) {
            int len = 1 + (int)(tc_rand() % 9), on = (int)(tc_rand() % 100) < fill, k;
            for (k = 0; k < len && x < w; k++, x++)
                if (on) tc_px(px + 4 * ((size_t)y * (size_t)w + (size_t)x));
        }
    }
    pvr_image_set_active(img, all);
}

static unsigned char *tc_pack(const pvr_image *img, pvr_rect r, int allow, size_t *len, int *sparse)
{
    unsigned char *buf = malloc(pvri_piece_bytes(r));
    uint64_t px;
    cr_assert(buf);
    *len = pvri_piece_pack(img, r, allow, buf, &px, sparse);
    cr_assert_leq(*len, pvri_piece_bytes(r));
    return buf;
}

/* Exact-size copy so that ASan catches any read past the end. */
static unsigned char *tc_dup(const unsigned char *b, size_t len)
{
    unsigned char *c = malloc(len ? len : 1);
    cr_assert(c);
    memcpy(c, b, len);
    return c;
}

static void tc_put32(unsigned char *b, uint32_t u)
{
    b[0] = (unsigned char)u; b[1] = (unsigned char)(u >> 8); b[2] = (unsigned char)(u >> 16); b[3] = (unsigned char)(u >> 24);
}

static int tc_same_rect(const pvr_image *a, const pvr_image *b, pvr_rect r)
{
    int y, w = pvr_image_width(a);
    for (y = r.y0; y < r.y1; y++)
        if (memcmp(pvr_image_cpixels(a) + 4 * ((size_t)y * (size_t)w + (size_t)r.x0),
                   pvr_image_cpixels(b) + 4 * ((size_t)y * (size_t)w + (size_t)r.x0),
                   (size_t)(r.x1 - r.x0) * 4 * sizeof(float)))
            return 0;
    return 1;
}

Test(codec, round_trip_blend_and_copy_bitwise)
{
    static const int fills[] = {0, 3, 20, 50, 80, 97};
    size_t f;
    int it;
    for (f = 0; f < sizeof fills / sizeof fills[0]; f++)
        for (it = 0; it < 4; it++) {
            int w = 5 + (int)(tc_rand() % 60), h = 3 + (int)(tc_rand() % 40), front;
            pvr_image *src = tc_image(w, h), *d1 = tc_image(w, h), *d2 = tc_image(w, h), *cp = tc_image(w, h);
            pvr_rect full = {0, 0, w, h}, r, got;
            unsigned char *sp, *dn;
            size_t slen, dlen;
            int sparse, dsparse;
            tc_fill(src, fills[f]);
            r.x0 = (int)(tc_rand() % (unsigned)w); r.x1 = r.x0 + 1 + (int)(tc_rand() % (unsigned)(w - r.x0));
            r.y0 = (int)(tc_rand() % (unsigned)h); r.y1 = r.y0 + 1 + (int)(tc_rand() % (unsigned)(h - r.y0));
            sp = tc_pack(src, r, 1, &slen, &sparse);
            dn = tc_pack(src, r, 0, &dlen, &dsparse);
            cr_assert_eq(dsparse, 0);
            cr_assert_eq(dlen, pvri_piece_bytes(r));
            if (sparse) cr_expect_lt(slen, dlen, "a sparse piece must be smaller than its dense form");
            else cr_expect_eq(slen, dlen);
            cr_assert_eq(pvri_piece_validate(sp, slen, full, 3, &got, NULL), PVR_OK, "fill %d", fills[f]);
            cr_assert(got.x0 == r.x0 && got.x1 == r.x1 && got.y0 == r.y0 && got.y1 == r.y1);
            cr_assert_eq(pvri_piece_validate(dn, dlen, full, 3, &got, NULL), PVR_OK);
            /* copy: the rectangle comes back exactly, holes included */
            tc_fill(cp, 100);
            pvri_piece_copy(cp, r, sp);
            cr_assert(tc_same_rect(cp, src, r), "sparse copy differs (fill %d)", fills[f]);
            /* blend onto a random destination, both directions: same bits as dense */
            for (front = 0; front < 2; front++) {
                uint64_t n1, n2;
                tc_fill(d1, 60);
                memcpy(pvr_image_pixels(d2), pvr_image_cpixels(d1), (size_t)w * (size_t)h * 16);
                n1 = pvri_piece_blend(d1, r, sp, front);
                n2 = pvri_piece_blend(d2, r, dn, front);
                cr_assert(!memcmp(pvr_image_cpixels(d1), pvr_image_cpixels(d2), (size_t)w * (size_t)h * 16),
                          "sparse and dense blends differ (fill %d, front %d)", fills[f], front);
                cr_assert_leq(n1, n2);
                cr_assert_eq(n2, (uint64_t)(r.x1 - r.x0) * (uint64_t)(r.y1 - r.y0));
            }
            /* blending onto an empty image reproduces the pixels */
            pvr_image_clear(d1);
            pvri_piece_blend(d1, r, sp, 1);
            cr_assert(tc_same_rect(d1, src, r));
            free(sp); free(dn);
            pvr_image_destroy(src); pvr_image_destroy(d1); pvr_image_destroy(d2); pvr_image_destroy(cp);
        }
}

/* README: a chunk is a quarter of the image's float RGBA, at least 256 KiB
 * and at most 4 MiB, the same whichever way the size is asked for. */
Test(codec, chunk_is_a_quarter_of_the_image_within_bounds)
{
    static const int dims[][2] = {{1, 1}, {100, 100}, {256, 256}, {300, 301}, {512, 512}, {1000, 700},
                                  {1024, 1024}, {2048, 2048}, {5000, 5000}, {0, 0}, {-3, 7}};
    for (size_t i = 0; i < sizeof dims / sizeof dims[0]; i++) {
        const int w = dims[i][0], h = dims[i][1];
        const double quarter = w > 0 && h > 0 ? 16.0 * w * h / 4 : 0;
        const double want = quarter < 256 << 10 ? 256 << 10 : quarter > 4 << 20 ? 4 << 20 : quarter;
        cr_expect_eq(pvri_chunk_bytes(w, h), (size_t)want, "%dx%d: %zu", w, h, pvri_chunk_bytes(w, h));
        if (w > 0 && h > 0) cr_expect_eq(pvri_chunk_bytes_px((double)w * h), (size_t)want, "%dx%d", w, h);
    }
}

Test(codec, sizes_and_choice)
{
    pvr_image *img = tc_image(64, 32);
    pvr_rect full = {0, 0, 64, 32}, none = {5, 5, 5, 9};
    unsigned char *b;
    size_t len;
    uint64_t px;
    int sparse, y, x;
    float *p = pvr_image_pixels(img);
    /* full image: dense, exactly the dense size */
    tc_fill(img, 100);
    b = tc_pack(img, full, 1, &len, &sparse);
    cr_expect_eq(sparse, 0);
    cr_expect_eq(len, (size_t)PVRI_PIECE_HDR + 64 * 32 * 16);
    free(b);
    /* empty rectangle: the header alone */
    b = tc_pack(img, none, 1, &len, &sparse);
    cr_expect_eq(len, (size_t)PVRI_PIECE_HDR);
    free(b);
    /* left half of every row: header + per row (count + one run) + half the pixels */
    pvr_image_clear(img);
    for (y = 0; y < 32; y++)
        for (x = 0; x < 32; x++) tc_px(p + 4 * ((size_t)y * 64 + (size_t)x));
    b = malloc(pvri_piece_bytes(full));
    len = pvri_piece_pack(img, full, 1, b, &px, &sparse);
    cr_expect_eq(sparse, 1);
    cr_expect_eq(px, 32u * 32u);
    cr_expect_eq(len, (size_t)PVRI_PIECE_HDR + 32 * (4 + 8) + 32 * 32 * 16);
    free(b);
    /* all empty: one count per row */
    pvr_image_clear(img);
    b = tc_pack(img, full, 1, &len, &sparse);
    cr_expect_eq(sparse, 1);
    cr_expect_eq(len, (size_t)PVRI_PIECE_HDR + 32 * 4);
    free(b);
    pvr_image_destroy(img);
}

/* The sample sees only an empty row, the rest is full: the one pass finds
 * the sparse form no smaller and falls back to dense. */
Test(codec, falls_back_to_dense_when_sparse_does_not_pay)
{
    pvr_image *img = tc_image(8, 32);
    pvr_rect full = {0, 0, 8, 32};
    unsigned char *b;
    size_t len;
    int sparse;
    tc_fill(img, 100);
    memset(pvr_image_pixels(img) + 4 * 16 * 8, 0, 8 * 16);
    b = tc_pack(img, full, 1, &len, &sparse);
    cr_expect_eq(sparse, 0);
    cr_expect_eq(len, pvri_piece_bytes(full));
    free(b);
    pvr_image_destroy(img);
}

/* A valid sparse piece to corrupt: 12x4, rows with 0, 1, 2 and 3 runs. */
static unsigned char *tc_sample_piece(size_t *len, pvr_rect *r)
{
    pvr_image *img = tc_image(16, 8);
    float *p = pvr_image_pixels(img);
    static const int runs[4][6] = {{0}, {2, 5}, {0, 1, 9, 12}, {1, 2, 4, 6, 10, 11}};
    static const int nr[4] = {0, 1, 2, 3};
    unsigned char *b;
    int y, k, x, sparse;
    r->x0 = 2; r->x1 = 14; r->y0 = 3; r->y1 = 7;
    for (y = 0; y < 4; y++)
        for (k = 0; k < nr[y]; k++)
            for (x = runs[y][2 * k]; x < runs[y][2 * k + 1]; x++) tc_px(p + 4 * ((size_t)(y + 3) * 16 + (size_t)(x + 2)));
    b = tc_pack(img, *r, 1, len, &sparse);
    cr_assert_eq(sparse, 1);
    pvr_image_destroy(img);
    return b;
}

static void tc_expect_proto(const unsigned char *b, size_t len, pvr_rect region, const char *what)
{
    unsigned char *c = tc_dup(b, len);
    pvr_err e = {{0}};
    pvr_rect r;
    pvr_status s = pvri_piece_validate(c, len, region, 7, &r, &e);
    cr_expect_eq(s, PVR_EPROTO, "%s: got %s", what, pvr_status_name(s));
    cr_expect(strstr(e.msg, "rank 7") != NULL, "%s: message does not name the peer: %s", what, e.msg);
    free(c);
}

Test(codec, malformed_pieces_are_rejected)
{
    pvr_rect r, region = {0, 0, 16, 8}, small = {0, 0, 16, 6};
    size_t len, i;
    unsigned char *b = tc_sample_piece(&len, &r), *m;
    pvr_rect got;
    /* layout: hdr | row0: n=0 | row1: n=1 (3,3) | row2: n=2 (0,1) (9,3) | row3: n=3 (1,1) (4,2) (10,1) */
    const size_t row1 = PVRI_PIECE_HDR + 4, row2 = row1 + 4 + 8 + 3 * 16, row3 = row2 + 4 + 8 + 16 + 8 + 48;
    cr_assert_eq(pvri_piece_validate(b, len, region, 7, &got, NULL), PVR_OK);
    cr_assert_eq(len, row3 + 4 + 3 * 8 + (1 + 2 + 1) * 16);
    for (i = 0; i < len; i++) tc_expect_proto(b, i, region, "truncated");
    m = tc_dup(b, len + 4);
    memset(m + len, 0, 4);
    tc_expect_proto(m, len + 4, region, "trailing bytes");
    free(m);
    tc_expect_proto(b, len, small, "rectangle outside the region");
#define TC_MUTATE(what, off, val)                                                                                  \
    do {                                                                                                           \
        m = tc_dup(b, len);                                                                                        \
        tc_put32(m + (off), (val));                                                                                \
        tc_expect_proto(m, len, region, what);                                                                     \
        free(m);                                                                                                   \
    } while (0)
    TC_MUTATE("bad magic", 0, 0x12340001u);
    TC_MUTATE("unknown kind", 0, PVRI_PIECE_MAGIC | 7u);
    TC_MUTATE("dense kind, sparse length", 0, PVRI_PIECE_MAGIC | PVRI_PIECE_DENSE);
    TC_MUTATE("empty rectangle", 12, 2u);
    TC_MUTATE("negative corner", 4, 0xffffffffu);
    TC_MUTATE("too many runs", row1, 7u);
    TC_MUTATE("huge run count", row1, 0xffffffffu);
    TC_MUTATE("zero-length run", row1 + 8, 0u);
    TC_MUTATE("run past the row", row1 + 4, 10u);
    TC_MUTATE("run start past the row", row1 + 4, 13u);
    TC_MUTATE("huge run length", row1 + 8, 0xfffffff0u);
    TC_MUTATE("overlapping runs", row2 + 4 + 8 + 16, 0u);   /* second run starts at 0 */
    TC_MUTATE("adjacent runs", row3 + 4 + 8 + 16, 2u);       /* second run starts where the first ends */
    TC_MUTATE("unsorted runs", row3 + 4 + 8 + 16 + 8 + 32, 3u); /* third run starts before the second */
    TC_MUTATE("run count one short", row3, 2u);
    TC_MUTATE("empty row claims a run", PVRI_PIECE_HDR, 1u);
#undef TC_MUTATE
    free(b);
}

Test(codec, dense_length_must_match)
{
    pvr_image *img = tc_image(10, 10);
    pvr_rect r = {1, 1, 9, 9}, region = {0, 0, 10, 10};
    size_t len;
    int sparse;
    unsigned char *b;
    tc_fill(img, 100);
    b = tc_pack(img, r, 0, &len, &sparse);
    tc_expect_proto(b, len - 4, region, "dense short");
    tc_expect_proto(b, len - 1, region, "dense odd");
    free(b);
    pvr_image_destroy(img);
}

/* Random corruption: validate says OK or PVR_EPROTO, and what it accepts
 * can be blended and copied without touching memory out of bounds (ASan). */
Test(codec, random_corruption_never_crashes)
{
    pvr_image *img = tc_image(40, 24), *dst = tc_image(40, 24);
    pvr_rect region = {0, 0, 40, 24}, r = {3, 2, 37, 22}, got;
    int it;
    for (it = 0; it < 3000; it++) {
        size_t len, k, nflip;
        int sparse;
        unsigned char *b, *m;
        pvr_status s;
        tc_fill(img, (int)(tc_rand() % 60));
        b = tc_pack(img, r, 1, &len, &sparse);
        nflip = 1 + tc_rand() % 4;
        for (k = 0; k < nflip; k++) {
            size_t at = tc_rand() % len;
            if (at < 64 || tc_rand() % 4 == 0) b[at] ^= (unsigned char)(1u << (tc_rand() % 8));
            else b[at] = (unsigned char)tc_rand();
        }
        if (tc_rand() % 5 == 0) len -= 1 + tc_rand() % 8;
        m = tc_dup(b, len);
        s = pvri_piece_validate(m, len, region, 2, &got, NULL);
        cr_assert(s == PVR_OK || s == PVR_EPROTO, "status %s", pvr_status_name(s));
        if (s == PVR_OK && len % 4 == 0) {
            pvri_piece_blend(dst, got, m, (int)(it & 1));
            pvri_piece_copy(dst, got, m);
        }
        free(m);
        free(b);
    }
    pvr_image_destroy(img);
    pvr_image_destroy(dst);
}

Test(codec, unknown_flags_rejected)
{
    pvr_decomp *d;
    pvr_camera cam;
    pvr_image *img = tc_image(8, 8);
    pvr_composite_job job;
    pvr_rect piece;
    pvr_err e = {{0}};
    int dims[3] = {9, 9, 9};
    double lo[3] = {0, 0, 0}, hi[3] = {8, 8, 8};
    cr_assert_eq(pvr_decomp_create(dims, 1, &d, &e), PVR_OK);
    pvr_camera_orbit(&cam, lo, hi, 30, 20, 1, 30, 0, 8, 8);
    memset(&job, 0, sizeof job);
    job.decomp = d; job.cam = &cam; job.flags = 0x40;
    job.spacing[0] = job.spacing[1] = job.spacing[2] = 1;
    cr_expect_eq(pvr_composite("binary-swap", &job, img, &piece, NULL, &e), PVR_EINVAL);
    cr_expect(strstr(e.msg, "flags") != NULL, "%s", e.msg);
    job.flags = PVR_COMPOSITE_DENSE;
    cr_expect_eq(pvr_composite("binary-swap", &job, img, &piece, NULL, &e), PVR_OK, "%s", e.msg);
    cr_expect_eq(pvr_gather_image_ex(NULL, img, piece, 0x40, img, NULL, &e), PVR_EINVAL);
    cr_expect_eq(pvr_gather_image_ex(NULL, img, piece, PVR_COMPOSITE_WIRE_F16 | PVR_COMPOSITE_WIRE_U8, img, NULL, &e),
                 PVR_EINVAL, "two wire formats at once");
    job.flags = PVR_COMPOSITE_WIRE_F16 | PVR_COMPOSITE_WIRE_U8;
    cr_expect_eq(pvr_composite("binary-swap", &job, img, &piece, NULL, &e), PVR_EINVAL);
    job.flags = PVR_COMPOSITE_DENSE;
    cr_expect_eq(pvr_gather_image_ex(NULL, img, piece, PVR_COMPOSITE_DENSE, img, NULL, &e), PVR_OK, "%s", e.msg);
    pvr_decomp_destroy(d);
    pvr_image_destroy(img);
}

/*
 * A piece's rectangle against its region at the exact boundaries: lying on
 * every edge of the region is accepted; one column or one row past any edge
 * is refused, for dense, sparse and in-place (header-only) pieces.
 */
Test(codec, rectangle_region_exact_boundaries)
{
    pvr_image *img = tc_image(20, 12);
    pvr_rect r = {2, 3, 14, 7}, got;
    const pvr_rect bad[] = {{3, 3, 14, 7}, {2, 4, 14, 7}, {2, 3, 13, 7}, {2, 3, 14, 6}};
    size_t len, i;
    int sparse, kind;
    tc_fill(img, 30);
    for (kind = 0; kind < 3; kind++) {
        unsigned char *b;
        if (kind < 2) {
            b = tc_pack(img, r, kind, &len, &sparse);
            cr_assert_eq(sparse, kind, "the piece should be %s", kind ? "sparse" : "dense");
        } else {
            /* an in-place piece: the header alone, kind WINDOW */
            b = tc_pack(img, r, 0, &len, &sparse);
            tc_put32(b, PVRI_PIECE_MAGIC | PVRI_PIECE_WINDOW);
            len = PVRI_PIECE_HDR;
        }
        {
            pvri_comp c;
            pvr_err e = {{0}};
            memset(&c, 0, sizeof c);
            c.err = &e;
            c.p = 2;
            c.img = img;
            if (kind < 2) {
                cr_expect_eq(pvri_piece_check(&c, 1, b, len, r, &got), PVR_OK, "kind %d on its own region: %s", kind,
                             e.msg);
                cr_expect(got.x0 == r.x0 && got.y0 == r.y0 && got.x1 == r.x1 && got.y1 == r.y1);
            } else {
                /* inside its region it gets as far as asking for the peer's
                 * window (none here) */
                cr_expect_eq(pvri_piece_check(&c, 1, b, len, r, &got), PVR_EPROTO);
                cr_expect(strstr(e.msg, "no shared image") != NULL, "in place on its own region: %s", e.msg);
            }
            for (i = 0; i < sizeof bad / sizeof bad[0]; i++) {
                memset(&e, 0, sizeof e);
                cr_expect_eq(pvri_piece_check(&c, 1, b, len, bad[i], &got), PVR_EPROTO,
                             "kind %d: region [%d,%d)x[%d,%d) one short of the piece accepted", kind, bad[i].x0,
                             bad[i].x1, bad[i].y0, bad[i].y1);
                cr_expect(strstr(e.msg, "outside its") != NULL, "kind %d: %s", kind, e.msg);
            }
        }
        free(b);
    }
    pvr_image_destroy(img);
}

/* --- wire formats ------------------------------------------------------------
 * float16 against an independent decoder: every finite half decoded with
 * ldexp, and each float's nearest (ties to the even pattern) found by
 * bisection; 8-bit against round(255 v) clamped. A pixel's loss is
 * pvri_wire_round_trip; a piece in a wire format must blend (and copy) to
 * exactly what its float32 form of the round-tripped pixels blends to. */
#include <math.h>

static double tc_half_value(unsigned h)
{
    unsigned e = (h >> 10) & 31u, m = h & 1023u;
    return e == 0 ? ldexp((double)m, -24) : ldexp((double)(m + 1024u), (int)e - 25);
}

static unsigned tc_nearest_half(double v) /* v >= 0, finite */
{
    unsigned lo = 0, hi = 0x7bffu; /* the largest finite half */
    if (v >= 65520.0) return 0x7c00u; /* rounds to infinity */
    if (v >= tc_half_value(hi)) return hi;
    while (hi - lo > 1) {
        unsigned mid = (lo + hi) / 2;
        if (tc_half_value(mid) <= v) lo = mid;
        else hi = mid;
    }
    {
        double dl = v - tc_half_value(lo), dh = tc_half_value(hi) - v;
        if (dl < dh) return lo;
        if (dh < dl) return hi;
        return (lo & 1u) ? hi : lo;
    }
}

Test(codec, wire_f16_rounds_to_nearest_even)
{
    float px[4 * 64];
    int it, i;
    for (it = 0; it < 2000; it++) {
        for (i = 0; i < 4 * 64; i++) {
            unsigned r = tc_rand();
            float v;
            switch (r % 5) {
            case 0: v = (float)(tc_rand() % 100000) / 99999.0f; break;        /* [0, 1] */
            case 1: v = ldexpf((float)(tc_rand() % 4096), -(int)(tc_rand() % 40)); break; /* tiny, subnormal */
            case 2: v = (float)tc_half_value(tc_rand() % 0x7c00u); break;     /* exact halves */
            case 3: { /* exact ties between two halves */
                unsigned h = tc_rand() % 0x7bffu;
                v = (float)(0.5 * (tc_half_value(h) + tc_half_value(h + 1)));
                break;
            }
            default: v = (float)(tc_rand() % 70000) + 0.25f; break;            /* up to overflow */
            }
            if (r & 0x100u) v = -v;
            px[i] = v;
        }
        {
            float in[4 * 64];
            memcpy(in, px, sizeof in);
            pvri_wire_round_trip(px, 64, PVRI_PIECE_F16);
            for (i = 0; i < 4 * 64; i++) {
                double a = fabs((double)in[i]);
                unsigned h = tc_nearest_half(a);
                double want = h == 0x7c00u ? INFINITY : tc_half_value(h);
                if (in[i] < 0) want = -want;
                cr_assert(px[i] == (float)want || (want == 0 && px[i] == 0),
                          "f16 of %.9g gave %.9g, nearest-even %.9g", (double)in[i], (double)px[i], want);
            }
        }
    }
    px[0] = NAN; px[1] = INFINITY; px[2] = -INFINITY; px[3] = -0.0f;
    pvri_wire_round_trip(px, 1, PVRI_PIECE_F16);
    cr_expect(isnan(px[0]) && isinf(px[1]) && px[1] > 0 && isinf(px[2]) && px[2] < 0 && px[3] == 0 && signbit(px[3]));
}

Test(codec, wire_u8_rounds_and_clamps)
{
    float px[4] = {0.0f, 1.0f, 0.5f, 0.25f}, q[4] = {-0.3f, 1.7f, NAN, 0.998f};
    pvri_wire_round_trip(px, 1, PVRI_PIECE_U8);
    cr_expect(px[0] == 0.0f && px[1] == 1.0f);
    cr_expect(px[2] == 128.0f / 255.0f && px[3] == 64.0f / 255.0f, "%g %g", (double)px[2], (double)px[3]);
    pvri_wire_round_trip(q, 1, PVRI_PIECE_U8);
    cr_expect(q[0] == 0.0f && q[1] == 1.0f && q[2] == 0.0f && q[3] == 254.0f / 255.0f, "%g %g %g %g", (double)q[0], (double)q[1],
              (double)q[2], (double)q[3]);
    for (int i = 0; i <= 255; i++) { /* every level comes back as itself */
        float v = (float)i / 255.0f, w = v;
        float a[4] = {v, v, v, w};
        pvri_wire_round_trip(a, 1, PVRI_PIECE_U8);
        cr_assert(a[0] == v, "level %d: %g", i, (double)a[0]);
    }
}

Test(codec, wire_chunks_blend_as_their_round_trip)
{
    static const unsigned wires[] = {0, PVRI_PIECE_F16, PVRI_PIECE_U8};
    int f, wi, it;
    for (wi = 0; wi < 3; wi++)
        for (f = 0; f < 3; f++)
            for (it = 0; it < 3; it++) {
                static const int fills[] = {20, 60, 100};
                int w = 700 + (int)(tc_rand() % 300), h = 20 + (int)(tc_rand() % 30), front = (int)(tc_rand() % 2);
                pvr_image *src = tc_image(w, h), *rt = tc_image(w, h), *d1 = tc_image(w, h), *d2 = tc_image(w, h),
                          *c1 = tc_image(w, h);
                pvr_rect full = {0, 0, w, h}, r = {3, 1, w - 2, h - 1};
                size_t chunk = pvri_chunk_bytes(w, h), cap = pvri_chunk_cap(w, chunk);
                unsigned char *buf = malloc(cap), *ref = malloc(pvri_piece_bytes(r));
                int n = pvri_stream_chunks(r, chunk), k, sparse_any = 0;
                cr_assert(buf && ref);
                cr_assert_gt(n, 1, "%dx%d: want several chunks", w, h);
                tc_fill(src, fills[f]);
                tc_fill(d1, 70);
                memcpy(pvr_image_pixels(d2), pvr_image_cpixels(d1), (size_t)w * (size_t)h * 16);
                memcpy(pvr_image_pixels(rt), pvr_image_cpixels(src), (size_t)w * (size_t)h * 16);
                pvri_wire_round_trip(pvr_image_pixels(rt), (size_t)w * (size_t)h, wires[wi]);
                pvr_image_set_active(rt, full);
                tc_fill(c1, 100);
                for (k = 0; k < n; k++) {
                    uint64_t px;
                    int sparse;
                    pvr_rect got;
                    size_t len = pvri_chunk_pack(src, r, k, 1, wires[wi], buf, &px, &sparse);
                    cr_assert_leq(len, cap);
                    sparse_any |= sparse;
                    cr_assert_eq(pvri_piece_validate(buf, len, full, 2, &got, NULL), PVR_OK, "wire %u chunk %d", wires[wi], k);
                    cr_assert_eq(!!(buf[1] & 1), k < n - 1, "MORE flag of chunk %d of %d", k, n);
                    pvri_piece_blend(d1, got, buf, front);
                    pvri_piece_copy(c1, got, buf);
                    /* every truncation is refused */
                    if (k == 0)
                        for (size_t cut = 0; cut < len; cut += 1 + len / 40)
                            cr_assert_eq(pvri_piece_validate(buf, cut, full, 2, &got, NULL), PVR_EPROTO);
                }
                /* the truth: the round-tripped pixels as one float32 piece */
                {
                    size_t len = pvri_piece_pack(rt, r, 0, ref, NULL, NULL);
                    pvr_rect got;
                    cr_assert_eq(pvri_piece_validate(ref, len, full, 2, &got, NULL), PVR_OK);
                    pvri_piece_blend(d2, got, ref, front);
                }
                cr_expect(memcmp(pvr_image_cpixels(d1), pvr_image_cpixels(d2), (size_t)w * (size_t)h * 16) == 0,
                          "wire %u fill %d: chunks blend differently from their round trip", wires[wi], fills[f]);
                cr_expect(tc_same_rect(c1, rt, r), "wire %u fill %d: chunks copy differently", wires[wi], fills[f]);
                if (fills[f] < 50) cr_expect(sparse_any, "fill %d: no sparse chunk", fills[f]);
                free(buf);
                free(ref);
                pvr_image_destroy(src); pvr_image_destroy(rt); pvr_image_destroy(d1); pvr_image_destroy(d2);
                pvr_image_destroy(c1);
            }
}
