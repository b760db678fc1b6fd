/*
 * test_fault.c - the fault-injecting wrapper against its contract
 * (pvr/fault.h): counting by class, FAIL at the nth call (before and after
 * forwarding, every status, sticky afterwards), the class filter, DROP
 * (the peer sees nothing, a receive half still works), DELAY (the call
 * still happens), the timeout and caps passed through, bad specs refused.
 * Ranks of one loop job are driven from one thread (sends never block);
 * whether a message arrived is seen at the peer.
 */
#include <criterion/criterion.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "inproc.h"
#include "support/launch.h"

/* Two loop ranks; rank 0 wrapped with spec (NULL: count only). */
static void fault_pair(const pvr_fault_spec *spec, int timeout_ms, pvr_transport **w, pvr_transport **peer)
{
    pvr_loop_job *job;
    pvr_transport *t0;
    pvr_err err = {{0}};
    cr_assert_eq(pvr_loop_job_create(2, 0, &job), PVR_OK);
    t0 = ip_open(job, 0, timeout_ms, &err);
    *peer = ip_open(job, 1, timeout_ms, &err);
    pvr_loop_job_release(job);
    cr_assert(t0 && *peer, "%s", err.msg);
    cr_assert_eq(pvr_transport_fault_wrap(t0, spec, w, &err), PVR_OK, "%s", err.msg);
}

static void fault_done(pvr_transport *w, pvr_transport *peer)
{
    pvr_transport_close(w);
    pvr_transport_close(peer);
    cr_expect_eq(pvr_loop_jobs_live(), 0, "closing the wrapper closes the inner handle");
}

Test(fault, counts_by_class_and_is_transparent)
{
    pvr_transport *w, *peer;
    int v = 5, got = 0;
    size_t len = 0;
    void *base = NULL;
    fault_pair(NULL, 5000, &w, &peer);
    cr_expect_eq(pvr_transport_rank(w), 0);
    cr_expect_eq(pvr_transport_size(w), 2);
    cr_expect_str_eq(pvr_transport_name(w), "fault");
    cr_expect_eq(pvr_transport_caps(w), PVR_CAP_TWO_SIDED | PVR_CAP_ONE_SIDED | PVR_CAP_NOTIFY | PVR_CAP_LOADSTORE,
                 "the inner handle's caps, no more: 0x%x", pvr_transport_caps(w));
    cr_assert_eq(pvr_send(w, 1, 1, &v, sizeof v), PVR_OK);
    cr_assert_eq(pvr_recv(peer, 0, 1, &got, sizeof got, &len), PVR_OK);
    cr_expect_eq(got, 5);
    cr_assert_eq(pvr_send(peer, 0, 2, &v, sizeof v), PVR_OK);
    cr_assert_eq(pvr_recv(w, 1, 2, &got, sizeof got, &len), PVR_OK);
    cr_assert_eq(pvr_send(peer, 0, 3, &v, sizeof v), PVR_OK);
    cr_assert_eq(pvr_sendrecv(w, 1, 3, &v, sizeof v, 1, 3, &got, sizeof got, &len), PVR_OK);
    cr_assert_eq(pvr_recv(peer, 0, 3, &got, sizeof got, &len), PVR_OK);
    /* a sendrecv with one side -1 is the send or receive it becomes */
    cr_assert_eq(pvr_sendrecv(w, 1, 4, &v, sizeof v, -1, 0, NULL, 0, NULL), PVR_OK);
    cr_assert_eq(pvr_recv(peer, 0, 4, &got, sizeof got, &len), PVR_OK);
    cr_assert_eq(pvr_notify(w, 1, 6), PVR_OK);
    cr_assert_eq(pvr_wait(peer, 0, 6), PVR_OK);
    /* an argument error never reaches the wrapper */
    cr_expect_eq(pvr_send(w, 7, 1, &v, sizeof v), PVR_EINVAL);
    cr_expect_eq(pvr_fault_calls(w, PVR_FAULT_OP_SEND), 2);
    cr_expect_eq(pvr_fault_calls(w, PVR_FAULT_OP_RECV), 1);
    cr_expect_eq(pvr_fault_calls(w, PVR_FAULT_OP_SENDRECV), 1);
    cr_expect_eq(pvr_fault_calls(w, PVR_FAULT_OP_NOTIFY), 1);
    cr_expect_eq(pvr_fault_calls(w, PVR_FAULT_OP_ALL), 5);
    cr_expect_eq(pvr_fault_call_class(w, 1), PVR_FAULT_OP_SEND);
    cr_expect_eq(pvr_fault_call_class(w, 2), PVR_FAULT_OP_RECV);
    cr_expect_eq(pvr_fault_call_class(w, 3), PVR_FAULT_OP_SENDRECV);
    cr_expect_eq(pvr_fault_call_class(w, 4), PVR_FAULT_OP_SEND);
    cr_expect_eq(pvr_fault_call_class(w, 5), PVR_FAULT_OP_NOTIFY);
    cr_expect_eq(pvr_fault_call_class(w, 6), 0);
    cr_expect_str_eq(pvr_fault_class_name(PVR_FAULT_OP_SENDRECV), "sendrecv");
    cr_expect_eq(pvr_fault_injected(w), 0);
    cr_expect_eq(pvr_fault_calls(peer, PVR_FAULT_OP_ALL), 0, "not a wrapper");
    /* load/store windows are the inner handle's (single-threaded: p = 2
     * collectives need both ranks, so expose on a one-rank wrapper below) */
    (void)base;
    fault_done(w, peer);
}

