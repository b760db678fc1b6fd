/*
 * unit.c - in-process transport tests: the shm backend at p = 1, the core
 * wrappers' argument checks, sticky errors, the collectives at p = 1, and
 * shm startup failures (timeout waiting for rank 0, a segment with the
 * wrong mode), each checked against the documented contract.
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "pvr/pvr.h"
#include "support/launch.h"

static void unit_skip_no_shm(void)
{
    if (!pvr_transport_available("shm")) cr_skip_test("backend shm is not built in");
}

static pvr_transport *unit_open1(char *job, size_t jl)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    pvr_status s;
    snprintf(job, jl, "unit-%ld", (long)getpid());
    pvr_transport_config_default(&cfg);
    cfg.rank = 0;
    cfg.size = 1;
    cfg.job = job;
    cfg.timeout_ms = 2000;
    err.msg[0] = 0;
    s = pvr_transport_open("shm", &cfg, &t, &err);
    cr_assert_eq(s, PVR_OK, "open shm p=1: %s: %s", pvr_status_name(s), err.msg);
    cr_assert_not_null(t);
    return t;
}

static int unit_segments(const char *job)
{
    char prefix[160];
    snprintf(prefix, sizeof prefix, "pvr-%s", job);
    return pvrt_shm_count(prefix, NULL, 0);
}

Test(transport_unit, shm_open_p1)
{
    char job[64];
    pvr_transport *t;
    unsigned char msg[5] = {1, 2, 3, 4, 5}, got[8] = {0};
    size_t len = 0;
    unit_skip_no_shm();
    t = unit_open1(job, sizeof job);
    cr_expect_eq(pvr_transport_rank(t), 0);
    cr_expect_eq(pvr_transport_size(t), 1);
    cr_expect_str_eq(pvr_transport_name(t), "shm");
    cr_expect_eq(pvr_transport_caps(t) & (PVR_CAP_TWO_SIDED | PVR_CAP_ONE_SIDED | PVR_CAP_NOTIFY),
                 PVR_CAP_TWO_SIDED | PVR_CAP_ONE_SIDED | PVR_CAP_NOTIFY);
    cr_expect_eq(pvr_transport_timeout(t), 2000);
    /* The name is unlinked once every rank has it mapped (here: at once). */
    cr_expect_eq(unit_segments(job), 0, "segment visible in /dev/shm after open");
    /* self messages, in order per tag */
    cr_assert_eq(pvr_send(t, 0, 1, msg, 5), PVR_OK);
    cr_assert_eq(pvr_send(t, 0, 2, msg, 2), PVR_OK);
    cr_assert_eq(pvr_recv(t, 0, 2, got, sizeof got, &len), PVR_OK);
    cr_expect_eq(len, 2);
    cr_assert_eq(pvr_recv(t, 0, 1, got, sizeof got, &len), PVR_OK);
    cr_expect_eq(len, 5);
    cr_expect_arr_eq(got, msg, 5);
    cr_assert_eq(pvr_sendrecv(t, 0, 3, msg, 3, 0, 3, got, sizeof got, &len), PVR_OK);
    cr_expect_eq(len, 3);
    cr_expect_eq(pvr_barrier(t), PVR_OK);
    pvr_transport_close(t);
    cr_expect_eq(unit_segments(job), 0);
}

