/*
 * fuzz_zmq_frame.c - libFuzzer harness for the zmq transport's receive
 * path: zmqtx_handle (frame checks: part count, header size, magic,
 * version, job, token, kind, flags, piece size, source, destination,
 * payload length, connection binding, sequence) and zmqtx_dispatch behind
 * it (puts into the window, get requests/replies, fence, barrier,
 * queueing, reassembly of a message's pieces).
 *
 * zmqtx_handle is static in transports/zmq/zmq.c, so this file includes
 * zmq.c itself (no edit to the backend, no extra exports); the library it
 * links is built without PVR_WITH_ZMQ, so pvri_zmq_ops is defined once.
 *
 * The handle is rank 1 of 4 with job "fuzz" and a fixed token, a 64-byte
 * exposed window, no sockets (a reply the dispatcher tries to send fails
 * cleanly with "send: Socket operation on non-socket"). One input is a
 * sequence of received messages, so the per-connection state (bound ids,
 * sequence numbers, queues, fence/barrier epochs) carries from one to the
 * next:
 *   message := nparts:u8 (1..4) then nparts x (len:u16le, bytes)
 * Part 0 is the routing id, part 1 the 80-byte header, part 2 the payload.
 * Pieces are 64 bytes long here (PVRI_ZMQ_FRAG), not 256 KiB, so a
 * message of several pieces fits in an input.
 */
/* Pieces of 64 bytes: a message of two or three pieces fits in an input. */
#define PVRI_ZMQ_FRAG 64u
#include "../../transports/zmq/zmq.c"

#define FZ_RANKS 4
#define FZ_ME 1
#define FZ_WIN 64
#define FZ_TOKEN "00112233445566778899aabbccddeeff"

static int fz_setup(pvr_transport *t, zmqtx *z)
{
    memset(t, 0, sizeof *t);
    memset(z, 0, sizeof *z);
    t->ops = &pvri_zmq_ops;
    t->rank = FZ_ME;
    t->size = FZ_RANKS;
    t->timeout_ms = 0;
    t->state = z;
    snprintf(t->job, sizeof t->job, "fuzz");
    z->nranks = FZ_RANKS;
    z->job = pvri_zmq_job_hash("fuzz");
    if (pvri_zmq_parse_token(FZ_TOKEN, z->token) != 0) return -1;
    z->dealers = calloc(FZ_RANKS, sizeof *z->dealers);
    z->send_seq = calloc(FZ_RANKS, sizeof *z->send_seq);
    z->recv_seq = calloc(FZ_RANKS, sizeof *z->recv_seq);
    z->queue = calloc(FZ_RANKS, sizeof *z->queue);
    z->partial = calloc(FZ_RANKS, sizeof *z->partial);
    z->conn = calloc(FZ_RANKS, sizeof *z->conn);
    z->acked = calloc(FZ_RANKS, 1);
    z->fdone = calloc(FZ_RANKS, sizeof *z->fdone);
    z->fready = calloc(FZ_RANKS, sizeof *z->fready);
    z->barin = calloc(FZ_RANKS, sizeof *z->barin);
    z->lost_at = calloc(FZ_RANKS, sizeof *z->lost_at);
    z->win = calloc(FZ_WIN, 1);
    z->win_len = FZ_WIN;
    z->in_progress = 1; /* a reply must not run the progress engine (no router) */
    z->queue_max = 4096; /* PVR_ZMQ_QUEUE_MB's bound, small: 0 would refuse every DATA and NOTIFY */
    if (!z->dealers || !z->send_seq || !z->recv_seq || !z->queue || !z->partial || !z->conn || !z->acked ||
        !z->fdone || !z->fready || !z->barin || !z->lost_at || !z->win)
        return -1;
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    pvr_transport t;
    zmqtx z;
    size_t pos = 0;
    int msgs = 0;
    if (fz_setup(&t, &z) != 0) abort();
    while (pos < size && msgs < 64) {
        zmq_msg_t parts[4];
        int np = data[pos++] % 4 + 1, k, ok = 1;
        for (k = 0; k < np; k++) {
            size_t n = 0;
            if (pos + 2 <= size) {
                n = (size_t)data[pos] | (size_t)data[pos + 1] << 8;
                pos += 2;
            } else {
                pos = size;
            }
            if (n > size - pos) n = size - pos;
            if (zmq_msg_init_size(&parts[k], n) != 0) {
                ok = 0;
                np = k;
                break;
            }
            if (n) memcpy(zmq_msg_data(&parts[k]), data + pos, n);
            pos += n;
        }
        if (ok) {
            pvr_status s = zmqtx_handle(&t, parts, np);
            if (s != PVR_OK && !t.errmsg[0]) abort(); /* a failure names its reason */
            if (!memchr(z.last_drop, 0, sizeof z.last_drop)) abort();
        }
        for (k = 0; k < np; k++) zmq_msg_close(&parts[k]);
        msgs++;
    }
    zmqtx_close(&t);
    return 0;
}
