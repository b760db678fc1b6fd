/*
 * test_tf_json.c - ParaView transfer-function JSON: values at and between
 * control points (checked against hand-computed linear interpolation of
 * the JSON's own numbers), the default ramp, array handling, files, and
 * every error.
 */
#include <criterion/criterion.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include "tio.h"

TestSuite(tfjson, .init = tio_setup, .fini = tio_teardown, .timeout = 60);

static const double NORANGE[2] = {0.0, 1.0}; /* unused: data-unit TFs */

static void eval(const pvr_tf *tf, double x, double rgba[4]) { pvr_tf_eval(tf, x, NORANGE, rgba); }

static pvr_tf *parse_ok(const char *js)
{
    pvr_tf *tf = NULL;
    pvr_err err = {""};
    pvr_status s = pvr_tf_parse_paraview(js, strlen(js), &tf, &err);
    cr_assert_eq(s, PVR_OK, "%s (%s)", pvr_status_name(s), err.msg);
    cr_assert_not_null(tf);
    return tf;
}

/* A ParaView 5.x "Export Transfer Function" file, trimmed. */
static const char *const PV_EXPORT =
    "[\n {\n  \"ColorSpace\" : \"Diverging\",\n  \"Name\" : \"Preset 1\",\n"
    "  \"NanColor\" : [1, 1, 0],\n"
    "  \"Points\" : [ -1000, 0, 0.5, 0, 200, 0.25, 0.5, 0, 3000, 1, 0.5, 0 ],\n"
    "  \"RGBPoints\" : [ -1000, 0.23, 0.299, 0.754, 1000, 0.865, 0.865, 0.865, 3000, 0.706, 0.016, 0.150 ]\n"
    " }\n]\n";

Test(tfjson, paraview_export_at_and_between_points)
{
    pvr_tf *tf = parse_ok(PV_EXPORT);
    double c[4];
    cr_expect_eq(pvr_tf_relative(tf), 0);
    cr_expect_gt(pvr_tf_rgb_count(tf), 3, "the Diverging segments are resampled");
    cr_expect_eq(pvr_tf_alpha_count(tf), 3);
    eval(tf, -1000, c);
    cr_expect_float_eq(c[0], 0.23, 1e-12);
    cr_expect_float_eq(c[1], 0.299, 1e-12);
    cr_expect_float_eq(c[2], 0.754, 1e-12);
    cr_expect_float_eq(c[3], 0.0, 1e-12);
    eval(tf, 1000, c);
    cr_expect_float_eq(c[0], 0.865, 1e-12);
    /* Opacity at 1000: between (200, .25) and (3000, 1). */
    cr_expect_float_eq(c[3], 0.25 + (1000.0 - 200.0) / 2800.0 * 0.75, 1e-12);
    eval(tf, 200, c);
    cr_expect_float_eq(c[3], 0.25, 1e-12);
    /* "Diverging": halfway between the first two points is not the RGB
     * mean (0.5475, 0.582, 0.8095) but Moreland's Msh interpolation, the
     * grey end taking the blue's hue spun (values computed by hand with
     * the formulas of Moreland 2009 and VTK's sRGB/Lab constants). */
    eval(tf, 0, c);
    cr_expect_float_eq(c[0], 0.553401, 1e-3);
    cr_expect_float_eq(c[1], 0.688811, 1e-3);
    cr_expect_float_eq(c[2], 0.995169, 1e-3);
    cr_expect_float_eq(c[3], 0.25 * 1000.0 / 1200.0, 1e-12);
    eval(tf, -500, c);
    cr_expect_float_eq(c[0], 0.383542, 1e-3);
    cr_expect_float_eq(c[1], 0.509510, 1e-3);
    cr_expect_float_eq(c[2], 0.917411, 1e-3);
    eval(tf, 2000, c);
    cr_expect_float_eq(c[0], 0.958130, 1e-3);
    cr_expect_float_eq(c[1], 0.602819, 1e-3);
    cr_expect_float_eq(c[2], 0.481968, 1e-3);
    /* End values are held outside. */
    eval(tf, 1e6, c);
    cr_expect_float_eq(c[0], 0.706, 1e-12);
    cr_expect_float_eq(c[3], 1.0, 1e-12);
    eval(tf, -1e6, c);
    cr_expect_float_eq(c[2], 0.754, 1e-12);
    pvr_tf_destroy(tf);
}