Test(transport_unit, wrappers_reject_bad_arguments)
{
    char job[64];
    pvr_transport *t;
    unsigned char b[4];
    size_t len;
    unit_skip_no_shm();
    t = unit_open1(job, sizeof job);
    cr_expect_eq(pvr_send(t, 1, 0, b, 1), PVR_EINVAL, "dst 1 of 1 rank");
    cr_expect_eq(pvr_send(t, -1, 0, b, 1), PVR_EINVAL, "dst -1");
    cr_expect_eq(pvr_recv(t, 5, 0, b, 1, &len), PVR_EINVAL, "src 5");
    cr_expect_eq(pvr_send(t, 0, -3, b, 1), PVR_EINVAL, "negative tag");
    cr_expect_eq(pvr_send(t, 0, 0, NULL, 4), PVR_EINVAL, "NULL buffer, 4 bytes");
    cr_expect_eq(pvr_recv(t, 0, 0, NULL, 4, &len), PVR_EINVAL, "NULL receive buffer");
    cr_expect_eq(pvr_sendrecv(t, 0, 0, NULL, 2, 0, 0, b, 1, &len), PVR_EINVAL);
    cr_expect_eq(pvr_send(NULL, 0, 0, b, 1), PVR_EINVAL);
    cr_expect_eq(pvr_bcast(t, 1, b, 1), PVR_EINVAL, "bcast root 1 of 1");
    cr_expect_eq(pvr_bcast(t, 0, NULL, 1), PVR_EINVAL, "bcast NULL buffer");
    cr_expect_eq(pvr_gatherv(t, 0, b, 1, NULL, NULL), PVR_EINVAL, "gatherv root without rbuf");
    cr_expect_eq(pvr_transport_set_timeout(t, 0), PVR_EINVAL);
    cr_expect(pvr_transport_errmsg(t)[0] != 0, "no error text after a rejected call");
    /* argument errors leave the handle usable */
    cr_expect_eq(pvr_send(t, 0, 0, b, 1), PVR_OK, "handle unusable after argument errors");
    cr_expect_eq(pvr_recv(t, 0, 0, b, sizeof b, &len), PVR_OK);
    pvr_transport_close(t);
    pvr_transport_close(NULL);
}

Test(transport_unit, window_checks)
{
    char job[64];
    pvr_transport *t;
    unsigned char *w = NULL, *w2 = NULL, b[16] = {0};
    unit_skip_no_shm();
    t = unit_open1(job, sizeof job);
    cr_expect_eq(pvr_put(t, 0, 0, b, 1), PVR_ESTATE, "put without a window");
    t = (pvr_transport_close(t), unit_open1(job, sizeof job));
    cr_assert_eq(pvr_transport_expose(t, 100, (void **)&w), PVR_OK);
    cr_assert_not_null(w);
    cr_expect_eq(pvr_put(t, 0, 95, b, 6), PVR_ERANGE, "put [95,101) into a 100-byte window");
    cr_expect_eq(pvr_get(t, 0, 101, b, 0), PVR_ERANGE, "get at offset 101");
    cr_expect_eq(pvr_put(t, 0, (size_t)-1, b, 2), PVR_ERANGE, "offset overflow");
    t = (pvr_transport_close(t), unit_open1(job, sizeof job));
    cr_assert_eq(pvr_transport_expose(t, 100, (void **)&w), PVR_OK);
    cr_expect_eq(pvr_transport_expose(t, 100, (void **)&w2), PVR_ESTATE, "expose twice");
    t = (pvr_transport_close(t), unit_open1(job, sizeof job));
    /* put/get/fence at p = 1 against a plain memcpy truth */
    cr_assert_eq(pvr_transport_expose(t, 64, (void **)&w), PVR_OK);
    for (int i = 0; i < 16; i++) b[i] = (unsigned char)(i * 3 + 1);
    cr_assert_eq(pvr_put(t, 0, 48, b, 16), PVR_OK);
    cr_assert_eq(pvr_fence(t), PVR_OK);
    cr_expect_arr_eq(w + 48, b, 16);
    memset(b, 0, sizeof b);
    cr_assert_eq(pvr_get(t, 0, 48, b, 16), PVR_OK);
    cr_expect_eq(b[15], 46);
    cr_assert_eq(pvr_notify(t, 0, 9), PVR_OK);
    cr_assert_eq(pvr_wait(t, 0, 9), PVR_OK);
    cr_assert_eq(pvr_transport_unexpose(t), PVR_OK);
    cr_expect_eq(pvr_transport_unexpose(t), PVR_ESTATE, "unexpose twice");
    pvr_transport_close(t);
    cr_expect_eq(unit_segments(job), 0);
}

