/*
 * test_launch.c - pvr-run given hostile --hosts files (issue 15, item 9):
 * /dev/zero used to spin at 100% CPU (a line never ends, the file never
 * does), a FIFO blocked for ever in open. Every case must end at once with
 * exit 2 (a bad option) and a message naming the file and what is wrong
 * with it, without starting any rank.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "hostile.h"

TestSuite(hostile_launch, .init = hst_setup, .fini = hst_teardown, .timeout = 60);

/* pvr-run -n 2 -t zmq --hosts PATH -- a rank that would say it ran */
static void launch_hosts(const char *path, const char *needle, const char *what)
{
    pvrt_result r;
    char *argv[] = {HST_RUN, "-n", "2", "-t", "zmq", "--hosts", (char *)path, "--", "sh", "-c",
                    "echo RANK-STARTED", NULL};
    hst_run(argv, NULL, 20000, &r);
    hst_expect_fail(&r, path, what);
    cr_expect_eq(r.exit_code, 2, "%s: exit %d, want 2 (bad option): %s", what, r.exit_code, r.out);
    if (needle) cr_expect(strstr(r.out, needle) != NULL, "%s: message should say '%s': %s", what, needle, r.out);
    cr_expect(strstr(r.out, "RANK-STARTED") == NULL, "%s: a rank was started: %s", what, r.out);
    pvrt_result_free(&r);
}

Test(hostile_launch, hosts_dev_zero_is_refused_not_read_forever)
{
    launch_hosts("/dev/zero", "character device", "--hosts /dev/zero");
}

Test(hostile_launch, hosts_fifo_is_refused_not_waited_on)
{
    char p[512];
    cr_assert_eq(mkfifo(hst_path(p, sizeof p, "hosts.fifo"), 0600), 0);
    launch_hosts(p, "FIFO", "--hosts FIFO");
}

Test(hostile_launch, hosts_directory_is_refused)
{
    launch_hosts(hst_dir, "directory", "--hosts DIR");
}

Test(hostile_launch, hosts_file_over_1_mib_is_refused)
{
    char p[512];
    size_t n = ((size_t)1 << 20) + 1;
    char *big = malloc(n);
    cr_assert(big);
    for (size_t i = 0; i < n; i++) big[i] = (i % 16 == 15) ? '\n' : '#';
    hst_write("big.hosts", big, n);
    free(big);
    launch_hosts(hst_path(p, sizeof p, "big.hosts"), "1048576", "--hosts of 1 MiB + 1 byte");
}

Test(hostile_launch, hosts_file_with_nul_byte_is_refused)
{
    char p[512];
    static const char data[] = "127.0.0.1:5001\n127.0.0.1:50\0002\n";
    hst_write("nul.hosts", data, sizeof data - 1);
    launch_hosts(hst_path(p, sizeof p, "nul.hosts"), "NUL", "--hosts with a NUL byte");
}

/* The bound is exact: 1 MiB is accepted (then refused for its content:
 * comment lines only, no entries). */
Test(hostile_launch, hosts_file_of_exactly_1_mib_is_read)
{
    char p[512];
    size_t n = (size_t)1 << 20;
    char *big = malloc(n);
    cr_assert(big);
    for (size_t i = 0; i < n; i++) big[i] = (i % 16 == 15) ? '\n' : '#';
    hst_write("full.hosts", big, n);
    free(big);
    launch_hosts(hst_path(p, sizeof p, "full.hosts"), "lists 0 endpoints", "--hosts of exactly 1 MiB");
}
