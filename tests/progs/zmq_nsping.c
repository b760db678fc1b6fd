/*
 * zmq_nsping - a small 2-rank zmq job for the multi-host test: ping-pong,
 * put + fence, get, notify/wait, barrier. Everything (rank, size, job,
 * token, endpoints, timeout) comes from the pvr-run environment. Prints
 * "zmq_nsping rank R ok" and exits 0, or names what failed and exits 1.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/transport.h"

#define FAIL(...)                                                                        \
    do {                                                                                 \
        fprintf(stderr, "zmq_nsping rank %d: ", rank);                                   \
        fprintf(stderr, __VA_ARGS__);                                                    \
        fprintf(stderr, " [%s]\n", t ? pvr_transport_errmsg(t) : "");                    \
        pvr_transport_close(t);                                                          \
        return 1;                                                                        \
    } while (0)

int main(void)
{
    pvr_transport *t = NULL;
    pvr_err err;
    pvr_status s;
    unsigned char buf[65536], *win = NULL;
    size_t len;
    int rank = -1, peer;

    if ((s = pvr_transport_open("zmq", NULL, &t, &err))) {
        fprintf(stderr, "zmq_nsping: open: %s: %s\n", pvr_status_name(s), err.msg);
        return 1;
    }
    rank = pvr_transport_rank(t);
    if (pvr_transport_size(t) != 2) FAIL("needs 2 ranks");
    peer = 1 - rank;
    for (int i = 0; i < 10; i++) {
        size_t n = (size_t)1 << (i + 6);
        if (rank == 0) {
            for (size_t k = 0; k < n; k++) buf[k] = (unsigned char)(k * 7 + (size_t)i);
            if (pvr_send(t, 1, i, buf, n)) FAIL("send %zu", n);
            memset(buf, 0, n);
            if (pvr_recv(t, 1, i, buf, sizeof buf, &len) || len != n) FAIL("recv echo %zu", n);
            for (size_t k = 0; k < n; k++)
                if (buf[k] != (unsigned char)(k * 7 + (size_t)i + 1)) FAIL("echo byte %zu of %zu", k, n);
        } else {
            if (pvr_recv(t, 0, i, buf, sizeof buf, &len) || len != n) FAIL("recv %zu", n);
            for (size_t k = 0; k < n; k++) buf[k]++;
            if (pvr_send(t, 0, i, buf, n)) FAIL("send echo %zu", n);
        }
    }
    if (pvr_transport_expose(t, 4096, (void **)&win)) FAIL("expose");
    memset(buf, 0x30 + rank, 1024);
    if (pvr_put(t, peer, (size_t)rank * 1024, buf, 1024)) FAIL("put");
    if (pvr_fence(t)) FAIL("fence");
    for (int k = 0; k < 1024; k++)
        if (win[peer * 1024 + k] != 0x30 + peer) FAIL("window byte %d after fence", k);
    if (pvr_get(t, peer, (size_t)rank * 1024, buf, 1024)) FAIL("get");
    for (int k = 0; k < 1024; k++)
        if (buf[k] != 0x30 + rank) FAIL("get byte %d", k);
    if (rank == 0) {
        memset(buf, 0x77, 512);
        if (pvr_put(t, 1, 3000, buf, 512) || pvr_notify(t, 1, 5)) FAIL("put+notify");
    } else {
        if (pvr_wait(t, 0, 5)) FAIL("wait");
        for (int k = 0; k < 512; k++)
            if (win[3000 + k] != 0x77) FAIL("notified put byte %d", k);
    }
    if (pvr_transport_unexpose(t)) FAIL("unexpose");
    if (pvr_barrier(t)) FAIL("barrier");
    printf("zmq_nsping rank %d ok\n", rank);
    pvr_transport_close(t);
    return 0;
}