Test(fault, one_rank_windows_pass_through)
{
    pvr_transport *t = NULL, *w = NULL;
    pvr_err err = {{0}};
    unsigned char *base = NULL, b[4] = {1, 2, 3, 4}, g[4] = {0};
    cr_assert_eq(pvr_transport_open("loop", NULL, &t, &err), PVR_OK);
    cr_assert_eq(pvr_transport_fault_wrap(t, NULL, &w, &err), PVR_OK);
    cr_assert_eq(pvr_transport_expose(w, 64, (void **)&base), PVR_OK);
    cr_expect_eq(pvr_transport_window_len(w), 64);
    cr_expect_eq(pvr_transport_peer_window(w, 0), (void *)base, "peer_window is the inner window");
    cr_assert_eq(pvr_put(w, 0, 10, b, 4), PVR_OK);
    cr_assert_eq(pvr_fence(w), PVR_OK);
    cr_expect_arr_eq(base + 10, b, 4);
    cr_assert_eq(pvr_get(w, 0, 10, g, 4), PVR_OK);
    cr_expect_arr_eq(g, b, 4);
    cr_expect_eq(pvr_put(w, 0, 62, b, 4), PVR_ERANGE, "the core checks the wrapper's window too");
    cr_assert_eq(pvr_transport_unexpose(w), PVR_OK);
    cr_expect_eq(pvr_fault_calls(w, PVR_FAULT_OP_EXPOSE | PVR_FAULT_OP_UNEXPOSE | PVR_FAULT_OP_PUT |
                                        PVR_FAULT_OP_GET | PVR_FAULT_OP_FENCE),
                 5);
    pvr_transport_close(w);
    cr_expect_eq(pvr_loop_jobs_live(), 0);
}

Test(fault, fail_before_forwarding)
{
    pvr_fault_spec sp;
    pvr_transport *w, *peer;
    int v = 1, got;
    size_t len;
    memset(&sp, 0, sizeof sp);
    sp.action = PVR_FAULT_FAIL;
    sp.nth = 2;
    fault_pair(&sp, 30, &w, &peer);
    cr_expect_eq(pvr_send(w, 1, 1, &v, sizeof v), PVR_OK, "call 1 goes through");
    v = 2;
    cr_expect_eq(pvr_send(w, 1, 1, &v, sizeof v), PVR_EIO, "call 2: the default status");
    cr_expect(strstr(pvr_transport_errmsg(w), "injected PVR_EIO at call 2") != NULL, "%s", pvr_transport_errmsg(w));
    cr_expect_eq(pvr_send(w, 1, 1, &v, sizeof v), PVR_ESTATE, "sticky, as a real transport");
    cr_expect_eq(pvr_barrier(w), PVR_ESTATE);
    cr_expect_eq(pvr_recv(peer, 0, 1, &got, sizeof got, &len), PVR_OK);
    cr_expect_eq(got, 1);
    cr_expect_eq(pvr_recv(peer, 0, 1, &got, sizeof got, &len), PVR_ETIMEDOUT, "the failed send was not made");
    cr_expect_eq(pvr_fault_injected(w), 1);
    cr_expect_eq(pvr_fault_calls(w, PVR_FAULT_OP_ALL), 2, "refused calls of a failed handle are not counted");
    fault_done(w, peer);
}

