/*
 * test_cli_camera.c - pvr-render's cameras: --up turns the orbit camera
 * about that axis (the image equals the --eye/--focus/--up camera computed
 * here by hand), and a camera that cannot be made is refused with its
 * cause ("eye equals focus", "parallel to the view direction", "the zero
 * vector"), not a generic message.
 */
#include <criterion/criterion.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include "pvr/pvr.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define RENDER PVR_BUILD_DIR "/bin/pvr-render"
#define SCENE "builtin:head"
#define COMMON "-s 48x40 --tf transparent --ert 1 --threads 1"

static char dir[256];

static void setup(void)
{
    snprintf(dir, sizeof dir, "/tmp/pvr-cli-cam-XXXXXX");
    cr_assert(mkdtemp(dir) != NULL);
}

static void teardown(void)
{
    char cmd[512];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0) cr_log_warn("cleanup of %s failed", dir);
}

/* pvr-render ARGS (a shell fragment) with a time bound: exit status, and
 * stdout + stderr in out. */
static int run(const char *args, char *out, size_t cap)
{
    char cmd[4096], log[300];
    FILE *f;
    size_t n;
    int st;
    snprintf(log, sizeof log, "%s/log.txt", dir);
    snprintf(cmd, sizeof cmd, "cd '%s' && timeout 60 %s %s >'%s' 2>&1", dir, RENDER, args, log);
    st = system(cmd);
    f = fopen(log, "r");
    n = f ? fread(out, 1, cap - 1, f) : 0;
    out[n] = 0;
    if (f) fclose(f);
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
}

static pvr_image *render_to(const char *args, const char *name)
{
    char cmd[3072], out[8192], p[512];
    pvr_image *img = NULL;
    pvr_err e;
    int rc;
    snprintf(cmd, sizeof cmd, "%s -o %s", args, name);
    rc = run(cmd, out, sizeof out);
    cr_assert_eq(rc, 0, "pvr-render %s: exit %d: %s", cmd, rc, out);
    snprintf(p, sizeof p, "%s/%s", dir, name);
    cr_assert_eq(pvr_image_read(p, &img, &e), PVR_OK, "%s", e.msg);
    return img;
}

static void expect_refused(const char *args, const char *needle)
{
    char cmd[3072], out[8192], p[512];
    struct stat sb;
    int rc;
    snprintf(cmd, sizeof cmd, "%s %s -o out.png", SCENE, args);
    rc = run(cmd, out, sizeof out);
    cr_expect(rc != 0 && rc < 128, "'%s' should fail cleanly, got %d: %s", args, rc, out);
    cr_expect(strstr(out, needle) != NULL, "'%s': the message should say '%s'; got: %s", args, needle, out);
    snprintf(p, sizeof p, "%s/out.png", dir);
    cr_expect(stat(p, &sb) != 0, "'%s' left an output file", args);
}

TestSuite(cli_camera, .init = setup, .fini = teardown, .timeout = 120);

/* The world box pvr-render orbits: the one-process context's. */
static void scene_box(double lo[3], double hi[3])
{
    pvr_volume *v;
    pvr_ctx *ctx;
    pvr_err e;
    cr_assert_eq(pvr_volume_open(SCENE, &v, &e), PVR_OK, "%s", e.msg);
    cr_assert_eq(pvr_ctx_create(NULL, NULL, &ctx, &e), PVR_OK, "%s", e.msg);
    cr_assert_eq(pvr_ctx_distribute(ctx, v, NULL, &e), PVR_OK, "%s", e.msg);
    pvr_ctx_volume_box(ctx, lo, hi);
    pvr_ctx_destroy(ctx);
    pvr_volume_destroy(v);
}

/* --azimuth A --elevation E --up 0,1,0 is the look-at camera with the eye
 * at distance r / sin(fov/2) from the centre (fov 30, the narrower angle:
 * the image is wider than tall) in direction
 * cos E (cos A z + sin A x) + sin E y, and +y up. */
Test(cli_camera, orbit_up_is_the_hand_made_lookat)
{
    static const double views[][2] = {{30, 20}, {110, -35}};
    double lo[3], hi[3], ctr[3], r = 0, d;
    int k;
    size_t i;
    scene_box(lo, hi);
    for (k = 0; k < 3; k++) {
        ctr[k] = 0.5 * (lo[k] + hi[k]);
        r += 0.25 * (hi[k] - lo[k]) * (hi[k] - lo[k]);
    }
    r = sqrt(r);
    d = r / sin(30 * M_PI / 360.0);
    for (i = 0; i < sizeof views / sizeof views[0]; i++) {
        double a = views[i][0] * M_PI / 180, e = views[i][1] * M_PI / 180, eye[3], diff;
        char args[2048];
        pvr_image *orbit, *look, *classic;
        eye[0] = ctr[0] + d * cos(e) * sin(a);
        eye[1] = ctr[1] + d * sin(e);
        eye[2] = ctr[2] + d * cos(e) * cos(a);
        snprintf(args, sizeof args, "%s %s --azimuth %g --elevation %g --up 0,1,0", SCENE, COMMON, views[i][0],
                 views[i][1]);
        orbit = render_to(args, "orbit.exr");
        snprintf(args, sizeof args, "%s %s --eye %.17g,%.17g,%.17g --focus %.17g,%.17g,%.17g --up 0,1,0", SCENE, COMMON,
                 eye[0], eye[1], eye[2], ctr[0], ctr[1], ctr[2]);
        look = render_to(args, "look.exr");
        snprintf(args, sizeof args, "%s %s --azimuth %g --elevation %g", SCENE, COMMON, views[i][0], views[i][1]);
        classic = render_to(args, "classic.exr");
        diff = pvr_image_max_abs_diff(orbit, look);
        cr_expect(diff <= 1e-5, "view %zu: --up 0,1,0 orbit and the hand-made look-at differ by %g", i, diff);
        cr_expect(pvr_image_max_abs_diff(orbit, classic) > 1e-3, "view %zu: --up 0,1,0 changed nothing", i);
        pvr_image_destroy(orbit);
        pvr_image_destroy(look);
        pvr_image_destroy(classic);
    }
}

/* --up 0,0,-1 is the default axis: the same image as no --up. */
Test(cli_camera, up_minus_z_is_the_default_orbit)
{
    pvr_image *a = render_to(SCENE " " COMMON " --azimuth 40 --elevation 15 --up 0,0,-1", "a.exr");
    pvr_image *b = render_to(SCENE " " COMMON " --azimuth 40 --elevation 15", "b.exr");
    cr_expect_eq(pvr_image_max_abs_diff(a, b), 0.0);
    pvr_image_destroy(a);
    pvr_image_destroy(b);
}

Test(cli_camera, camera_refusals_name_the_cause)
{
    expect_refused("--eye 1,2,3 --focus 1,2,3", "eye equals focus (1, 2, 3)");
    expect_refused("--eye 0,0,5 --focus 0,0,0 --up 0,0,1", "is parallel to the view direction");
    expect_refused("--eye 0,0,5 --focus 0,0,0 --up 0,0,0", "up is the zero vector");
    expect_refused("--up 0,0,0", "up is the zero vector");
    expect_refused("--up 0,0,0 --azimuth 10", "cannot place the orbit camera");
}