Test(transport_unit, errors_are_sticky)
{
    char job[64];
    pvr_transport *t;
    unsigned char b[100] = {0}, small[4];
    size_t len;
    unit_skip_no_shm();
    t = unit_open1(job, sizeof job);
    cr_assert_eq(pvr_send(t, 0, 7, b, sizeof b), PVR_OK);
    cr_expect_eq(pvr_recv(t, 0, 7, small, sizeof small, &len), PVR_EPROTO);
    cr_expect(strstr(pvr_transport_errmsg(t), "100") != NULL, "message names the length: %s",
              pvr_transport_errmsg(t));
    cr_expect_eq(pvr_barrier(t), PVR_ESTATE);
    cr_expect_eq(pvr_send(t, 0, 7, b, 1), PVR_ESTATE);
    pvr_transport_close(t);
}

/* The capacity boundary exactly, on the shm receive path that matches a
 * buffered message (messages to self are queued): cap bytes fit with the
 * byte after the buffer untouched; cap + 1 is PVR_EPROTO with the real
 * length and nothing written past cap. recv and sendrecv, each on its own
 * handle (the refusal is sticky). */
Test(transport_unit, shm_cap_bytes_fit_and_cap_plus_one_is_eproto)
{
    char job[64];
    pvr_transport *t;
    unsigned char msg[11], buf[48];
    size_t len, i;
    unit_skip_no_shm();
    for (i = 0; i < sizeof msg; i++) msg[i] = (unsigned char)(i * 13 + 1);
    for (int use_sendrecv = 0; use_sendrecv < 2; use_sendrecv++) {
        t = unit_open1(job, sizeof job);
        memset(buf, 0xAA, sizeof buf);
        len = 0;
        cr_assert_eq(pvr_send(t, 0, 1, msg, 10), PVR_OK);
        cr_assert_eq(pvr_recv(t, 0, 1, buf, 10, &len), PVR_OK, "10 bytes into 10: %s", pvr_transport_errmsg(t));
        cr_expect_eq(len, 10);
        cr_expect_arr_eq(buf, msg, 10);
        for (i = 10; i < sizeof buf; i++) cr_expect_eq(buf[i], 0xAA, "exact fit: byte %zu past cap written", i);
        memset(buf, 0xAA, sizeof buf);
        len = 0;
        if (use_sendrecv) {
            cr_expect_eq(pvr_sendrecv(t, 0, 2, msg, 11, 0, 2, buf, 10, &len), PVR_EPROTO, "sendrecv 11 into 10");
        } else {
            cr_assert_eq(pvr_send(t, 0, 2, msg, 11), PVR_OK);
            cr_expect_eq(pvr_recv(t, 0, 2, buf, 10, &len), PVR_EPROTO, "recv 11 into 10");
        }
        cr_expect_eq(len, 11, "reported length %zu, want the real 11", len);
        for (i = 10; i < sizeof buf; i++)
            cr_expect_eq(buf[i], 0xAA, "%s: byte %zu past the 10-byte cap written (overrun)",
                         use_sendrecv ? "sendrecv" : "recv", i);
        cr_expect_eq(pvr_send(t, 0, 1, msg, 1), PVR_ESTATE, "sticky after EPROTO");
        pvr_transport_close(t);
    }
}

Test(transport_unit, recv_from_self_never_sent_fails)
{
    char job[64];
    pvr_transport *t;
    unsigned char b[4];
    size_t len;
    unit_skip_no_shm();
    t = unit_open1(job, sizeof job);
    cr_expect_neq(pvr_recv(t, 0, 1, b, sizeof b, &len), PVR_OK, "would wait forever");
    pvr_transport_close(t);
}