Test(tfjson, single_object_default_ramp)
{
    pvr_tf *tf = parse_ok("{\"RGBPoints\": [10, 0, 0, 0,  30, 1, 0.5, 0]}");
    double c[4];
    eval(tf, 10, c);
    cr_expect_float_eq(c[3], 0.0, 1e-12);
    eval(tf, 30, c);
    cr_expect_float_eq(c[3], 1.0, 1e-12);
    eval(tf, 15, c);
    cr_expect_float_eq(c[3], 0.25, 1e-12);
    cr_expect_float_eq(c[0], 0.25, 1e-12);
    cr_expect_float_eq(c[1], 0.125, 1e-12);
    pvr_tf_destroy(tf);
}

Test(tfjson, unsorted_points_and_single_point)
{
    pvr_tf *tf = parse_ok("{\"RGBPoints\": [30, 1, 1, 1,  10, 0, 0, 0]}");
    double c[4];
    eval(tf, 20, c);
    cr_expect_float_eq(c[0], 0.5, 1e-12);
    cr_expect_float_eq(c[3], 0.5, 1e-12);
    pvr_tf_destroy(tf);
    tf = parse_ok("{\"RGBPoints\": [5, 0.2, 0.4, 0.6]}");
    eval(tf, -3, c);
    cr_expect_float_eq(c[1], 0.4, 1e-12);
    cr_expect_float_eq(c[3], 1.0, 1e-12);
    pvr_tf_destroy(tf);
}

Test(tfjson, first_object_with_rgbpoints_wins)
{
    pvr_tf *tf = parse_ok("[1, {\"Name\": \"no points\"}, {\"RGBPoints\": [0, 1, 0, 0, 1, 1, 0, 0]},"
                          " {\"RGBPoints\": [0, 0, 0, 1, 1, 0, 0, 1]}]");
    double c[4];
    eval(tf, 0.5, c);
    cr_expect_float_eq(c[0], 1.0, 1e-12);
    cr_expect_float_eq(c[2], 0.0, 1e-12);
    pvr_tf_destroy(tf);
}

Test(tfjson, not_nul_terminated)
{
    /* Only len bytes may be read: the parser must stop at len. */
    const char js[] = "{\"RGBPoints\": [0, 0, 0, 0, 1, 1, 1, 1]}GARBAGE";
    pvr_tf *tf = NULL;
    cr_assert_eq(pvr_tf_parse_paraview(js, strlen(js) - 7, &tf, NULL), PVR_OK);
    pvr_tf_destroy(tf);
}

Test(tfjson, read_file)
{
    char p[TIO_PATH_MAX];
    pvr_tf *tf = NULL;
    pvr_err err = {""};
    double c[4];
    tio_write_file(tio_path(p, "pv.json"), PV_EXPORT, strlen(PV_EXPORT), "wb");
    cr_assert_eq(pvr_tf_read_paraview(p, &tf, &err), PVR_OK, "%s", err.msg);
    eval(tf, 3000, c);
    cr_expect_float_eq(c[1], 0.016, 1e-12); /* the end point exactly as given */
    pvr_tf_destroy(tf);
    tf = NULL;
    cr_expect_eq(pvr_tf_read_paraview(tio_path(p, "none.json"), &tf, &err), PVR_ENOENT);
    cr_expect(strstr(err.msg, "none.json"));
    cr_expect_null(tf);
    tio_write_file(tio_path(p, "empty.json"), "", 0, "wb");
    cr_expect_eq(pvr_tf_read_paraview(p, &tf, &err), PVR_EFORMAT);
    cr_expect(strstr(err.msg, "empty.json"), "%s", err.msg);
    tio_write_file(tio_path(p, "bad.json"), "[{\"RGBPoints\": [0,2,0,0]}]", 26, "wb");
    cr_expect_eq(pvr_tf_read_paraview(p, &tf, &err), PVR_EFORMAT);
    cr_expect(strstr(err.msg, "bad.json") && strstr(err.msg, "outside"), "%s", err.msg);
    cr_expect_eq(pvr_tf_read_paraview(tio_dir(), &tf, &err), PVR_EIO);
}

