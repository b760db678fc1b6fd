/*
 * test_netns.c - a zmq job across two hosts for real: two network
 * namespaces made by the test (pvrtest-a-<pid>, pvrtest-b-<pid>) joined by
 * a veth pair with private addresses 10.231.X.1/24 and .2/24, one rank in
 * each, running tests/progs/zmq_nsping. The namespaces (and with them the
 * veth ends) are removed afterwards, also when the test fails. Skipped
 * where namespaces cannot be made (not root, no `ip`, no permission).
 */
#include <criterion/criterion.h>
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>
#include "zmq_util.h"

#define NSPING PVR_BUILD_DIR "/tests/progs/zmq_nsping"

static char ns_a[64], ns_b[64], veth_a[16], veth_b[16];
static int subnet;

static void ns_names(void)
{
    long pid = (long)getpid();
    snprintf(ns_a, sizeof ns_a, "pvrtest-a-%ld", pid);
    snprintf(ns_b, sizeof ns_b, "pvrtest-b-%ld", pid);
    snprintf(veth_a, sizeof veth_a, "pvra%ld", pid % 1000000);
    snprintf(veth_b, sizeof veth_b, "pvrb%ld", pid % 1000000);
    subnet = (int)(pid % 200) + 20;
}

/* Runs a shell command quietly; returns its exit status. */
static int sh(const char *fmt, ...)
{
    char cmd[512];
    va_list ap;
    int st;
    va_start(ap, fmt);
    vsnprintf(cmd, sizeof cmd, fmt, ap);
    va_end(ap);
    st = system(cmd);
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
}

static void ns_cleanup(void)
{
    if (!ns_a[0]) return;
    sh("ip netns del %s >/dev/null 2>&1", ns_a);
    sh("ip netns del %s >/dev/null 2>&1", ns_b);
    sh("ip link del %s >/dev/null 2>&1", veth_a); /* only if it never moved */
}

static pid_t start_rank(const char *ns, int rank, const char *eps, const char *job)
{
    pid_t pid;
    fflush(NULL);
    pid = fork();
    if (pid == 0) {
        char r[16];
        snprintf(r, sizeof r, "%d", rank);
        setenv("PVR_RANK", r, 1);
        setenv("PVR_SIZE", "2", 1);
        setenv("PVR_JOB", job, 1);
        setenv("PVR_TOKEN", ZT_TOKEN, 1);
        setenv("PVR_TRANSPORT", "zmq", 1);
        setenv("PVR_TIMEOUT_MS", "60000", 1);
        setenv("PVR_ENDPOINTS", eps, 1);
        unsetenv("PVR_HOSTS_FILE");
        execlp("ip", "ip", "netns", "exec", ns, NSPING, (char *)NULL);
        _exit(127);
    }
    return pid;
}

Test(zmq_netns, two_namespaces, .fini = ns_cleanup, .timeout = 200)
{
    char eps[128], job[128];
    int ok = 1, rc_a, rc_b;
    pid_t pa, pb;
    if (geteuid() != 0) cr_skip_test("network namespaces need root");
    if (sh("ip -V >/dev/null 2>&1") != 0) cr_skip_test("no `ip` command (iproute2)");
    if (access(NSPING, X_OK) != 0) cr_skip_test("%s not built", NSPING);
    ns_names();
    if (sh("ip netns add %s >/dev/null 2>&1", ns_a) != 0) {
        ns_cleanup();
        cr_skip_test("cannot create a network namespace here (permission denied?)");
    }
    ok = sh("ip netns add %s", ns_b) == 0 &&
         sh("ip link add %s type veth peer name %s", veth_a, veth_b) == 0 &&
         sh("ip link set %s netns %s", veth_a, ns_a) == 0 && sh("ip link set %s netns %s", veth_b, ns_b) == 0 &&
         sh("ip -n %s addr add 10.231.%d.1/24 dev %s", ns_a, subnet, veth_a) == 0 &&
         sh("ip -n %s addr add 10.231.%d.2/24 dev %s", ns_b, subnet, veth_b) == 0 &&
         sh("ip -n %s link set lo up && ip -n %s link set %s up", ns_a, ns_a, veth_a) == 0 &&
         sh("ip -n %s link set lo up && ip -n %s link set %s up", ns_b, ns_b, veth_b) == 0;
    if (!ok) {
        ns_cleanup();
        cr_skip_test("could not set up the veth pair between the namespaces");
    }
    snprintf(eps, sizeof eps, "10.231.%d.1:47011,10.231.%d.2:47012", subnet, subnet);
    zt_job(job, sizeof job, "netns");
    pa = start_rank(ns_a, 0, eps, job);
    pb = start_rank(ns_b, 1, eps, job);
    rc_a = zt_wait(pa, 90000);
    rc_b = zt_wait(pb, 90000);
    /* the other rank cannot reach 10.231.x from the root namespace: check
     * that the addresses really live only inside the namespaces */
    {
        int visible = sh("ip -o addr show | grep -q '10\\.231\\.%d\\.'", subnet) == 0;
        ns_cleanup();
        cr_expect(!visible, "namespace addresses leaked into the root namespace");
    }
    cr_expect_eq(rc_a, 0, "rank 0 in %s exited %d", ns_a, rc_a);
    cr_expect_eq(rc_b, 0, "rank 1 in %s exited %d", ns_b, rc_b);
    cr_expect_neq(sh("ip netns list | grep -q %s", ns_a), 0, "namespace %s left behind", ns_a);
}