Test(transport_unit, collectives_p1)
{
    char job[64];
    pvr_transport *t;
    unsigned char b[3] = {7, 8, 9};
    void *all = NULL;
    size_t lens[1] = {99};
    unit_skip_no_shm();
    t = unit_open1(job, sizeof job);
    cr_assert_eq(pvr_bcast(t, 0, b, 3), PVR_OK);
    cr_expect_eq(b[2], 9);
    cr_assert_eq(pvr_gatherv(t, 0, b, 3, &all, lens), PVR_OK);
    cr_expect_eq(lens[0], 3);
    cr_expect_arr_eq(all, b, 3);
    free(all);
    cr_assert_eq(pvr_gatherv(t, 0, NULL, 0, &all, lens), PVR_OK);
    cr_expect_eq(lens[0], 0);
    free(all);
    pvr_transport_close(t);
}

Test(transport_unit, strerror_never_null)
{
    for (int s = -5; s < PVR_STATUS_COUNT_ + 5; s++) {
        cr_expect_not_null(pvr_strerror((pvr_status)s));
        cr_expect_not_null(pvr_status_name((pvr_status)s));
    }
    cr_expect_str_eq(pvr_status_name(PVR_EPEERLOST), "PVR_EPEERLOST");
}

Test(transport_unit, unknown_backend)
{
    pvr_transport *t = (pvr_transport *)1;
    pvr_err err;
    cr_expect_eq(pvr_transport_open("nope", NULL, &t, &err), PVR_ENOTSUP);
    cr_expect_null(t);
    cr_expect(strstr(err.msg, "nope") != NULL, "%s", err.msg);
}

Test(transport_unit, shm_rank1_times_out_without_rank0)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    char job[64];
    pvr_status s;
    unit_skip_no_shm();
    snprintf(job, sizeof job, "unit-nobody-%ld", (long)getpid());
    pvr_transport_config_default(&cfg);
    cfg.rank = 1;
    cfg.size = 2;
    cfg.job = job;
    cfg.timeout_ms = 300;
    s = pvr_transport_open("shm", &cfg, &t, &err);
    cr_expect_eq(s, PVR_ETIMEDOUT, "got %s: %s", pvr_status_name(s), err.msg);
    cr_expect_null(t);
}

Test(transport_unit, shm_refuses_foreign_mode_segment)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    char job[64], name[96];
    int fd;
    pvr_status s;
    unit_skip_no_shm();
    snprintf(job, sizeof job, "unit-mode-%ld", (long)getpid());
    snprintf(name, sizeof name, "/pvr-%s", job);
    fd = shm_open(name, O_RDWR | O_CREAT | O_EXCL, 0600);
    cr_assert(fd >= 0);
    fchmod(fd, 0644); /* readable by others: not a segment pvr made */
    pvr_transport_config_default(&cfg);
    cfg.rank = 1;
    cfg.size = 2;
    cfg.job = job;
    cfg.timeout_ms = 500;
    s = pvr_transport_open("shm", &cfg, &t, &err);
    shm_unlink(name);
    close(fd);
    cr_expect_neq(s, PVR_OK);
    cr_expect(strstr(err.msg, "refusing") != NULL, "%s", err.msg);
    /* rank 0 must not take over an existing name either */
    fd = shm_open(name, O_RDWR | O_CREAT | O_EXCL, 0600);
    cr_assert(fd >= 0);
    cfg.rank = 0;
    s = pvr_transport_open("shm", &cfg, &t, &err);
    shm_unlink(name);
    close(fd);
    cr_expect_eq(s, PVR_ESTATE, "got %s: %s", pvr_status_name(s), err.msg);
}

