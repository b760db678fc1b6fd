/*
 * test_smoke.c - the hostile suite's own helpers behave: a clean failure
 * passes hst_expect_fail's checks, and scratch files are listed.
 */
#include <criterion/criterion.h>
#include <string.h>
#include "hostile.h"

TestSuite(hostile_helpers, .init = hst_setup, .fini = hst_teardown, .timeout = 60);

Test(hostile_helpers, clean_failure_and_extra_files)
{
    pvrt_result r;
    char first[64];
    const char *allowed[] = {"keep", NULL};
    hst_sh("echo 'no such thing' >&2; exit 3", 10000, &r);
    hst_expect_fail(&r, "no such thing", "sh");
    pvrt_result_free(&r);
    hst_write("keep", "x", 1);
    cr_expect_eq(hst_extra_files(allowed, first, sizeof first), 0);
    hst_write("other", "x", 1);
    cr_expect_eq(hst_extra_files(allowed, first, sizeof first), 1);
    cr_expect_str_eq(first, "other");
}