struct bad_json {
    const char *js;
    const char *needle;
};

Test(tfjson, errors)
{
    static const struct bad_json b[] = {
        {"{\"RGBPoints\": [0, 0, 0, 0,", "offset"},
        {"not json at all", "offset 0"},
        {"[{\"RGBPoints\": [0, 0, 0, 0]}] trailing", NULL},
        {"{}", "RGBPoints"},
        {"[]", "RGBPoints"},
        {"[{\"Points\": [0, 0, 0.5, 0]}]", "RGBPoints"},
        {"42", "neither"},
        {"{\"RGBPoints\": 5}", "not an array"},
        {"{\"RGBPoints\": []}", "at least one point"},
        {"{\"RGBPoints\": [0, 0, 0]}", "at least one point"},
        {"{\"RGBPoints\": [0, 0, 0, 0, 1, 1]}", "multiple of 4"},
        {"{\"RGBPoints\": [0, 0, 0, 0, 1, 1, 1, \"1\"]}", "[7] is not a number"},
        {"{\"RGBPoints\": [0, 0, null, 0]}", "not a number"},
        {"{\"RGBPoints\": [0, 0, 1.5, 0]}", "outside [0,1]"},
        {"{\"RGBPoints\": [0, -0.1, 0, 0]}", "outside [0,1]"},
        {"{\"RGBPoints\": [1e999, 0, 0, 0]}", "not finite"},
        {"{\"RGBPoints\": [0, 0, 0, 0], \"Points\": [0, 0.5, 0.5]}", "Points"},
        {"{\"RGBPoints\": [0, 0, 0, 0], \"Points\": [0, 0.5, 0.5, 0, 1]}", "multiple of 4"},
        {"{\"RGBPoints\": [0, 0, 0, 0], \"Points\": [0, 1.5, 0.5, 0]}", "opacity"},
        {"{\"RGBPoints\": [0, 0, 0, 0], \"Points\": [0, 0.5, \"m\", 0]}", "not a number"},
        {"{\"RGBPoints\": [0, 0, 0, 0], \"Points\": []}", "at least one point"},
        {"{\"RGBPoints\": [0, 0, 0, 0], \"Points\": {}}", "not an array"},
    };
    size_t i;
    for (i = 0; i < sizeof b / sizeof b[0]; i++) {
        pvr_tf *tf = (pvr_tf *)1;
        pvr_err err = {""};
        pvr_status s = pvr_tf_parse_paraview(b[i].js, strlen(b[i].js), &tf, &err);
        cr_expect_eq(s, PVR_EFORMAT, "'%s': %s (%s)", b[i].js, pvr_status_name(s), err.msg);
        cr_expect_null(tf, "'%s': output not cleared", b[i].js);
        cr_expect(err.msg[0], "'%s': no message", b[i].js);
        if (b[i].needle) cr_expect(strstr(err.msg, b[i].needle), "'%s': '%s' lacks '%s'", b[i].js, err.msg, b[i].needle);
    }
    {
        pvr_tf *tf;
        cr_expect_eq(pvr_tf_parse_paraview("", 0, &tf, NULL), PVR_EFORMAT);
        cr_expect_eq(pvr_tf_parse_paraview(NULL, 3, &tf, NULL), PVR_EINVAL);
        cr_expect_eq(pvr_tf_parse_paraview("{}", 2, NULL, NULL), PVR_EINVAL);
    }
}

Test(tfjson, error_offset_is_where_json_breaks)
{
    /* The break is at byte 15 ("x"); cJSON reports it there. */
    const char js[] = "{\"RGBPoints\": [x]}";
    pvr_tf *tf;
    pvr_err err = {""};
    cr_assert_eq(pvr_tf_parse_paraview(js, strlen(js), &tf, &err), PVR_EFORMAT);
    cr_expect(strstr(err.msg, "offset 15"), "%s", err.msg);
}