/* Two processes in one test: a silent peer gives PVR_ETIMEDOUT in time. */
Test(transport_unit, shm_silent_peer_times_out, .timeout = 30)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    char job[64];
    unsigned char b[8];
    size_t len;
    pid_t pid;
    int st;
    double t0;
    pvr_status s;
    struct timespec a, z;
    struct rusage ru0, ru1;
    double cpu;
    unit_skip_no_shm();
    snprintf(job, sizeof job, "unit-silent-%ld", (long)getpid());
    pvr_transport_config_default(&cfg);
    cfg.size = 2;
    cfg.job = job;
    cfg.timeout_ms = 400;
    pid = fork();
    cr_assert(pid >= 0);
    if (pid == 0) {
        cfg.rank = 1;
        if (pvr_transport_open("shm", &cfg, &t, &err) != PVR_OK) _exit(2);
        sleep(2);
        pvr_transport_close(t);
        _exit(0);
    }
    cfg.rank = 0;
    s = pvr_transport_open("shm", &cfg, &t, &err);
    cr_assert_eq(s, PVR_OK, "%s", err.msg);
    getrusage(RUSAGE_SELF, &ru0);
    clock_gettime(CLOCK_MONOTONIC, &a);
    s = pvr_recv(t, 1, 0, b, sizeof b, &len);
    clock_gettime(CLOCK_MONOTONIC, &z);
    getrusage(RUSAGE_SELF, &ru1);
    cpu = (double)(ru1.ru_utime.tv_sec - ru0.ru_utime.tv_sec + ru1.ru_stime.tv_sec - ru0.ru_stime.tv_sec) * 1e3 +
          (double)(ru1.ru_utime.tv_usec - ru0.ru_utime.tv_usec + ru1.ru_stime.tv_usec - ru0.ru_stime.tv_usec) * 1e-3;
    cr_expect(cpu < 100, "waiting 400 ms burnt %.0f ms of CPU (must block, not spin)", cpu);
    t0 = (double)(z.tv_sec - a.tv_sec) * 1e3 + (double)(z.tv_nsec - a.tv_nsec) * 1e-6;
    cr_expect_eq(s, PVR_ETIMEDOUT, "got %s: %s", pvr_status_name(s), pvr_transport_errmsg(t));
    cr_expect(t0 >= 350 && t0 < 1500, "timed out after %.0f ms, timeout 400", t0);
    pvr_transport_close(t);
    waitpid(pid, &st, 0);
    cr_expect(WIFEXITED(st) && WEXITSTATUS(st) == 0);
    cr_expect_eq(unit_segments(job), 0);
}

/* shm-specific (MPI would deadlock here, so it is not in conform): both
 * ranks send 4 MiB (more than a ring) and then 100 bytes with the same tag
 * before receiving; the drained, partly read first message must still be
 * delivered first. */
static int unit_cross(pvr_transport *t, int peer)
{
    const size_t big = (size_t)4 << 20;
    unsigned char *b = malloc(big), small[100];
    size_t len = 0, i;
    int bad = 0;
    if (!b) return 10;
    for (i = 0; i < big; i++) b[i] = (unsigned char)(i * 7 + (size_t)peer);
    memset(small, 0x5a, sizeof small);
    if (pvr_send(t, peer, 1, b, big) != PVR_OK) bad = 11;
    else if (pvr_send(t, peer, 1, small, sizeof small) != PVR_OK) bad = 12;
    else if (pvr_recv(t, peer, 1, b, big, &len) != PVR_OK) bad = 13;
    else if (len != big) bad = 14;
    else {
        int me = pvr_transport_rank(t);
        for (i = 0; i < big && !bad; i++)
            if (b[i] != (unsigned char)(i * 7 + (size_t)me)) bad = 15;
        if (!bad && (pvr_recv(t, peer, 1, b, big, &len) != PVR_OK || len != sizeof small || b[0] != 0x5a))
            bad = 16;
    }
    free(b);
    return bad;
}

