/*
 * bench_render.c - `pvr-bench render`: ray-casting speed per shading mode
 * and thread count, one process.
 *
 * The brick is built once; one warm-up frame builds the per-mode caches
 * (gradients for phong). Two timings per mode: "static" renders the same
 * view again (what a renderer pays per frame when only the TF or nothing
 * changes), "orbit" turns the camera one degree per frame, as an
 * interactive session does, so gouraud pays for its per-view preshading
 * (the light is a headlight) inside the frame it is measured in.
 * Reports the median frame time, samples per second and per core, and each
 * mode's frame rate relative to phong, measured in the same run.
 */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "bench_util.h"
#include "pvr/pvr.h"

static void render_usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-bench render [--volume SPEC] [--size WxH] [--tf NAME] [--threads LIST]\n"
            "                        [--frames N] [--rate R] [--csv FILE]\n\n"
            "Frames per second and samples per second of the local ray caster for phong,\n"
            "gouraud and none (defaults: builtin:ml:256, 512x512, transparent, threads 1,2,\n"
            "5 frames).\n\n"
            "example:\n  pvr-bench render --volume builtin:ml:256 --threads 1,2 --csv render.csv\n");
}

int bench_render_main(int argc, char **argv)
{
    static const struct option lo[] = {{"volume", required_argument, 0, 'v'}, {"size", required_argument, 0, 's'},
                                       {"tf", required_argument, 0, 't'},     {"threads", required_argument, 0, 'j'},
                                       {"frames", required_argument, 0, 'n'}, {"rate", required_argument, 0, 'r'},
                                       {"csv", required_argument, 0, 'c'},    {"help", no_argument, 0, 'h'},
                                       {0, 0, 0, 0}};
    const char *vspec = "builtin:ml:256", *tfname = "transparent", *csv = NULL, *threads = "1,2";
    int w = 512, h = 512, frames = 5, c, it, im, nthr = 0, thr[16];
    double rate = 1, fps_phong[16] = {0}, fps_phong_o[16] = {0};
    pvr_volume *vol;
    pvr_tf *tf;
    pvr_brick *b;
    pvr_image *img;
    pvr_err e = {{0}};
    int dims[3], l0[3] = {0, 0, 0}, h0[3];
    double wlo[3], whi[3];
    bench_table tb;
    static const char *const head[] = {"shading", "threads", "static_s", "orbit_s", "Msamples/s/core",
                                       "fps_vs_phong_static", "fps_vs_phong_orbit", "samples"};
    FILE *cf = NULL;
    const pvr_shading modes[3] = {PVR_SHADE_PHONG, PVR_SHADE_GOURAUD, PVR_SHADE_NONE};
    char *tl, *tok, *save;
    optind = 1;
    while ((c = getopt_long(argc, argv, "v:s:t:j:n:r:c:h", lo, NULL)) != -1) {
        switch (c) {
        case 'v': vspec = optarg; break;
        case 's': if (sscanf(optarg, "%dx%d", &w, &h) != 2 || w < 1 || h < 1) { render_usage(stderr); return 2; } break;
        case 't': tfname = optarg; break;
        case 'j': threads = optarg; break;
        case 'n': frames = atoi(optarg); if (frames < 1) { render_usage(stderr); return 2; } break;
        case 'r': rate = atof(optarg); if (!(rate > 0)) { render_usage(stderr); return 2; } break;
        case 'c': csv = optarg; break;
        case 'h': render_usage(stdout); return 0;
        default: render_usage(stderr); return 2;
        }
    }
    tl = strdup(threads);
    for (tok = strtok_r(tl, ",", &save); tok && nthr < 16; tok = strtok_r(NULL, ",", &save)) thr[nthr++] = atoi(tok);
    free(tl);
    if (pvr_volume_open(vspec, &vol, &e) || pvr_tf_open(tfname, &tf, &e)) {
        fprintf(stderr, "pvr-bench render: %s\n", e.msg);
        return 1;
    }
    pvr_volume_dims(vol, dims);
    h0[0] = dims[0] - 1; h0[1] = dims[1] - 1; h0[2] = dims[2] - 1;
    if (pvr_brick_create(vol, l0, h0, NULL, &b, &e) || pvr_image_create(w, h, &img)) {
        fprintf(stderr, "pvr-bench render: %s\n", e.msg);
        return 1;
    }
    pvr_brick_volume_box(b, wlo, whi);
    if (csv && !(cf = bench_csv_open(csv, "volume,width,height,tf,shading,threads,static_s,orbit_s,msamples_s_core_static,fps_vs_phong_static,fps_vs_phong_orbit,samples"))) {
        perror(csv);
        return 1;
    }
    bench_table_init(&tb, 8, head);
    for (it = 0; it < nthr; it++)
        for (im = 0; im < 3; im++) {
            double *ft = malloc((size_t)frames * sizeof(double)), med, fps, medo, fpso;
            pvr_render_params rp;
            pvr_counters cn;
            pvr_camera cam;
            int f, pass;
            char cell[8][64];
            const char *row[8];
            pvr_render_params_default(&rp);
            rp.shading = modes[im];
            rp.threads = thr[it];
            rp.rate = rate;
            med = medo = 0;
            for (pass = 0; pass < 2; pass++) { /* 0 static, 1 orbit */
                pvr_camera_orbit(&cam, wlo, whi, -1, 30, 1, 30, 0, w, h);
                pvr_render_brick(b, tf, &cam, &rp, img, NULL, &e); /* warm-up: caches */
                for (f = 0; f < frames; f++) {
                    double t0;
                    memset(&cn, 0, sizeof cn);
                    if (pass) pvr_camera_orbit(&cam, wlo, whi, f, 30, 1, 30, 0, w, h);
                    t0 = bench_now();
                    pvr_render_brick(b, tf, &cam, &rp, img, &cn, &e);
                    ft[f] = bench_now() - t0;
                }
                if (pass) medo = bench_median(ft, (size_t)frames);
                else med = bench_median(ft, (size_t)frames);
            }
            fps = 1.0 / med;
            fpso = 1.0 / medo;
            if (modes[im] == PVR_SHADE_PHONG) {
                fps_phong[it] = fps;
                fps_phong_o[it] = fpso;
            }
            snprintf(cell[0], 64, "%s", pvr_shading_name(modes[im]));
            snprintf(cell[1], 64, "%d", thr[it]);
            snprintf(cell[2], 64, "%.4f", med);
            snprintf(cell[3], 64, "%.4f", medo);
            snprintf(cell[4], 64, "%.1f", cn.samples / med * 1e-6 / thr[it]);
            snprintf(cell[5], 64, "%.2f", fps / fps_phong[it]);
            snprintf(cell[6], 64, "%.2f", fpso / fps_phong_o[it]);
            snprintf(cell[7], 64, "%llu", (unsigned long long)cn.samples);
            for (f = 0; f < 8; f++) row[f] = cell[f];
            bench_table_row(&tb, row);
            if (cf)
                fprintf(cf, "%s,%d,%d,%s,%s,%d,%.6f,%.6f,%.3f,%.4f,%.4f,%llu\n", vspec, w, h, tfname, cell[0], thr[it],
                        med, medo, cn.samples / med * 1e-6 / thr[it], fps / fps_phong[it], fpso / fps_phong_o[it],
                        (unsigned long long)cn.samples);
            free(ft);
        }
    printf("pvr-bench render: %s %dx%dx%d -> %dx%d, tf %s, rate %g, median of %d frames\n", vspec,
           dims[0], dims[1], dims[2], w, h, tfname, rate, frames);
    bench_table_print(&tb, stdout);
    bench_table_free(&tb);
    if (cf) fclose(cf);
    pvr_image_destroy(img);
    pvr_brick_destroy(b);
    pvr_tf_destroy(tf);
    pvr_volume_destroy(vol);
    return 0;
}