/* n points "x,r,g,b" / "x,a,0.5,0" with x = n .. 1 (descending). */
static char *descending_json(int n, size_t *len)
{
    size_t cap = (size_t)n * 64 + 64, o = 0;
    char *b = malloc(cap);
    int i;
    cr_assert(b);
    o += (size_t)sprintf(b + o, "{\"RGBPoints\": [");
    for (i = 0; i < n; i++)
        o += (size_t)sprintf(b + o, "%s%d,%g,0,1", i ? "," : "", n - i, (double)(i % 2));
    o += (size_t)sprintf(b + o, "], \"Points\": [");
    for (i = 0; i < n; i++) o += (size_t)sprintf(b + o, "%s%d,%g,0.5,0", i ? "," : "", n - i, (double)(i % 3) / 2.0);
    o += (size_t)sprintf(b + o, "]}");
    *len = o;
    return b;
}

/* The frame protocol carries at most PVR_TF_MAX_POINTS a curve; before, a
 * longer TF parsed (after an O(n^2) insertion of minutes for 10^6 points)
 * and every frame then failed with "update: bad header from rank 0". Now
 * the parser says so at once. */
Test(tfjson, more_points_than_a_frame_carries_fail_at_parse_time)
{
    size_t len;
    char *js = descending_json(PVR_TF_MAX_POINTS + 1, &len);
    pvr_tf *tf = (pvr_tf *)1;
    pvr_err err = {""};
    cr_expect_eq(pvr_tf_parse_paraview(js, len, &tf, &err), PVR_ERANGE);
    cr_expect_null(tf);
    cr_expect(strstr(err.msg, "65537 points") && strstr(err.msg, "65536") && strstr(err.msg, "RGBPoints"), "%s",
              err.msg);
    free(js);
}

