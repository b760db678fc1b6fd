/*
 * composite-only.c - pvr as a compositor only (pvr/compositor.h).
 *
 * Every rank draws its own layer, as a host renderer would: here a disc
 * of 8-bit straight RGBA, translucent, whose bounding box is the layer's
 * active rectangle (only those pixels travel). The host knows the
 * visibility order and passes it explicitly, front to back; it changes
 * every frame (the ranks' discs rotate through the depths). pvr
 * composites the layers with any strategy and delivers the image, 8-bit
 * over a background colour, to the last rank, which writes the last frame
 * as a PAM file (P7, RGB_ALPHA).
 *
 *   composite-only [--transport NAME] [-s WxH] [-n FRAMES] [-c STRATEGY] [-o OUT.pam]
 *
 * One process without --transport (or $PVR_TRANSPORT as pvr-run sets it);
 * with it, every rank runs this program:
 *   pvr-run -n 4 -t shm -- composite-only --transport shm -o out.pam
 *
 * Layer of rank r of p on a W x H image: centre (W (r+1) / (p+1), H/2 -
 * H/8 for even r, + H/8 for odd r), radius min(W, H) / 3, colour
 * palette[r % 6], alpha 170. Frame f's order: rank (i + f) mod p at
 * position i. Background (0.1, 0.1, 0.15), opaque.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <pvr/pvr.h>

static const unsigned char palette[6][3] = {{230, 60, 50}, {60, 200, 80}, {50, 110, 230},
                                            {240, 200, 40}, {200, 60, 220}, {40, 210, 220}};

/* Rank r's disc into px (W x H RGBA8, straight); returns its bounding box. */
static pvr_rect draw_layer(unsigned char *px, int w, int h, int r, int p)
{
    long cx = (long)w * (r + 1) / (p + 1), cy = h / 2 + (r % 2 ? h / 8 : -(h / 8)), rad = (w < h ? w : h) / 3;
    pvr_rect box = {(int)(cx - rad), (int)(cy - rad), (int)(cx + rad + 1), (int)(cy + rad + 1)};
    if (box.x0 < 0) box.x0 = 0;
    if (box.y0 < 0) box.y0 = 0;
    if (box.x1 > w) box.x1 = w;
    if (box.y1 > h) box.y1 = h;
    for (int y = box.y0; y < box.y1; y++)
        for (int x = box.x0; x < box.x1; x++) {
            long dx = 2 * x + 1 - 2 * cx, dy = 2 * y + 1 - 2 * cy;
            unsigned char *q = px + 4 * ((size_t)y * (size_t)w + (size_t)x);
            int in = dx * dx + dy * dy <= 4 * rad * rad;
            q[0] = palette[r % 6][0];
            q[1] = palette[r % 6][1];
            q[2] = palette[r % 6][2];
            q[3] = in ? 170 : 0;
        }
    return box;
}

int main(int argc, char **argv)
{
    const char *tname = getenv("PVR_TRANSPORT"), *strategy = "auto", *path = NULL;
    int w = 320, h = 200, frames = 5, rank = 0, p = 1, rc = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--transport") && i + 1 < argc) tname = argv[++i];
        else if (!strcmp(argv[i], "-s") && i + 1 < argc && sscanf(argv[++i], "%dx%d", &w, &h) == 2) continue;
        else if (!strcmp(argv[i], "-n") && i + 1 < argc) frames = atoi(argv[++i]);
        else if (!strcmp(argv[i], "-c") && i + 1 < argc) strategy = argv[++i];
        else if (!strcmp(argv[i], "-o") && i + 1 < argc) path = argv[++i];
        else {
            fprintf(stderr, "usage: composite-only [--transport NAME] [-s WxH] [-n FRAMES] [-c STRATEGY] [-o OUT.pam]\n");
            return 2;
        }
    }
    if (w < 1 || h < 1 || w > 16384 || h > 16384 || frames < 1) {
        fprintf(stderr, "composite-only: bad size %dx%d or frame count %d\n", w, h, frames);
        return 2;
    }

    /* --- the pvr calls: open, create, one run per frame, destroy, close --- */
    pvr_err err = {{0}};
    pvr_transport *t = NULL;
    pvr_compositor *pc = NULL;
    if (tname && pvr_transport_open(tname, NULL, &t, &err)) {
        fprintf(stderr, "composite-only: transport %s: %s\n", tname, err.msg);
        return 1;
    }
    if (t) {
        rank = pvr_transport_rank(t);
        p = pvr_transport_size(t);
    }
    unsigned char *layer = calloc((size_t)w * (size_t)h, 4), *image = calloc((size_t)w * (size_t)h, 4);
    int *order = malloc((size_t)p * sizeof *order);
    const float bg[4] = {0.1f, 0.1f, 0.15f, 1.0f};
    if (!layer || !image || !order || pvr_compositor_create(t, w, h, strategy, &pc, &err)) {
        fprintf(stderr, "composite-only: %s\n", err.msg[0] ? err.msg : "out of memory");
        rc = 1;
    }
    for (int f = 0; f < frames && !rc; f++) {
        pvr_rect box = draw_layer(layer, w, h, rank, p); /* the host draws its layer */
        for (int i = 0; i < p; i++) order[i] = (i + f) % p; /* and knows the order */
        pvr_layer in = {PVR_PIXELS_RGBA8_STRAIGHT, NULL, layer, &box, 0, NULL, NULL};
        pvr_output out = {p - 1, PVR_PIXELS_RGBA8_STRAIGHT, NULL, image, bg};
        if (pvr_compositor_run(pc, &in, order, &out, NULL, &err)) {
            fprintf(stderr, "composite-only: rank %d frame %d: %s\n", rank, f, err.msg);
            rc = 1;
        }
    }
    pvr_compositor_destroy(pc);
    pvr_transport_close(t);
    /* --- end of the pvr calls --- */

    if (!rc && rank == p - 1 && path) {
        FILE *fp = fopen(path, "wb");
        if (!fp || fprintf(fp, "P7\nWIDTH %d\nHEIGHT %d\nDEPTH 4\nMAXVAL 255\nTUPLTYPE RGB_ALPHA\nENDHDR\n", w, h) < 0 ||
            fwrite(image, 4, (size_t)w * (size_t)h, fp) != (size_t)w * (size_t)h || fclose(fp) != 0) {
            fprintf(stderr, "composite-only: cannot write %s\n", path);
            rc = 1;
        } else {
            printf("composite-only: %d frames of %d layers composited on rank %d, last one in %s\n", frames, p, rank,
                   path);
        }
    }
    free(layer);
    free(image);
    free(order);
    return rc;
}