Test(transport_unit, shm_send_send_crossing_keeps_order, .timeout = 60)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    char job[64];
    pid_t pid;
    int st, rc;
    unit_skip_no_shm();
    snprintf(job, sizeof job, "unit-cross-%ld", (long)getpid());
    pvr_transport_config_default(&cfg);
    cfg.size = 2;
    cfg.job = job;
    cfg.timeout_ms = 10000;
    pid = fork();
    cr_assert(pid >= 0);
    if (pid == 0) {
        cfg.rank = 1;
        if (pvr_transport_open("shm", &cfg, &t, &err) != PVR_OK) _exit(2);
        rc = unit_cross(t, 0);
        if (!rc && pvr_barrier(t) != PVR_OK) rc = 20;
        pvr_transport_close(t);
        _exit(rc);
    }
    cfg.rank = 0;
    cr_assert_eq(pvr_transport_open("shm", &cfg, &t, &err), PVR_OK, "%s", err.msg);
    rc = unit_cross(t, 1);
    cr_expect_eq(rc, 0, "rank 0 failed step %d: %s", rc, pvr_transport_errmsg(t));
    if (!rc) cr_expect_eq(pvr_barrier(t), PVR_OK);
    pvr_transport_close(t);
    waitpid(pid, &st, 0);
    cr_expect(WIFEXITED(st) && WEXITSTATUS(st) == 0, "rank 1 failed step %d", WEXITSTATUS(st));
}

/* A peer that dies without closing (and is not reaped yet: a zombie) is
 * reported as lost, naming the rank, well before the timeout. */
Test(transport_unit, shm_dead_peer_is_peerlost, .timeout = 30)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err err;
    char job[64];
    unsigned char b[8];
    size_t len;
    pid_t pid;
    int st;
    pvr_status s;
    struct timespec a, z;
    double ms;
    unit_skip_no_shm();
    snprintf(job, sizeof job, "unit-dead-%ld", (long)getpid());
    pvr_transport_config_default(&cfg);
    cfg.size = 2;
    cfg.job = job;
    cfg.timeout_ms = 10000;
    pid = fork();
    cr_assert(pid >= 0);
    if (pid == 0) {
        cfg.rank = 1;
        if (pvr_transport_open("shm", &cfg, &t, &err) != PVR_OK) _exit(2);
        usleep(200000);
        _exit(0); /* no close: as if killed */
    }
    cfg.rank = 0;
    s = pvr_transport_open("shm", &cfg, &t, &err);
    cr_assert_eq(s, PVR_OK, "%s", err.msg);
    clock_gettime(CLOCK_MONOTONIC, &a);
    s = pvr_recv(t, 1, 0, b, sizeof b, &len);
    clock_gettime(CLOCK_MONOTONIC, &z);
    ms = (double)(z.tv_sec - a.tv_sec) * 1e3 + (double)(z.tv_nsec - a.tv_nsec) * 1e-6;
    cr_expect_eq(s, PVR_EPEERLOST, "got %s: %s", pvr_status_name(s), pvr_transport_errmsg(t));
    cr_expect(strstr(pvr_transport_errmsg(t), "rank 1") != NULL, "%s", pvr_transport_errmsg(t));
    cr_expect(ms < 3000, "took %.0f ms to notice", ms);
    pvr_transport_close(t);
    waitpid(pid, &st, 0);
}

/* pvr_image_create_shared's contract (composite.h) at p = 1: the image's
 * pixels are the window (peer_window(self)), zeroed; a second one while the
 * window is exposed is PVR_ESTATE; destroy leaves the window until
 * unexpose; a backend without PVR_CAP_LOADSTORE says PVR_ENOTSUP; and a
 * composite + gather of a shared image gives its pixels back. */