Test(fault, fail_after_forwarding_and_each_status)
{
    static const pvr_status sts[] = {PVR_EIO, PVR_ETIMEDOUT, PVR_EPEERLOST, PVR_ETRANSPORT};
    for (size_t i = 0; i < sizeof sts / sizeof *sts; i++) {
        pvr_fault_spec sp;
        pvr_transport *w, *peer;
        int v = 9, got = 0;
        size_t len;
        memset(&sp, 0, sizeof sp);
        sp.action = PVR_FAULT_FAIL;
        sp.nth = 1;
        sp.after = 1;
        sp.status = sts[i];
        fault_pair(&sp, 30, &w, &peer);
        cr_expect_eq(pvr_send(w, 1, 1, &v, sizeof v), sts[i]);
        cr_expect_eq(pvr_recv(peer, 0, 1, &got, sizeof got, &len), PVR_OK, "forwarded before failing");
        cr_expect_eq(got, 9);
        fault_done(w, peer);
    }
}

Test(fault, class_filter_and_persist)
{
    pvr_fault_spec sp;
    pvr_transport *w, *peer;
    int v = 3, got;
    size_t len;
    memset(&sp, 0, sizeof sp);
    sp.action = PVR_FAULT_FAIL;
    sp.ops = PVR_FAULT_OP_RECV;
    sp.nth = 2;
    sp.status = PVR_ETIMEDOUT;
    fault_pair(&sp, 5000, &w, &peer);
    for (int i = 0; i < 3; i++) cr_assert_eq(pvr_send(w, 1, 1, &v, sizeof v), PVR_OK, "sends are not counted");
    cr_assert_eq(pvr_send(peer, 0, 1, &v, sizeof v), PVR_OK);
    cr_assert_eq(pvr_send(peer, 0, 1, &v, sizeof v), PVR_OK);
    cr_expect_eq(pvr_recv(w, 1, 1, &got, sizeof got, &len), PVR_OK, "receive 1");
    cr_expect_eq(pvr_recv(w, 1, 1, &got, sizeof got, &len), PVR_ETIMEDOUT, "receive 2, at once");
    cr_expect_eq(pvr_fault_calls(w, PVR_FAULT_OP_SEND), 3);
    fault_done(w, peer);
    /* DROP with persist: every send from the 2nd on is lost, receives work */
    memset(&sp, 0, sizeof sp);
    sp.action = PVR_FAULT_DROP;
    sp.ops = PVR_FAULT_OP_SEND;
    sp.nth = 2;
    sp.persist = 1;
    fault_pair(&sp, 30, &w, &peer);
    for (int i = 0; i < 4; i++) {
        v = i;
        cr_expect_eq(pvr_send(w, 1, 1, &v, sizeof v), PVR_OK, "a dropped send looks fine");
    }
    cr_expect_eq(pvr_recv(peer, 0, 1, &got, sizeof got, &len), PVR_OK);
    cr_expect_eq(got, 0);
    cr_expect_eq(pvr_send(peer, 0, 2, &v, sizeof v), PVR_OK);
    cr_expect_eq(pvr_recv(w, 1, 2, &got, sizeof got, &len), PVR_OK, "a receive at a dropping rank works");
    cr_expect_eq(pvr_recv(peer, 0, 1, &got, sizeof got, &len), PVR_ETIMEDOUT, "sends 2..4 were lost");
    cr_expect_eq(pvr_fault_injected(w), 3);
    fault_done(w, peer);
}

