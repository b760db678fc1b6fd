/*
 * test_limits.c - inputs that would make pvr-render run (almost) forever
 * are refused up front with a message naming the cause.
 */
#include <criterion/criterion.h>
#include <string.h>
#include "hostile.h"

TestSuite(hostile_limits, .init = hst_setup, .fini = hst_teardown, .timeout = 120);

/* A 4x4x4 NRRD with spacings 1 1 1e-9: the step follows the smallest
 * spacing, so each ray would take ~4e9 samples (hours); it must fail at
 * once, naming the spacing. Also through pvr-run on 2 ranks. */
Test(hostile_limits, tiny_spacing_is_refused_not_sampled)
{
    static const char hdr[] = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\nspacings: 1 1 1e-9\n"
                              "encoding: raw\n\n";
    unsigned char buf[sizeof hdr - 1 + 64];
    pvrt_result r;
    memcpy(buf, hdr, sizeof hdr - 1);
    memset(buf + sizeof hdr - 1, 200, 64);
    hst_write("flat.nrrd", buf, sizeof buf);
    hst_sh("$RENDER flat.nrrd -s 64x64 -o o.png", 60000, &r);
    hst_expect_fail(&r, "spacing", "spacing 1e-9");
    cr_expect(!hst_exists("o.png"));
    pvrt_result_free(&r);
    hst_sh("$RUN -n 2 -t shm -- $RENDER flat.nrrd -s 64x64 -o o.png", 60000, &r);
    hst_expect_fail(&r, "spacing", "spacing 1e-9, 2 ranks");
    cr_expect(!hst_exists("o.png"));
    pvrt_result_free(&r);
}
