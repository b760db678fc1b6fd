/*
 * dist_check - one rank of a distributed-render check.
 *
 *   dist_check --transport NAME [--scene SPEC] [--size WxH] [--shading M] [--tf T]
 *              [--ortho] [--az D] [--el D] [--zoom Z] [--rate R] [--ert A]
 *              [--strategies a,b,c] [--tol T] [--jitter] [--balance cost|time]
 *
 * Rank 0 reads the scene and distributes it; every strategy renders the
 * same frame; rank 0 compares each final image with the single-process
 * render of the whole volume (and the strategies with each other) and
 * prints "dist: STRATEGY maxdiff D bytes_max B". Exit 0 when every image is
 * within tol, 1 otherwise, 2 on a setup error.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"

int main(int argc, char **argv)
{
    const char *tname = getenv("PVR_TRANSPORT"), *scene = "builtin:shells:40", *shading = "phong", *tfname = "transparent";
    const char *strategies = "serial,direct-send,binary-swap";
    int w = 96, h = 80, ortho = 0, i, rank, fails = 0, have_look = 0, min_idle = 0;
    double look[6];
    int preint = 0, noskip = 0, jitter = 0;
    pvr_balance balance = PVR_BALANCE_CELLS;
    double light[3] = {0, 0, 0};
    double az = 30, el = 20, zoom = 1, rate = 1.3, ert = 1, tol = 1e-5;
    pvr_transport *t = NULL;
    pvr_ctx *ctx = NULL;
    pvr_volume *vol = NULL;
    pvr_tf *tf = NULL;
    pvr_image *img = NULL, *ref = NULL, *first = NULL;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_err e = {{0}};
    pvr_status s;
    char list[256], *tok, *save;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--ortho")) { ortho = 1; continue; }
        if (!strcmp(a, "--preint")) { preint = 1; continue; }
        if (!strcmp(a, "--no-skip")) { noskip = 1; continue; }
        if (!strcmp(a, "--jitter")) { jitter = 1; continue; }
        if (!v) { fprintf(stderr, "dist_check: %s needs a value\n", a); return 2; }
        i++;
        if (!strcmp(a, "--transport")) tname = v;
        else if (!strcmp(a, "--scene")) scene = v;
        else if (!strcmp(a, "--size")) { if (sscanf(v, "%dx%d", &w, &h) != 2) return 2; }
        else if (!strcmp(a, "--shading")) shading = v;
        else if (!strcmp(a, "--tf")) tfname = v;
        else if (!strcmp(a, "--az")) az = atof(v);
        else if (!strcmp(a, "--el")) el = atof(v);
        else if (!strcmp(a, "--zoom")) zoom = atof(v);
        else if (!strcmp(a, "--rate")) rate = atof(v);
        else if (!strcmp(a, "--ert")) ert = atof(v);
        else if (!strcmp(a, "--tol")) tol = atof(v);
        else if (!strcmp(a, "--strategies")) strategies = v;
        else if (!strcmp(a, "--balance")) {
            if (!v) return 2;
            balance = !strcmp(v, "cost") ? PVR_BALANCE_COST : !strcmp(v, "time") ? PVR_BALANCE_TIME : PVR_BALANCE_CELLS;
        }
        else if (!strcmp(a, "--min-idle")) min_idle = atoi(v);
        else if (!strcmp(a, "--light")) {
            if (sscanf(v, "%lf,%lf,%lf", &light[0], &light[1], &light[2]) != 3) return 2;
        }
        else if (!strcmp(a, "--lookat")) { /* eye and focus as fractions of the volume box */
            if (sscanf(v, "%lf,%lf,%lf,%lf,%lf,%lf", &look[0], &look[1], &look[2], &look[3], &look[4], &look[5]) != 6)
                return 2;
            have_look = 1;
        }
        else { fprintf(stderr, "dist_check: unknown option %s\n", a); return 2; }
    }
    if (!tname) { fprintf(stderr, "dist_check: no --transport\n"); return 2; }
    if ((s = pvr_transport_open(tname, NULL, &t, &e))) {
        fprintf(stderr, "dist_check: open %s: %s\n", tname, e.msg);
        return 2;
    }
    rank = pvr_transport_rank(t);
    if (rank == 0 && getenv("PVR_JOB")) printf("job %s\n", getenv("PVR_JOB"));
    if ((s = pvr_ctx_create(t, "serial", &ctx, &e))) goto fail;
    pvr_ctx_set_balance(ctx, balance);
    if (rank == 0) {
        if ((s = pvr_volume_open(scene, &vol, &e))) goto fail;
        if ((s = pvr_tf_preset(tfname, &tf))) goto fail;
    }
    if ((s = pvr_ctx_distribute(ctx, vol, NULL, &e))) goto fail;
    pvr_render_params_default(&rp);
    rp.rate = rate;
    rp.ert = ert;
    rp.preintegrate = preint;
    rp.skip_empty = !noskip;
    rp.jitter = jitter;
    memcpy(rp.light, light, sizeof light);
    if (pvr_shading_parse(shading, &rp.shading)) { fprintf(stderr, "bad shading\n"); goto fail; }
    {
        double lo[3], hi[3];
        pvr_ctx_volume_box(ctx, lo, hi);
        if (have_look) {
            double eye[3], foc[3], up[3] = {0, 0, -1};
            int a;
            for (a = 0; a < 3; a++) {
                eye[a] = lo[a] + look[a] * (hi[a] - lo[a]);
                foc[a] = lo[a] + look[3 + a] * (hi[a] - lo[a]);
            }
            s = pvr_camera_lookat(&cam, eye, foc, up, 8, ortho, w, h);
        } else {
            s = pvr_camera_orbit(&cam, lo, hi, az, el, zoom, 30, ortho, w, h);
        }
        if (s) goto fail;
    }
    if (rank == 0) {
        int d[3], l0[3] = {0, 0, 0}, h0[3];
        pvr_brick *b;
        pvr_volume_dims(vol, d);
        h0[0] = d[0] - 1; h0[1] = d[1] - 1; h0[2] = d[2] - 1;
        if ((s = pvr_brick_create(vol, l0, h0, NULL, &b, &e))) goto fail;
        pvr_image_create(w, h, &ref);
        /* the reference is the plain path: no skipping of any kind */
        pvr_image_create(w, h, &img);
        pvr_image_create(w, h, &first);
        {
            pvr_render_params plain = rp;
            plain.skip_empty = 0;
            s = pvr_render_brick(b, tf, &cam, &plain, ref, NULL, &e);
        }
        pvr_brick_destroy(b);
        if (s) goto fail;
    }
    snprintf(list, sizeof list, "%s", strategies);
    for (tok = strtok_r(list, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        pvr_frame_stats st;
        if ((s = pvr_ctx_set_compositor(ctx, tok))) { fprintf(stderr, "unknown strategy %s\n", tok); goto fail; }
        if ((s = pvr_ctx_frame(ctx, &cam, tf, &rp, img, &st, &e))) goto fail;
        if (rank == 0) {
            double d = pvr_image_max_abs_diff(ref, img), d2 = 0, amax = 0;
            int n;
            const float *px = pvr_image_cpixels(ref);
            for (n = 0; n < w * h; n++) if (px[4 * n + 3] > amax) amax = px[4 * n + 3];
            if (tok == list) memcpy(pvr_image_pixels(first), pvr_image_cpixels(img), (size_t)w * h * 16);
            else d2 = pvr_image_max_abs_diff(first, img);
            printf("dist: %s p %d maxdiff %.3g vs-first %.3g bytes_max %llu samples %llu max_alpha %.3f idle %d\n", tok,
                   pvr_transport_size(t), d, d2, (unsigned long long)st.max_bytes_sent,
                   (unsigned long long)st.total_samples, amax, st.ranks_idle);
            if (!(d <= tol) || !(d2 <= tol)) fails++;
            if (amax < 0.05) { fprintf(stderr, "dist: the scene shows nothing\n"); fails++; }
            if (st.ranks_idle < min_idle) {
                fprintf(stderr, "dist: %d idle ranks, wanted at least %d\n", st.ranks_idle, min_idle);
                fails++;
            }
        }
    }
    pvr_image_destroy(img); pvr_image_destroy(ref); pvr_image_destroy(first);
    pvr_tf_destroy(tf); pvr_volume_destroy(vol); pvr_ctx_destroy(ctx); pvr_transport_close(t);
    return fails ? 1 : 0;
fail:
    fprintf(stderr, "dist_check[%d]: %s: %s\n", rank, pvr_strerror(s), e.msg);
    if (rank == 0 && ctx && !vol) pvr_ctx_distribute(ctx, NULL, NULL, &e);
    pvr_image_destroy(img); pvr_image_destroy(ref); pvr_image_destroy(first);
    pvr_tf_destroy(tf); pvr_volume_destroy(vol); pvr_ctx_destroy(ctx); pvr_transport_close(t);
    return 2;
}
