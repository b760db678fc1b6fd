/*
 * fuzz_piece.c - libFuzzer harness for the image-piece wire format that
 * the compositors decode on every received piece (lib/composite.c,
 * declared in lib/composite/composite.h): dense and sparse (run-length)
 * pieces, and in-place headers (PVRI_PIECE_WINDOW), which without a
 * load/store transport must be refused with a message, never followed.
 *
 * Input: 1 flag byte, 4 bytes choosing a region inside a 40x24 image
 * (x0, y0, x1, y1, each reduced modulo the image size + 1), then the rest.
 *   flags bit 2 clear - decode: the rest is a piece as it came off the
 *     wire, copied into a malloc'd buffer of exactly its length (ASan sees
 *     any read past it). pvri_piece_check; whatever it accepts must lie in
 *     the region, and is blended (bit 0: in front / behind) or, with bit 1,
 *     copied into the image.
 *   flags bit 2 set - round trip: the rest fills the region's pixels as
 *     floats (the rest of the image stays 0, zero bytes make the empty
 *     pixels sparse runs skip); the region is packed (sparse allowed with
 *     bit 3), the piece must validate, be no larger than the dense form,
 *     and copied into a fresh image it must give back every pixel (bit for
 *     bit, except that -0 may come back as +0 for an empty pixel).
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "composite/composite.h"

#define FZ_W 40
#define FZ_H 24

static int fz_same(float a, float b)
{
    return memcmp(&a, &b, sizeof a) == 0 || (a == 0 && b == 0);
}

static void fz_roundtrip(pvr_rect region, int sparse, const uint8_t *data, size_t len)
{
    pvr_image *a = NULL, *b = NULL;
    pvr_rect r;
    pvr_err err;
    unsigned char *buf;
    size_t cap = pvri_piece_bytes(region), n, k = 0;
    uint64_t pixels = 0;
    int was_sparse = 0, x, y, ch;
    if (pvr_image_create(FZ_W, FZ_H, &a) || pvr_image_create(FZ_W, FZ_H, &b)) abort();
    if (!pvr_rect_empty(region)) {
        float *px = pvr_image_pixels(a);
        for (y = region.y0; y < region.y1; y++)
            for (x = region.x0; x < region.x1; x++)
                for (ch = 0; ch < 4; ch++, k += 4) {
                    float v = 0;
                    if (k + 4 <= len) memcpy(&v, data + k, 4);
                    px[4 * ((size_t)y * FZ_W + (size_t)x) + (size_t)ch] = v;
                }
        pvr_image_set_active(a, region);
    }
    if (!(buf = malloc(cap))) abort();
    n = pvri_piece_pack(a, region, sparse, buf, &pixels, &was_sparse);
    if (n > cap) abort(); /* never larger than the dense form */
    memset(&err, 0, sizeof err);
    if (pvri_piece_validate(buf, n, region, 1, &r, &err) != PVR_OK) abort(); /* our own piece must pass */
    pvri_piece_copy(b, r, buf);
    {
        const float *pa = pvr_image_cpixels(a), *pb = pvr_image_cpixels(b);
        for (k = 0; k < (size_t)FZ_W * FZ_H * 4; k++)
            if (!fz_same(pa[k], pb[k])) abort();
    }
    free(buf);
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    pvri_comp c;
    pvr_err err;
    pvr_image *img = NULL;
    pvr_rect region, r;
    unsigned char *buf;
    size_t len;
    int flags;
    if (size < 5) return 0;
    flags = data[0];
    region.x0 = data[1] % (FZ_W + 1);
    region.y0 = data[2] % (FZ_H + 1);
    region.x1 = data[3] % (FZ_W + 1);
    region.y1 = data[4] % (FZ_H + 1);
    data += 5;
    len = size - 5;
    if (flags & 4) {
        if (region.x1 < region.x0 || region.y1 < region.y0) return 0;
        fz_roundtrip(region, (flags & 8) != 0, data, len);
        return 0;
    }
    buf = malloc(len ? len : 1);
    if (!buf) return 0;
    if (len) memcpy(buf, data, len);
    memset(&c, 0, sizeof c);
    memset(&err, 0, sizeof err);
    c.err = &err;
    c.rank = 0;
    c.p = 2;
    if (pvr_image_create(FZ_W, FZ_H, &img)) abort();
    c.img = img; /* as in every strategy; c.t NULL: no window to read from */
    if (pvri_piece_check(&c, 1, buf, len, region, &r) == PVR_OK) {
        if (!pvr_rect_empty(r)) {
            if (r.x0 < region.x0 || r.y0 < region.y0 || r.x1 > region.x1 || r.y1 > region.y1) abort();
            if (r.x0 < 0 || r.y0 < 0 || r.x1 > FZ_W || r.y1 > FZ_H) abort();
        }
        if (flags & 2) pvri_piece_copy(img, r, buf);
        else (void)pvri_piece_blend(img, r, buf, flags & 1);
    } else if (!err.msg[0]) {
        abort();
    }
    pvr_image_destroy(img);
    free(buf);
    return 0;
}
