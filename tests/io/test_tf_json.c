/*
 * test_tf_json.c - ParaView transfer-function JSON: values at and between
 * control points (checked against hand-computed linear interpolation of
 * the JSON's own numbers), the default ramp, array handling, files, and
 * every error.
 */
#include <criterion/criterion.h>
#include <string.h>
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
    cr_expect_eq(pvr_tf_rgb_count(tf), 3);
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
    /* Colour halfway between the first two points. */
    eval(tf, 0, c);
    cr_expect_float_eq(c[0], (0.23 + 0.865) / 2, 1e-12);
    cr_expect_float_eq(c[1], (0.299 + 0.865) / 2, 1e-12);
    cr_expect_float_eq(c[2], (0.754 + 0.865) / 2, 1e-12);
    cr_expect_float_eq(c[3], 0.25 * 1000.0 / 1200.0, 1e-12);
    eval(tf, 2000, c);
    cr_expect_float_eq(c[0], (0.865 + 0.706) / 2, 1e-12);
    cr_expect_float_eq(c[2], (0.865 + 0.150) / 2, 1e-12);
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
    cr_expect_float_eq(c[1], 0.016, 1e-12);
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