/* Exactly the limit, in descending order: accepted and sorted right. */
Test(tfjson, the_limit_in_descending_order_parses_sorted)
{
    const int n = PVR_TF_MAX_POINTS;
    size_t len;
    char *js = descending_json(n, &len);
    pvr_tf *tf = NULL;
    pvr_err err = {""};
    double c[4];
    int x;
    cr_assert_eq(pvr_tf_parse_paraview(js, len, &tf, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvr_tf_rgb_count(tf), n);
    cr_expect_eq(pvr_tf_alpha_count(tf), n);
    /* point i has x = n - i: red = i % 2, alpha = (i % 3) / 2 */
    for (x = 1; x <= n; x += 997) {
        int i = n - x;
        eval(tf, (double)x, c);
        cr_expect_eq(c[0], (double)(i % 2), "x %d red %g", x, c[0]);
        cr_expect_eq(c[3], (double)(i % 3) / 2.0, "x %d alpha %g", x, c[3]);
    }
    eval(tf, 1.5, c); /* between x = 1 (i = n-1) and x = 2 (i = n-2) */
    cr_expect_float_eq(c[0], 0.5 * ((n - 1) % 2) + 0.5 * ((n - 2) % 2), 1e-12);
    pvr_tf_destroy(tf);
    free(js);
}

/* Equal x keep file order: a step from the first to the last. */
Test(tfjson, equal_positions_keep_file_order)
{
    pvr_tf *tf = parse_ok("{\"RGBPoints\": [0,0,0,0, 1,1,0,0, 1,0,1,0, 2,0,0,1]}");
    double c[4];
    eval(tf, 0.5, c);
    cr_expect_float_eq(c[0], 0.5, 1e-12, "below 1: towards the first point at 1 (red)");
    eval(tf, 1.0, c);
    cr_expect(c[0] == 0.0 && c[1] == 1.0, "at 1: the last point at 1 (green): %g %g", c[0], c[1]);
    pvr_tf_destroy(tf);
}

/* A FIFO or a device as the TF file: refused unread (a FIFO blocked). */
Test(tfjson, fifo_and_devices_refused_unread)
{
    char p[TIO_PATH_MAX];
    pvr_tf *tf = (pvr_tf *)1;
    pvr_err err = {""};
    tio_path(p, "tf.fifo");
    cr_assert_eq(mkfifo(p, 0600), 0);
    cr_expect_eq(pvr_tf_read_paraview(p, &tf, &err), PVR_EIO);
    cr_expect_null(tf);
    cr_expect(strstr(err.msg, "FIFO") && strstr(err.msg, "tf.fifo"), "%s", err.msg);
    cr_expect_eq(pvr_tf_read_paraview("/dev/zero", &tf, &err), PVR_EIO);
    cr_expect(strstr(err.msg, "character device"), "%s", err.msg);
    cr_expect_eq(pvr_tf_open("/dev/urandom", &tf, &err), PVR_EIO);
    cr_expect(strstr(err.msg, "/dev/urandom"), "%s", err.msg);
}

/* A file over the 64 MiB limit is refused by its size, unread. */
Test(tfjson, oversized_file_refused_by_size)
{
    char p[TIO_PATH_MAX];
    pvr_tf *tf = NULL;
    pvr_err err = {""};
    tio_write_file(tio_path(p, "big.json"), "[", 1, "wb");
    tio_truncate(p, (long)(65 << 20)); /* sparse */
    cr_expect_eq(pvr_tf_read_paraview(p, &tf, &err), PVR_EFORMAT);
    cr_expect(strstr(err.msg, "68157440 bytes") != NULL, "%s", err.msg);
}

/* The same two colours in RGB: the plain mean. */
Test(tfjson, rgb_space_is_linear)
{
    pvr_tf *tf = parse_ok("{\"ColorSpace\": \"RGB\", \"RGBPoints\": [0, 0.23, 0.299, 0.754, 1, 0.865, 0.865, 0.865]}");
    double c[4];
    eval(tf, 0.5, c);
    cr_expect_float_eq(c[0], (0.23 + 0.865) / 2, 1e-12);
    cr_expect_float_eq(c[2], (0.754 + 0.865) / 2, 1e-12);
    cr_expect_eq(pvr_tf_rgb_count(tf), 2, "RGB needs no resampling");
    pvr_tf_destroy(tf);
}

/* Red to blue in Lab: L*a*b* interpolated, the green channel clipped at 0
 * (computed by hand: sRGB -> linear -> XYZ (D65) -> Lab and back). */
Test(tfjson, lab_space)
{
    pvr_tf *tf = parse_ok("{\"ColorSpace\": \"Lab\", \"RGBPoints\": [10, 1, 0, 0, 20, 0, 0, 1]}");
    double c[4];
    eval(tf, 15, c);
    cr_expect_float_eq(c[0], 0.790313, 1e-3, "%g", c[0]);
    cr_expect_float_eq(c[1], 0.0, 1e-3);
    cr_expect_float_eq(c[2], 0.535188, 1e-3, "%g", c[2]);
    eval(tf, 13, c);
    cr_expect_float_eq(c[0], 0.888820, 1e-3, "%g", c[0]);
    cr_expect_float_eq(c[2], 0.356901, 1e-3, "%g", c[2]);
    eval(tf, 10, c);
    cr_expect_float_eq(c[0], 1.0, 1e-12);
    eval(tf, 20, c);
    cr_expect_float_eq(c[2], 1.0, 1e-12);
    pvr_tf_destroy(tf);
}

/* Two saturated ends of distant hue: white (M = 88 at least) in between;
 * the cool-warm map's middle is Moreland's published grey 0.865. */
Test(tfjson, diverging_puts_white_between_saturated_ends)
{
    pvr_tf *tf = parse_ok("{\"ColorSpace\": \"Diverging\", \"RGBPoints\": [0, 0.230, 0.299, 0.754, 1, 0.706, 0.016, 0.150]}");
    double c[4];
    eval(tf, 0.5, c);
    cr_expect_float_eq(c[0], 0.865, 1e-3, "%g", c[0]);
    cr_expect_float_eq(c[1], 0.865, 1e-3, "%g", c[1]);
    cr_expect_float_eq(c[2], 0.865, 1e-3, "%g", c[2]);
    eval(tf, 0.25, c);
    cr_expect_float_eq(c[0], 0.553194, 1e-3);
    cr_expect_float_eq(c[1], 0.689038, 1e-3);
    cr_expect_float_eq(c[2], 0.995441, 1e-3);
    pvr_tf_destroy(tf);
}

/* Opacity midpoint and sharpness (vtkPiecewiseFunction's curve). */
Test(tfjson, opacity_midpoint_and_sharpness)
{
    double c[4];
    /* midpoint 0.25, sharpness 0: halfway (0.5) reached at x = 25, then linear to 1 at 100 */
    pvr_tf *tf = parse_ok("{\"RGBPoints\": [0, 1, 1, 1, 100, 1, 1, 1], \"Points\": [0, 0, 0.25, 0, 100, 1, 0.5, 0]}");
    eval(tf, 25, c);
    cr_expect_float_eq(c[3], 0.5, 1e-3);
    eval(tf, 12.5, c);
    cr_expect_float_eq(c[3], 0.25, 1e-3);
    eval(tf, 62.5, c);
    cr_expect_float_eq(c[3], 0.75, 1e-3);
    pvr_tf_destroy(tf);
    /* sharpness 1: a step at the midpoint (x = 70) */
    tf = parse_ok("{\"RGBPoints\": [0, 1, 1, 1, 100, 1, 1, 1], \"Points\": [0, 0.1, 0.7, 1, 100, 0.9, 0.5, 0]}");
    eval(tf, 69.9, c);
    cr_expect_float_eq(c[3], 0.1, 1e-9);
    eval(tf, 70.1, c);
    cr_expect_float_eq(c[3], 0.9, 1e-9);
    pvr_tf_destroy(tf);
    /* sharpness 0.5: the Hermite curve, computed by hand (s' = 0.5 (2s)^6,
     * end slopes 0.5 (y1 - y0)) */
    tf = parse_ok("{\"RGBPoints\": [0, 1, 1, 1, 10, 1, 1, 1], \"Points\": [0, 0.2, 0.5, 0.5, 10, 0.8, 0.5, 0]}");
    eval(tf, 3, c);
    cr_expect_float_eq(c[3], 0.207481, 1e-3, "%g", c[3]);
    eval(tf, 5, c);
    cr_expect_float_eq(c[3], 0.5, 1e-3, "%g", c[3]);
    pvr_tf_destroy(tf);
    tf = parse_ok("{\"RGBPoints\": [0, 1, 1, 1, 10, 1, 1, 1], \"Points\": [0, 0.2, 0.7, 0.5, 10, 0.8, 0.5, 0]}");
    eval(tf, 8, c);
    cr_expect_float_eq(c[3], 0.785148, 1e-3, "%g", c[3]);
    eval(tf, 7, c);
    cr_expect_float_eq(c[3], 0.5, 1e-3, "%g", c[3]);
    pvr_tf_destroy(tf);
}

Test(tfjson, bad_color_space_and_midpoint_are_named)
{
    pvr_tf *tf = NULL;
    pvr_err err = {""};
    const char *js = "{\"ColorSpace\": \"Step\", \"RGBPoints\": [0, 0, 0, 0, 1, 1, 1, 1]}";
    cr_expect_eq(pvr_tf_parse_paraview(js, strlen(js), &tf, &err), PVR_EFORMAT);
    cr_expect(strstr(err.msg, "Step") && strstr(err.msg, "Diverging"), "%s", err.msg);
    js = "{\"ColorSpace\": 3, \"RGBPoints\": [0, 0, 0, 0, 1, 1, 1, 1]}";
    cr_expect_eq(pvr_tf_parse_paraview(js, strlen(js), &tf, &err), PVR_EFORMAT);
    cr_expect(strstr(err.msg, "ColorSpace"), "%s", err.msg);
    js = "{\"RGBPoints\": [0, 0, 0, 0, 1, 1, 1, 1], \"Points\": [0, 0, 1.5, 0, 1, 1, 0.5, 0]}";
    cr_expect_eq(pvr_tf_parse_paraview(js, strlen(js), &tf, &err), PVR_EFORMAT);
    cr_expect(strstr(err.msg, "midpoint"), "%s", err.msg);
    cr_expect_null(tf);
}