Test(fault, drop_sendrecv_keeps_the_receive_half)
{
    pvr_fault_spec sp;
    pvr_transport *w, *peer;
    int v = 4, got = 0;
    size_t len;
    memset(&sp, 0, sizeof sp);
    sp.action = PVR_FAULT_DROP;
    sp.nth = 1;
    fault_pair(&sp, 30, &w, &peer);
    cr_assert_eq(pvr_send(peer, 0, 1, &v, sizeof v), PVR_OK);
    v = 8;
    cr_expect_eq(pvr_sendrecv(w, 1, 1, &v, sizeof v, 1, 1, &got, sizeof got, &len), PVR_OK);
    cr_expect_eq(got, 4);
    cr_expect_eq(pvr_recv(peer, 0, 1, &got, sizeof got, &len), PVR_ETIMEDOUT, "the send half was dropped");
    fault_done(w, peer);
    /* a DROP that lands on a call that sends nothing passes it through */
    sp.nth = 1;
    fault_pair(&sp, 30, &w, &peer);
    cr_assert_eq(pvr_send(peer, 0, 1, &v, sizeof v), PVR_OK);
    cr_expect_eq(pvr_recv(w, 1, 1, &got, sizeof got, &len), PVR_OK);
    cr_expect_eq(got, 8);
    fault_done(w, peer);
}

Test(fault, delay_then_forward)
{
    pvr_fault_spec sp;
    pvr_transport *w, *peer;
    int v = 6, got = 0;
    size_t len;
    double t0;
    memset(&sp, 0, sizeof sp);
    sp.action = PVR_FAULT_DELAY;
    sp.nth = 1;
    sp.delay_ms = 60;
    fault_pair(&sp, 5000, &w, &peer);
    t0 = ip_now_ms();
    cr_expect_eq(pvr_send(w, 1, 1, &v, sizeof v), PVR_OK);
    cr_expect_geq(ip_now_ms() - t0, 59.0, "the call was not delayed");
    cr_expect_eq(pvr_recv(peer, 0, 1, &got, sizeof got, &len), PVR_OK);
    cr_expect_eq(got, 6);
    cr_expect_eq(pvr_fault_injected(w), 1);
    fault_done(w, peer);
}

Test(fault, timeout_reaches_the_inner_handle)
{
    pvr_transport *t = NULL, *w = NULL, *peer = NULL;
    pvr_loop_job *job;
    pvr_err err = {{0}};
    int got;
    size_t len;
    cr_assert_eq(pvr_loop_job_create(2, 0, &job), PVR_OK);
    t = ip_open(job, 0, 3600 * 1000, &err);
    peer = ip_open(job, 1, 3600 * 1000, &err);
    pvr_loop_job_release(job);
    cr_assert_eq(pvr_transport_fault_wrap(t, NULL, &w, &err), PVR_OK);
    cr_expect_eq(pvr_transport_timeout(w), 3600 * 1000);
    cr_assert_eq(pvr_transport_set_timeout(w, 25), PVR_OK);
    /* an hour otherwise: only the wrapper's 25 ms ends this */
    cr_expect_eq(pvr_recv(w, 1, 1, &got, sizeof got, &len), PVR_ETIMEDOUT);
    cr_expect_eq(pvr_transport_timeout(t), 25);
    fault_done(w, peer);
}

Test(fault, refuses_bad_specs)
{
    pvr_fault_spec sp;
    pvr_transport *t = NULL, *w = (pvr_transport *)&sp;
    pvr_err err = {{0}};
    cr_assert_eq(pvr_transport_open("loop", NULL, &t, &err), PVR_OK);
    memset(&sp, 0, sizeof sp);
    sp.action = (pvr_fault_action)9;
    cr_expect_eq(pvr_transport_fault_wrap(t, &sp, &w, &err), PVR_EINVAL);
    cr_expect_null(w);
    sp.action = PVR_FAULT_FAIL;
    sp.ops = 1u << 20;
    cr_expect_eq(pvr_transport_fault_wrap(t, &sp, &w, &err), PVR_EINVAL);
    sp.ops = 0;
    sp.status = (pvr_status)999;
    cr_expect_eq(pvr_transport_fault_wrap(t, &sp, &w, &err), PVR_EINVAL);
    sp.status = 0;
    sp.action = PVR_FAULT_DELAY;
    sp.delay_ms = -1;
    cr_expect_eq(pvr_transport_fault_wrap(t, &sp, &w, &err), PVR_EINVAL);
    cr_expect_eq(pvr_transport_fault_wrap(NULL, NULL, &w, &err), PVR_EINVAL);
    cr_expect_eq(pvr_fault_set(t, NULL), PVR_EINVAL, "not a wrapper");
    /* inner is still the caller's and usable */
    cr_expect_eq(pvr_send(t, 0, 1, NULL, 0), PVR_OK);
    cr_assert_eq(pvr_transport_fault_wrap(t, NULL, &w, &err), PVR_OK);
    sp.delay_ms = 0;
    sp.action = PVR_FAULT_FAIL;
    sp.nth = 2;
    cr_expect_eq(pvr_fault_set(w, &sp), PVR_OK);
    cr_expect_eq(pvr_recv(w, 0, 1, NULL, 0, NULL), PVR_OK, "call 1");
    cr_expect_eq(pvr_barrier(w), PVR_EIO, "call 2 fails after the re-arm");
    pvr_transport_close(w);
    cr_expect_eq(pvr_loop_jobs_live(), 0);
}

