/*
 * test_api_null.c - every public call survives NULL handles, NULL outputs
 * and out-of-range indices: statuses say PVR_EINVAL (or the documented
 * code), accessors return 0 / NULL / empty, and out-of-range lookups fill
 * their outputs with zeros instead of reading past the end. Each group is
 * its own test, so a crash names the group.
 */
#include <criterion/criterion.h>
#include <stdint.h>
#include <math.h>
#include <string.h>
#include "pvr/pvr.h"

TestSuite(api_null, .timeout = 60);

Test(api_null, volume)
{
    int d[3] = {7, 7, 7};
    double sp[3] = {7, 7, 7}, r[2] = {7, 7};
    pvr_volume *v = NULL;
    pvr_volume_destroy(NULL);
    pvr_volume_dims(NULL, d);
    cr_expect(d[0] == 0 && d[1] == 0 && d[2] == 0);
    pvr_volume_dims(NULL, NULL);
    pvr_volume_spacing(NULL, sp);
    cr_expect(sp[0] == 0 && sp[1] == 0 && sp[2] == 0);
    pvr_volume_origin(NULL, sp);
    pvr_volume_origin(NULL, NULL);
    cr_expect_null(pvr_volume_data(NULL));
    cr_expect_null(pvr_volume_cdata(NULL));
    cr_expect_eq(pvr_volume_bytes(NULL), 0);
    cr_expect_eq(pvr_volume_get(NULL, 0, 0, 0), 0.0);
    pvr_volume_range(NULL, r);
    cr_expect(r[0] == 0 && r[1] == 0);
    pvr_volume_range(NULL, NULL);
    pvr_volume_touch(NULL);
    cr_expect_eq(pvr_volume_set_range(NULL, r), PVR_EINVAL);
    cr_expect_eq(pvr_volume_create(PVR_UINT8, NULL, NULL, NULL, &v, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_create(PVR_UINT8, d, NULL, NULL, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_open(NULL, &v, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_open("builtin:head", NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_builtin_head(NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_marschner_lobb(8, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_volume_shells(8, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_raw_spec_parse(NULL, d, NULL, NULL, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_voxel_type_parse(NULL, NULL), PVR_EINVAL);
    cr_expect_not_null(pvr_voxel_type_name((pvr_voxel_type)99));
    cr_expect_eq(pvr_voxel_size((pvr_voxel_type)99), 0);
    /* Out of range on a real volume. */
    cr_assert_eq(pvr_volume_marschner_lobb(8, &v, NULL), PVR_OK);
    cr_expect_eq(pvr_volume_get(v, -1, 0, 0), 0.0);
    cr_expect_eq(pvr_volume_get(v, 8, 0, 0), 0.0);
    cr_expect_eq(pvr_volume_get(v, 0, 0, 1 << 30), 0.0);
    pvr_volume_destroy(v);
}

Test(api_null, image)
{
    pvr_image *img = NULL;
    pvr_rect r;
    cr_expect_eq(pvr_image_create(4, 4, NULL), PVR_EINVAL);
    pvr_image_destroy(NULL);
    cr_expect_eq(pvr_image_width(NULL), 0);
    cr_expect_eq(pvr_image_height(NULL), 0);
    cr_expect_null(pvr_image_pixels(NULL));
    cr_expect_null(pvr_image_cpixels(NULL));
    r = pvr_image_active(NULL);
    cr_expect(pvr_rect_empty(r));
    pvr_image_set_active(NULL, r);
    pvr_image_clear(NULL);
    cr_expect_eq(pvr_image_over(NULL, NULL), PVR_EINVAL);
    cr_assert_eq(pvr_image_create(4, 4, &img), PVR_OK);
    cr_expect_eq(pvr_image_over(img, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_image_over(NULL, img), PVR_EINVAL);
    cr_expect(isinf(pvr_image_max_abs_diff(NULL, img)) || pvr_image_max_abs_diff(NULL, img) < 0);
    /* An active rectangle outside the image is clipped, never trusted. */
    r.x0 = -5;
    r.y0 = -5;
    r.x1 = 100;
    r.y1 = 100;
    pvr_image_set_active(img, r);
    r = pvr_image_active(img);
    cr_expect(r.x0 >= 0 && r.y0 >= 0 && r.x1 <= 4 && r.y1 <= 4);
    pvr_image_clear(img);
    cr_expect_eq(pvr_image_write(NULL, "x.png", NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_image_write(img, NULL, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_image_read(NULL, &img, NULL), PVR_EINVAL);
    pvr_image_destroy(img);
    cr_expect_eq(pvr_image_create_shared(NULL, 4, 4, &img), PVR_EINVAL);
    cr_expect_eq(pvr_image_compare(NULL, NULL, NULL), PVR_EINVAL);
}

Test(api_null, tf)
{
    double rgba[4] = {7, 7, 7, 7}, range[2] = {0, 1};
    pvr_tf *tf = NULL;
    pvr_tf_destroy(NULL);
    cr_expect_eq(pvr_tf_create(0, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_tf_copy(NULL, &tf), PVR_EINVAL);
    cr_expect_eq(pvr_tf_relative(NULL), 0);
    cr_expect_eq(pvr_tf_add_rgb(NULL, 0, 0, 0, 0), PVR_EINVAL);
    cr_expect_eq(pvr_tf_add_alpha(NULL, 0, 0), PVR_EINVAL);
    cr_expect_eq(pvr_tf_rgb_count(NULL), 0);
    cr_expect_eq(pvr_tf_alpha_count(NULL), 0);
    pvr_tf_eval(NULL, 0.5, range, rgba);
    cr_expect(rgba[0] == 0 && rgba[1] == 0 && rgba[2] == 0 && rgba[3] == 0);
    pvr_tf_eval(NULL, 0.5, range, NULL);
    cr_expect_eq(pvr_tf_max_alpha(NULL, 0, 1, range), 0.0);
    cr_expect_eq(pvr_tf_preset(NULL, &tf), PVR_EINVAL);
    cr_expect_eq(pvr_tf_preset("opaque", NULL), PVR_EINVAL);
    cr_expect_eq(pvr_tf_open(NULL, &tf, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_tf_parse_paraview(NULL, 0, &tf, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_tf_read_paraview(NULL, &tf, NULL), PVR_EINVAL);
}

Test(api_null, camera)
{
    double z[3] = {0, 0, 0}, one[3] = {1, 1, 1}, o[3], dvec[3], px = 7, py = 7;
    pvr_camera cam;
    cr_expect_eq(pvr_camera_lookat(NULL, z, one, one, 30, 0, 8, 8), PVR_EINVAL);
    cr_expect_eq(pvr_camera_lookat(&cam, NULL, one, one, 30, 0, 8, 8), PVR_EINVAL);
    cr_expect_eq(pvr_camera_orbit(NULL, z, one, 0, 0, 1, 30, 0, 8, 8), PVR_EINVAL);
    cr_expect_eq(pvr_camera_update(NULL), PVR_EINVAL);
    pvr_camera_ray(NULL, 0, 0, o, dvec);
    cr_expect_eq(pvr_camera_project(NULL, z, &px, &py), 0);
}

Test(api_null, decomp)
{
    int g[3] = {16, 16, 16}, lo[3] = {7, 7, 7}, hi[3] = {7, 7, 7}, order[4] = {7, 7, 7, 7};
    double sp[3] = {1, 1, 1}, org[3] = {0, 0, 0};
    pvr_decomp *d = NULL;
    pvr_decomp_node nd;
    pvr_camera cam;
    pvr_decomp_destroy(NULL);
    cr_expect_eq(pvr_decomp_create(NULL, 2, &d, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_decomp_create(g, 2, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_decomp_create(g, 0, &d, NULL), PVR_EINVAL);
    cr_expect_null(d);
    cr_expect_eq(pvr_decomp_create(g, -1, &d, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_decomp_create(g, (1 << 20) + 1, &d, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_decomp_size(NULL), 0);
    cr_expect_eq(pvr_decomp_nodes(NULL), 0);
    pvr_decomp_brick(NULL, 0, lo, hi);
    cr_expect(lo[0] == 0 && hi[0] == 0 && lo[2] == 0 && hi[2] == 0);
    pvr_decomp_order(NULL, NULL, sp, org, order);
    pvr_decomp_order(NULL, NULL, sp, org, NULL);
    memset(&nd, 0x55, sizeof nd);
    pvr_decomp_node_get(NULL, 0, &nd);
    cr_expect(nd.n == 0 && nd.lo_child == -1 && nd.hi_child == -1);
    cr_expect_eq(pvr_decomp_low_first(NULL, 0, NULL, sp, org), 0);
    /* Out of range on a real tree: zeros, never a read past the arrays. */
    cr_assert_eq(pvr_decomp_create(g, 3, &d, NULL), PVR_OK);
    lo[0] = hi[0] = 7;
    pvr_decomp_brick(d, 99, lo, hi);
    cr_expect(lo[0] == 0 && hi[0] == 0, "rank 99 of 3 gave a box");
    pvr_decomp_brick(d, -1, lo, hi);
    cr_expect(lo[1] == 0 && hi[1] == 0);
    pvr_decomp_brick(d, 0, NULL, NULL);
    memset(&nd, 0x55, sizeof nd);
    pvr_decomp_node_get(d, 1000, &nd);
    cr_expect(nd.n == 0 && nd.lo_child == -1 && nd.hi_child == -1, "node 1000 gave a node");
    pvr_decomp_node_get(d, -1, &nd);
    cr_expect(nd.n == 0);
    pvr_decomp_node_get(d, 0, NULL);
    cr_assert_eq(pvr_camera_orbit(&cam, org, (double[3]){16, 16, 16}, 10, 10, 1, 30, 0, 8, 8), PVR_OK);
    cr_expect_eq(pvr_decomp_low_first(d, 1000, &cam, sp, org), 0);
    /* exactly one past the last node and the last rank: refused, not read */
    cr_expect_eq(pvr_decomp_low_first(d, pvr_decomp_nodes(d), &cam, sp, org), 0);
    cr_expect_eq(pvr_decomp_low_first(d, -1, &cam, sp, org), 0);
    memset(&nd, 0x55, sizeof nd);
    pvr_decomp_node_get(d, pvr_decomp_nodes(d), &nd);
    cr_expect(nd.n == 0 && nd.lo_child == -1 && nd.hi_child == -1, "node nnodes gave a node");
    lo[0] = hi[0] = 7;
    pvr_decomp_brick(d, 3, lo, hi);
    cr_expect(lo[0] == 0 && hi[0] == 0, "rank 3 of 3 gave a box");
    pvr_decomp_order(d, NULL, sp, org, order); /* no camera: nothing written, no crash */
    pvr_decomp_destroy(d);
}

Test(api_null, ctx_and_frame)
{
    pvr_ctx *c = NULL;
    double lo[3] = {7, 7, 7}, hi[3] = {7, 7, 7};
    int ilo[3] = {7, 7, 7}, ihi[3] = {7, 7, 7};
    pvr_err e;
    pvr_ctx_destroy(NULL);
    cr_expect_eq(pvr_ctx_create(NULL, "binary-swap", NULL, &e), PVR_EINVAL);
    cr_expect_eq(pvr_ctx_rank(NULL), 0);
    cr_expect_eq(pvr_ctx_size(NULL), 0);
    cr_expect_eq(pvr_ctx_set_compositor(NULL, "serial"), PVR_EINVAL);
    pvr_ctx_set_threads(NULL, 2);
    pvr_ctx_set_composite_flags(NULL, 0);
    cr_expect_eq(pvr_ctx_distribute(NULL, NULL, NULL, &e), PVR_EINVAL);
    pvr_ctx_volume_box(NULL, lo, hi);
    cr_expect(lo[0] == 0 && hi[0] == 0);
    pvr_ctx_brick_box(NULL, ilo, ihi);
    cr_expect(ilo[0] == 0 && ihi[0] == 0);
    cr_expect_eq(pvr_ctx_frame(NULL, NULL, NULL, NULL, NULL, NULL, &e), PVR_EINVAL);
    /* A context before distribute: boxes are empty, not garbage. */
    cr_assert_eq(pvr_ctx_create(NULL, "binary-swap", &c, &e), PVR_OK);
    pvr_ctx_volume_box(c, lo, hi);
    cr_expect(lo[0] == 0 && hi[0] == 0);
    pvr_ctx_brick_box(c, ilo, ihi);
    cr_expect(ilo[0] == 0 && ihi[0] == 0);
    cr_expect_eq(pvr_ctx_set_compositor(c, NULL), PVR_OK); /* NULL = the default strategy */
    cr_expect_eq(pvr_ctx_set_compositor(c, "no-such"), PVR_EINVAL);
    pvr_ctx_destroy(c);
}

Test(api_null, render_and_brick)
{
    pvr_brick *b = NULL;
    int lo[3] = {7, 7, 7}, hi[3] = {7, 7, 7};
    double wl[3] = {7, 7, 7}, wh[3] = {7, 7, 7}, val = 7, g[3], L[3] = {7, 7, 7};
    pvr_rect r;
    pvr_shading sh;
    cr_expect_eq(pvr_render_params_check(NULL, NULL), PVR_EINVAL);
    pvr_render_params_default(NULL);
    cr_expect_eq(pvr_shading_parse(NULL, &sh), PVR_EINVAL);
    cr_expect_eq(pvr_shading_parse("phong", NULL), PVR_EINVAL);
    cr_expect_not_null(pvr_shading_name((pvr_shading)99));
    pvr_light_dir(NULL, NULL, L);
    cr_expect(isfinite(L[0]) && isfinite(L[1]) && isfinite(L[2]));
    cr_expect_eq(pvr_brick_create(NULL, lo, hi, NULL, &b, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_brick_create_from(NULL, NULL, NULL, NULL, lo, hi, NULL, &b, NULL), PVR_EINVAL);
    pvr_brick_destroy(NULL);
    pvr_brick_owned(NULL, lo, hi);
    cr_expect(lo[0] == 0 && hi[0] == 0);
    pvr_brick_world_box(NULL, wl, wh);
    cr_expect(wl[0] == 0 && wh[0] == 0);
    pvr_brick_volume_box(NULL, wl, wh);
    {
        int mlo[3] = {7, 7, 7}, mcd[3] = {7, 7, 7};
        uint64_t cnt = 7;
        pvr_brick_macrocell_grid(NULL, mlo, mcd);
        cr_expect(mlo[0] == 0 && mlo[1] == 0 && mlo[2] == 0 && mcd[0] == 0 && mcd[1] == 0 && mcd[2] == 0,
                  "a NULL brick has an empty macrocell grid at 0 (%d %d %d, %d %d %d)", mlo[0], mlo[1], mlo[2], mcd[0],
                  mcd[1], mcd[2]);
        pvr_brick_macrocell_grid(NULL, NULL, NULL); /* no outputs: nothing to write */
        cr_expect_eq(pvr_brick_nonempty_cells(NULL, NULL, NULL, NULL, &cnt, NULL), PVR_EINVAL);
    }
    r = pvr_brick_footprint(NULL, NULL);
    cr_expect(pvr_rect_empty(r));
    cr_expect_eq(pvr_render_brick(NULL, NULL, NULL, NULL, NULL, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_brick_sample(NULL, wl, &val, g), PVR_EINVAL);
    pvr_brick_stored_box(NULL, NULL, NULL, NULL, NULL);
    cr_expect_eq(pvr_render_reference(NULL, NULL, NULL, NULL, NULL, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_choose_settings(NULL, NULL, NULL, NULL, 0.1, 32, NULL, NULL, NULL, NULL, NULL), PVR_EINVAL);
    pvr_reference_params_default(NULL);
    pvr_scratch_free(NULL);
}

Test(api_null, composite_and_transport)
{
    pvr_rect piece = {0, 0, 0, 0};
    pvr_composite_job job;
    pvr_transport *t = NULL;
    char buf[8];
    size_t n;
    memset(&job, 0, sizeof job);
    cr_expect_eq(pvr_composite(NULL, &job, NULL, &piece, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_composite("binary-swap", NULL, NULL, &piece, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_composite("binary-swap", &job, NULL, &piece, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_gather_image_job(NULL, NULL, piece, NULL, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_gather_image(NULL, NULL, piece, NULL, NULL, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_compositor_available(NULL), 0);
    cr_expect_eq(pvr_transport_available(NULL), 0);
    cr_expect_eq(pvr_transport_open(NULL, NULL, &t, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_transport_open("shm", NULL, NULL, NULL), PVR_EINVAL);
    pvr_transport_close(NULL);
    pvr_transport_config_default(NULL);
    cr_expect_eq(pvr_transport_rank(NULL), -1);
    cr_expect_eq(pvr_transport_size(NULL), 0);
    cr_expect_eq(pvr_transport_caps(NULL), 0u);
    cr_expect_not_null(pvr_transport_name(NULL));
    cr_expect_not_null(pvr_transport_errmsg(NULL));
    cr_expect_eq(pvr_transport_timeout(NULL), 0);
    cr_expect_eq(pvr_transport_set_timeout(NULL, 10), PVR_EINVAL);
    cr_expect_eq(pvr_send(NULL, 0, 0, buf, 1), PVR_EINVAL);
    cr_expect_eq(pvr_recv(NULL, 0, 0, buf, sizeof buf, &n), PVR_EINVAL);
    cr_expect_eq(pvr_sendrecv(NULL, 0, 0, buf, 1, 0, 0, buf, 1, &n), PVR_EINVAL);
    cr_expect_eq(pvr_transport_expose(NULL, 8, NULL), PVR_EINVAL);
    cr_expect_eq(pvr_transport_unexpose(NULL), PVR_EINVAL);
    cr_expect_eq(pvr_put(NULL, 0, 0, buf, 1), PVR_EINVAL);
    cr_expect_eq(pvr_get(NULL, 0, 0, buf, 1), PVR_EINVAL);
    cr_expect_eq(pvr_fence(NULL), PVR_EINVAL);
    cr_expect_null(pvr_transport_peer_window(NULL, 0));
    cr_expect_eq(pvr_transport_window_len(NULL), 0);
    cr_expect_eq(pvr_notify(NULL, 0, 0), PVR_EINVAL);
    cr_expect_eq(pvr_wait(NULL, 0, 0), PVR_EINVAL);
    cr_expect_eq(pvr_barrier(NULL), PVR_EINVAL);
    cr_expect_eq(pvr_bcast(NULL, 0, buf, 1), PVR_EINVAL);
    cr_expect_eq(pvr_gatherv(NULL, 0, buf, 1, NULL, NULL), PVR_EINVAL);
}