Test(transport_unit, shared_image_contract)
{
    char job[64];
    pvr_transport *t;
    pvr_image *img = NULL, *img2 = NULL, *out = NULL;
    pvr_decomp *d = NULL;
    pvr_camera cam;
    pvr_composite_job cj;
    pvr_composite_stats st;
    pvr_rect piece, all = {0, 0, 8, 4};
    pvr_err err;
    int dims[3] = {8, 8, 8}, i;
    double lo[3] = {0, 0, 0}, hi[3] = {8, 8, 8};
    float *px;
    unit_skip_no_shm();
    t = unit_open1(job, sizeof job);
    cr_expect(pvr_transport_caps(t) & PVR_CAP_LOADSTORE, "shm has PVR_CAP_LOADSTORE");
    cr_expect_null(pvr_transport_peer_window(t, 0), "no window yet");
    cr_expect_eq(pvr_image_create_shared(t, 0, 4, &img), PVR_EINVAL);
    cr_expect_eq(pvr_image_create_shared(NULL, 8, 4, &img), PVR_EINVAL);
    cr_assert_eq(pvr_image_create_shared(t, 8, 4, &img), PVR_OK);
    px = pvr_image_pixels(img);
    cr_expect_eq((void *)px, pvr_transport_peer_window(t, 0), "the pixels are the window");
    cr_expect_eq(pvr_transport_window_len(t), (size_t)8 * 4 * 16);
    for (i = 0; i < 8 * 4 * 4; i++) cr_expect_eq(px[i], 0.0f, "pixel channel %d not zeroed", i);
    cr_expect_eq(pvr_image_create_shared(t, 8, 4, &img2), PVR_ESTATE, "a second shared image");
    cr_expect_null(img2);
    /* composite (p = 1) and gather hand the pixels back unchanged */
    for (i = 0; i < 8 * 4 * 4; i++) px[i] = (float)(i % 7) / 8.0f;
    pvr_image_set_active(img, all);
    cr_assert_eq(pvr_decomp_create(dims, 1, &d, &err), PVR_OK);
    cr_assert_eq(pvr_camera_orbit(&cam, lo, hi, 30, 20, 1, 30, 0, 8, 4), PVR_OK);
    memset(&cj, 0, sizeof cj);
    memset(&st, 0, sizeof st);
    cj.t = t; cj.decomp = d; cj.cam = &cam;
    for (i = 0; i < 3; i++) cj.spacing[i] = 1;
    cr_assert_eq(pvr_image_create(8, 4, &out), PVR_OK);
    cr_assert_eq(pvr_composite("binary-swap", &cj, img, &piece, &st, &err), PVR_OK, "%s", err.msg);
    cr_assert_eq(pvr_gather_image_job(&cj, img, piece, out, &st, &err), PVR_OK, "%s", err.msg);
    cr_expect_eq(pvr_image_max_abs_diff(out, img), 0.0, "gather changed the pixels");
    pvr_image_destroy(img);
    cr_expect_eq(pvr_transport_window_len(t), (size_t)8 * 4 * 16, "destroy keeps the window exposed");
    cr_expect_eq(pvr_transport_unexpose(t), PVR_OK);
    cr_assert_eq(pvr_image_create_shared(t, 4, 4, &img), PVR_OK, "after unexpose a new one");
    pvr_image_destroy(img);
    pvr_image_destroy(out);
    pvr_decomp_destroy(d);
    pvr_transport_close(t);
    cr_expect_eq(unit_segments(job), 0);
    if (pvr_transport_available("zmq")) {
        pvr_transport_config cfg;
        pvr_transport_config_default(&cfg);
        cfg.rank = 0;
        cfg.size = 1;
        cfg.job = job;
        cfg.token = "0123456789abcdef0123456789abcdef";
        char ep[64];
        snprintf(ep, sizeof ep, "127.0.0.1:%d", pvrt_free_port());
        cfg.endpoints = ep;
        cfg.timeout_ms = 2000;
        if (pvr_transport_open("zmq", &cfg, &t, &err) == PVR_OK) {
            cr_expect_not(pvr_transport_caps(t) & PVR_CAP_LOADSTORE, "zmq has no PVR_CAP_LOADSTORE");
            cr_expect_eq(pvr_image_create_shared(t, 8, 4, &img), PVR_ENOTSUP);
            cr_expect_null(pvr_transport_peer_window(t, 0));
            pvr_transport_close(t);
        } else {
            cr_log_warn("zmq p=1 did not open (%s); its part is skipped", err.msg);
        }
    }
}