/* Any transport: shm at p = 1 wrapped, its segment gone after the close. */
Test(fault, wraps_shm)
{
    pvr_transport_config cfg;
    pvr_transport *t = NULL, *w = NULL;
    pvr_err err = {{0}};
    pvr_fault_spec sp;
    char job[64], prefix[80];
    if (!pvr_transport_available("shm")) cr_skip_test("shm is not built in");
    snprintf(job, sizeof job, "inproc-fault-%ld", (long)getpid());
    pvr_transport_config_default(&cfg);
    cfg.rank = 0;
    cfg.size = 1;
    cfg.job = job;
    cfg.timeout_ms = 2000;
    cr_assert_eq(pvr_transport_open("shm", &cfg, &t, &err), PVR_OK, "%s", err.msg);
    memset(&sp, 0, sizeof sp);
    sp.action = PVR_FAULT_FAIL;
    sp.ops = PVR_FAULT_OP_BARRIER;
    sp.nth = 1;
    sp.status = PVR_EPEERLOST;
    cr_assert_eq(pvr_transport_fault_wrap(t, &sp, &w, &err), PVR_OK);
    cr_expect_eq(pvr_transport_caps(w) & PVR_CAP_LOADSTORE, PVR_CAP_LOADSTORE);
    cr_expect_eq(pvr_send(w, 0, 1, NULL, 0), PVR_OK);
    cr_expect_eq(pvr_recv(w, 0, 1, NULL, 0, NULL), PVR_OK);
    cr_expect_eq(pvr_barrier(w), PVR_EPEERLOST);
    pvr_transport_close(w);
    snprintf(prefix, sizeof prefix, "pvr-%s", job);
    cr_expect_eq(pvrt_shm_count(prefix, NULL, 0), 0, "segment left behind");
}

Test(fault, corrupt_inverts_the_first_byte_of_a_copy)
{
    pvr_fault_spec sp;
    pvr_transport *w, *peer;
    unsigned char m[3] = {0x11, 0x22, 0x33}, got[3];
    size_t len;
    memset(&sp, 0, sizeof sp);
    sp.action = PVR_FAULT_CORRUPT;
    sp.nth = 1;
    sp.persist = 1;
    fault_pair(&sp, 5000, &w, &peer);
    cr_assert_eq(pvr_send(w, 1, 1, m, 3), PVR_OK);
    cr_expect_eq(m[0], 0x11, "the caller's buffer was changed");
    cr_assert_eq(pvr_recv(peer, 0, 1, got, 3, &len), PVR_OK);
    cr_expect_eq(got[0], (unsigned char)~0x11);
    cr_expect_eq(got[1], 0x22);
    cr_assert_eq(pvr_send(peer, 0, 2, m, 3), PVR_OK);
    cr_assert_eq(pvr_sendrecv(w, 1, 2, m, 3, 1, 2, got, 3, &len), PVR_OK);
    cr_expect_eq(got[0], 0x11, "what it receives is not touched");
    cr_assert_eq(pvr_recv(peer, 0, 2, got, 3, &len), PVR_OK);
    cr_expect_eq(got[0], (unsigned char)~0x11, "the send half of a sendrecv");
    cr_expect_eq(pvr_send(w, 1, 3, NULL, 0), PVR_OK, "an empty message goes unchanged");
    cr_expect_eq(pvr_recv(peer, 0, 3, NULL, 0, &len), PVR_OK);
    fault_done(w, peer);
}
