/*
 * host-app.c - a minimal host application of the pvr library.
 *
 * Renders one frame of a volume (default builtin:head) and writes a PNG,
 * using only the installed public API (<pvr/pvr.h>). It is what a program
 * embedding pvr looks like, and the install test builds it against an
 * installed copy with
 *
 *     cc host-app.c $(pkg-config --cflags --libs pvr) -o host-app
 *
 * Steps: open a transport (none by default: one process; with --transport
 * or PVR_TRANSPORT as pvr-run sets it, every rank runs this program), create
 * a context, rank 0 opens the volume and distributes it, every rank renders
 * the frame, rank 0 writes the image. Every failure prints the library's
 * message and exits 1; bad options exit 2.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <pvr/pvr.h>

static void usage(FILE *f)
{
    fprintf(f,
            "usage: host-app [-o OUT.png] [-s WxH] [-t TF] [-T TRANSPORT] [VOLUME]\n"
            "\n"
            "Renders one frame of VOLUME through the pvr library's public API.\n"
            "\n"
            "  VOLUME              builtin:head (default), builtin:ml:N, builtin:shells:N,\n"
            "                      or a .nrrd/.nhdr file\n"
            "  -o OUT.png          output image (default host-app.png; .png or .exr)\n"
            "  -s WxH              image size (default 256x256)\n"
            "  -t TF               opaque | transparent | ParaView JSON file (default opaque)\n"
            "  -T TRANSPORT        mpi | shm | zmq (default: $PVR_TRANSPORT, else one process)\n"
            "  -h, --help          this text\n"
            "\n"
            "examples:\n"
            "  host-app -o head.png\n"
            "  host-app -s 512x512 -t transparent builtin:ml:64\n"
            "  pvr-run -n 4 -t shm -- host-app -o head4.png\n"
            "\n"
            "build against an installed pvr:\n"
            "  cc host-app.c $(pkg-config --cflags --libs pvr) -o host-app\n");
}

int main(int argc, char **argv)
{
    const char *spec = "builtin:head", *out = "host-app.png", *tfname = "opaque";
    const char *tname = getenv("PVR_TRANSPORT");
    int w = 256, h = 256, i, rank = 0, rc = 1;
    pvr_err err;
    pvr_status s;
    pvr_transport *t = NULL;
    pvr_ctx *ctx = NULL;
    pvr_volume *vol = NULL;
    pvr_tf *tf = NULL;
    pvr_image *img = NULL;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_frame_stats st;
    double lo[3], hi[3];

    memset(&err, 0, sizeof err);
    for (i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
            return 0;
        } else if ((!strcmp(a, "-o") || !strcmp(a, "-s") || !strcmp(a, "-t") || !strcmp(a, "-T")) && i + 1 < argc) {
            const char *v = argv[++i];
            if (a[1] == 'o') out = v;
            else if (a[1] == 't') tfname = v;
            else if (a[1] == 'T') tname = v;
            else {
                char x;
                if (sscanf(v, "%d%c%d", &w, &x, &h) != 3 || (x != 'x' && x != 'X') || w < 1 || h < 1 ||
                    w > 16384 || h > 16384) {
                    fprintf(stderr, "host-app: -s '%s': expected WxH, 1..16384 each\n", v);
                    return 2;
                }
            }
        } else if (a[0] == '-') {
            fprintf(stderr, "host-app: unknown option or missing value: '%s' (see --help)\n", a);
            return 2;
        } else {
            spec = a;
        }
    }
    if (tname && !*tname) tname = NULL;

    if (tname && (s = pvr_transport_open(tname, NULL, &t, &err))) {
        fprintf(stderr, "host-app: transport %s: %s\n", tname, err.msg[0] ? err.msg : pvr_strerror(s));
        return 1;
    }
    if (t) rank = pvr_transport_rank(t);
    if ((s = pvr_ctx_create(t, NULL, &ctx, &err))) goto fail;

    if (rank == 0) {
        if ((s = pvr_volume_open(spec, &vol, &err)) || (s = pvr_tf_open(tfname, &tf, &err))) {
            fprintf(stderr, "host-app: %s\n", err.msg[0] ? err.msg : pvr_strerror(s));
            if (t && pvr_transport_size(t) > 1) pvr_ctx_abort(ctx, &err); /* abort the job */
            goto out;
        }
    }
    if ((s = pvr_ctx_distribute(ctx, vol, NULL, &err))) goto fail;
    pvr_volume_destroy(vol); /* each rank now holds its brick */
    vol = NULL;

    if (rank == 0) {
        pvr_ctx_volume_box(ctx, lo, hi);
        if ((s = pvr_camera_orbit(&cam, lo, hi, 30, 15, 1.0, 30, 0, w, h)) || (s = pvr_image_create(w, h, &img))) {
            fprintf(stderr, "host-app: camera/image: %s\n", pvr_strerror(s));
            if (t && pvr_transport_size(t) > 1) pvr_ctx_abort(ctx, &err);
            goto out;
        }
    }
    pvr_render_params_default(&rp);
    if ((s = pvr_ctx_frame(ctx, rank == 0 ? &cam : NULL, tf, rank == 0 ? &rp : NULL, img, &st, &err))) goto fail;
    if (rank == 0) {
        if ((s = pvr_image_write(img, out, NULL, &err))) goto fail;
        printf("host-app: pvr %s, %d rank%s, %dx%d -> %s (%.1f ms render, %llu rays)\n", pvr_version(),
               st.ranks > 0 ? st.ranks : 1, st.ranks > 1 ? "s" : "", w, h, out, 1e3 * st.max_render,
               (unsigned long long)st.total_rays);
    }
    rc = 0;
    goto out;
fail:
    fprintf(stderr, "host-app[%d]: %s\n", rank, err.msg[0] ? err.msg : pvr_strerror(s));
out:
    pvr_image_destroy(img);
    pvr_tf_destroy(tf);
    pvr_volume_destroy(vol);
    pvr_ctx_destroy(ctx);
    pvr_transport_close(t);
    return rc;
}
