/*
 * zmq.c - the "zmq" transport: libzmq 4.3 over TCP, one host or several.
 *
 * Layout of this file:
 *   1. wire header helpers (format documented in zmq_internal.h)
 *   2. endpoint lists (PVR_ENDPOINTS / PVR_HOSTS_FILE) and the token
 *   3. state, queues, the connection table
 *   4. sending
 *   5. receiving and the progress engine (frame checks, dispatch)
 *   6. the ops: open/close, send/recv/sendrecv, barrier, one-sided, notify
 *
 * Sockets. Rank r binds one ROUTER on its own endpoint (the address in the
 * list: loopback by default, all interfaces only when the list says "*" or
 * 0.0.0.0) and receives everything there. It sends to peer p over one
 * DEALER connected to p's endpoint, created at open. The DEALER carries a
 * fixed routing id ('P', rank, job hash), so a reconnect keeps its
 * identity and a second connection claiming the same id is refused by the
 * ROUTER. Per-pair order is the order of one TCP stream.
 *
 * One host. With PVR_ZMQ_IPC=1, when both ends of a pair are on loopback
 * (pvr-run's default endpoints), the DEALER connects over ipc:// instead
 * of TCP: every rank whose own endpoint is on loopback also binds its
 * ROUTER to ipc:///tmp/pvr-zmq-<job hash>-<port> (its TCP port keeps the
 * path its own; close removes the file), the same ZMTP with the same
 * security, without the TCP stack. Not the default yet: tests/zmq checks
 * TCP itself (the CURVE capture on lo, the old-peer and queue-limit
 * cases) and would need PVR_ZMQ_IPC=0 where it does.
 *
 * Open waits until every peer is reachable: r sends HELLO to each peer and
 * waits for each peer's ACK (a peer ACKs a HELLO whenever it progresses),
 * all under the timeout, so ranks may start at different times. It fails
 * at once, without waiting for the timeout, when a peer refused r's
 * credentials or speaks another security mechanism (see Security).
 *
 * Pieces. No ZeroMQ frame carries more than PVRI_ZMQ_FRAG (256 KiB) of
 * payload: a longer message travels as several frames sent back to back,
 * reassembled in order by the receiver, which keeps the pieces' zmq
 * messages and copies them out once, at the recv (zmq_internal.h has the
 * header fields). So the ROUTER's ZMQ_MAXMSGSIZE can be one piece (plus
 * room for CURVE), whatever the application sends.
 *
 * Checks. Every frame is [routing id][80-byte header][payload]. The
 * receiver drops (counts, and saves the reason in t->errmsg) a frame with a
 * wrong part count, header size, magic, version, job id, token, kind,
 * flags, a payload frame over PVRI_ZMQ_FRAG, an out-of-range source,
 * another destination, a payload size that does not match the header, a
 * connection that belongs to another rank, or a sequence number already
 * seen. The first fully valid frame on a connection binds that connection
 * to its source rank. Frames that pass these checks but break the protocol
 * (a put outside the window, a get reply nobody asked for, a piece that
 * does not continue its message or has the wrong length, a sequence gap =
 * lost messages) fail the current call with PVR_EPROTO.
 *
 * Progress rule. Nothing happens in the background but the security
 * handshake (its ZAP handler is a thread, see Security): incoming frames
 * are read, checked and acted on only inside a zmq op of this handle
 * (send, recv, sendrecv, barrier, expose/unexpose, put, get, fence,
 * notify, wait) or pvri_zmq_progress(). That is when HELLOs are ACKed,
 * puts are applied to the window, gets are answered, and messages for
 * other (source, tag) pairs are queued. A rank that computes for a long
 * time without calling the transport delays its peers' gets (not their
 * puts, which are buffered). Messages are matched per (source, tag) in
 * arrival order.
 *
 * One-sided, emulated over messages (PVR_CAP_EMULATED). expose mallocs the
 * window, then barriers (so no put can arrive before the window exists).
 * put = PUT frames (one per piece) the target applies on progress; get =
 * GETREQ answered by the target's progress with GETREP pieces, blocking
 * until the last. fence = two all-to-all rounds: FDONE after my puts
 * (per-pair order makes them arrive first), wait for every FDONE, so all
 * puts to me are applied; then FREADY, wait for every FREADY, so all puts
 * everywhere are applied before anyone leaves (a get right after the fence
 * sees them). notify is a NOTIFY message behind the puts on the same pair;
 * wait consumes one. unexpose = fence + free.
 *
 * barrier: gather to rank 0 (BARIN), release (BAROUT), with epoch numbers.
 *
 * Queues. A send never blocks: the DEALERs' high-water mark is 0
 * (unbounded), so a sendrecv cannot deadlock and the progress engine can
 * answer a get from inside any call; what a rank sends and its peer has
 * not taken in yet waits in the sender's libzmq. The receiving side is
 * bounded per peer: libzmq holds at most ZMQTX_RCVHWM (256) complete
 * frames of a connection, then stops reading it (TCP pushes back on the
 * sender); the progress engine queues at most PVR_ZMQ_QUEUE_MB (default
 * 1024 MiB) of a source's messages nobody has received yet (past it the
 * receive fails with PVR_EPROTO naming the source; a message counts in
 * full from its first piece, so one longer than the limit fails there).
 * The payload is copied once into zmq messages on send and once out of
 * them on recv; unmatched messages wait in the queue without a copy.
 *
 * Timeouts and lost peers. Every wait ends after t->timeout_ms with
 * PVR_ETIMEDOUT naming the rank waited for. Each DEALER has a socket
 * monitor; when its connection to rank r closes (r died or closed), a wait
 * for r fails with PVR_EPEERLOST once the connection has stayed down for
 * min(2 s, timeout) - the grace lets r's last frames, which travel on the
 * other connection (r -> me), arrive first.
 *
 * Close sets ZMQ_LINGER to min(1000 ms, timeout): queued frames get that
 * long to leave, so close never hangs on a dead peer.
 *
 * Security. Every connection is authenticated in the ZMTP handshake,
 * before libzmq takes in a single frame of it for the application,
 * whenever the job has a token (PVR_TOKEN, 32 hex characters that pvr-run
 * draws from /dev/urandom for every job): with PLAIN by default, with
 * CURVE when PVR_ZMQ_CURVE=1. Without a token (a library caller that
 * passes none) the mechanism is NULL: anyone who can connect gets frames
 * to the frame checks. zmqtx_secure() is the one place where sockets get
 * their security options; pvri_zmq_security() says which one a handle
 * runs.
 *   The ZAP handler (RFC 27) that decides is a thread of the rank's own
 * (zmqtx_zap_main), bound in its zmq context before any socket that needs
 * it and stopped at close, so a handshake never waits for the rank to
 * call the transport: a peer (re)connecting while this rank renders for
 * minutes completes its handshake at once. It admits, for PLAIN, user
 * "pvr" with password = hex(BLAKE2b-256(token || "pvr-plain-password"))
 * (zmq_internal.h), for CURVE the job's client key, and refuses anything
 * else with status 400; a refusal is counted (pvri_zmq_refused) with the
 * reason and the client's address (ZAP: client ... refused: wrong
 * password / wrong user name / unknown client key).
 *   What the handshake bounds. Before it completes a connection can make
 * libzmq hold its greeting and one frame of at most the ROUTER's
 * ZMQ_MAXMSGSIZE (a piece plus 256 bytes; a frame announced longer closes
 * the connection before anything is allocated), for at most libzmq's
 * handshake interval (30 s). A peer without the credentials never gets
 * past the handshake: another mechanism (a NULL peer) is closed after the
 * greeting; another job's token or user name gets an ERROR command (which
 * libzmq 4.3.4 sends with a garbled name; its own clients still read it)
 * and is closed at its next frame or when the handshake interval ends.
 * None of its frames reach the ROUTER's pipe (hostile suite: 1 MiB frames
 * all flagged MORE, rank RSS +0.02 MB where it was +300 MB).
 * Many connections multiply the per-connection bound (up to the process's
 * file descriptor limit): a connection flood is not prevented.
 *   What it does not bound. A peer that passed the handshake - one that
 * holds the token - can still make libzmq buffer one unfinished multi-part
 * message without limit: libzmq keeps every part of a message in the
 * ROUTER's pipe, where the application cannot see it, until the last part
 * arrives; ZMQ_RCVHWM counts whole messages and ZMQ_MAXMSGSIZE single
 * frames, and libzmq has no per-message limit (measured: 300 MiB of 200
 * KB frames flagged MORE from a peer with the job's password, rank RSS
 * +300 MB). pvr's own sender never sends more than two parts, so only a
 * malicious holder of the token can; the token is the job's trust
 * boundary, and a message it completes with more parts is dropped by the
 * frame checks. The same goes for what a server sends to a DEALER (which
 * never reads; it takes frames of at most 4 KiB and one whole message):
 * under CURVE only a holder of the token can be that server, under PLAIN
 * also a squatter on the rank's port (below).
 *   Mismatched ranks. A rank whose peer speaks another mechanism (CURVE on
 * one side only, a token on one side only, an older pvr without handshake
 * authentication) or refuses its credentials (another token) fails open
 * (or the next wait for that peer) with PVR_ETRANSPORT naming the rank and
 * the mismatch, as soon as its DEALER's monitor reports it; the side that
 * only sees the other hang up reports, when its open times out, the most
 * telling refusal it saw.
 *   PLAIN (the default) authenticates the client only and sends its
 * password in clear: it keeps out whoever can connect but cannot read the
 * job's traffic (other users of a host on loopback, hosts that can reach
 * the ports). It hides nothing: the frames, the job token in every header
 * included, cross the wire in clear, and a process that squats a rank's
 * port before the rank binds it is sent the password. Its cost is the
 * handshake only.
 *   CURVE (PVR_ZMQ_CURVE=1) - use it whenever ranks talk over anything but
 * loopback: a shared or untrusted network, hosts of several users, a
 * --hosts job. Keys come from the token, nothing is distributed: server
 * secret = BLAKE2b-256(token || "pvr-curve-server"), client secret =
 * BLAKE2b-256(token || "pvr-curve-client") (libsodium crypto_generichash
 * over the 16 token bytes), public keys by crypto_scalarmult_base. Every
 * ROUTER is a CURVE server with the server secret; every DEALER a CURVE
 * client with the client pair and the server's public key. It protects
 * the confidentiality and integrity of every byte on every connection
 * (CurveZMQ: Curve25519 key exchange, XSalsa20-Poly1305 boxes,
 * per-connection short-term keys, so traffic recorded today cannot be
 * decrypted later from the long-term keys alone), and authenticates both
 * ends: a client without the token cannot complete the handshake, and a
 * rank only talks to a server that proves it holds the server secret. It
 * costs bandwidth (every byte is encrypted; see README).
 *   Neither protects against anyone who has the token (a leak of PVR_TOKEN
 * from the environment, /proc/<pid>/environ of the same user, a log): they
 * can derive every key and password and join or decrypt the job; all
 * ranks share one credential, so the handshake does not tell ranks apart
 * (the routing-id/rank binding does); neither hides traffic volume or
 * timing. The job-token frame check and all the other frame checks still
 * apply after the handshake, unchanged.
 * PVR_ZMQ_CURVE=1 without a token is PVR_EINVAL; with a libzmq built
 * without CURVE (zmq_has("curve") == 0) it is PVR_ENOTSUP; any value but
 * 0/1 is PVR_EINVAL.
 */
#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>
#include <pthread.h>
#include <sodium.h>
#include <zmq.h>
#include "pvr/transport_plugin.h"
#include "zmq_internal.h"

#define ZMQTX_MAX_RANKS 4096
#define ZMQTX_HOST_MAX 256
#define ZMQTX_LINGER_MAX_MS 1000
#define ZMQTX_LOST_GRACE_MS 2000
#define ZMQTX_ZAP_URL "inproc://zeromq.zap.01" /* fixed by ZAP (RFC 27) */
#define ZMQTX_ZAP_DOMAIN "pvr"
#define ZMQTX_ROUTER_MON "inproc://pvr-zmq-monitor-router"
#define ZMQTX_ZAP_PAIR "inproc://pvr-zmq-zap-pair"
#define ZMQTX_HS_FAILED \
    (ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL | ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL | ZMQ_EVENT_HANDSHAKE_FAILED_AUTH)
/* Complete frames libzmq may hold per incoming connection before it stops
 * reading that connection (TCP pushes back on the sender, whose own queue
 * is unbounded, so no send blocks): at most ZMQTX_RCVHWM * PVRI_ZMQ_FRAG
 * bytes per peer beside what the progress engine has queued. */
#define ZMQTX_RCVHWM 256
/* The longest ZMTP frame a ROUTER takes in: a piece, plus what CURVE adds
 * to a frame it encrypts (a MESSAGE command: name, nonce, box tag). */
#define ZMQTX_ROUTER_MAXMSG ((int64_t)PVRI_ZMQ_FRAG + 256)
/* A DEALER never reads: nothing legitimate arrives on it but the
 * handshake's few short commands. */
#define ZMQTX_DEALER_MAXMSG 4096

enum { ZMQTX_SEC_NULL, ZMQTX_SEC_PLAIN, ZMQTX_SEC_CURVE };

/* ---- 1. header --------------------------------------------------------- */

static void zmqtx_put16(unsigned char *p, uint16_t v)
{
    p[0] = (unsigned char)v;
    p[1] = (unsigned char)(v >> 8);
}
static void zmqtx_put32(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (8 * i));
}
static void zmqtx_put64(unsigned char *p, uint64_t v)
{
    for (int i = 0; i < 8; i++) p[i] = (unsigned char)(v >> (8 * i));
}
static uint16_t zmqtx_get16(const unsigned char *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static uint32_t zmqtx_get32(const unsigned char *p)
{
    uint32_t v = 0;
    for (int i = 3; i >= 0; i--) v = (v << 8) | p[i];
    return v;
}
static uint64_t zmqtx_get64(const unsigned char *p)
{
    uint64_t v = 0;
    for (int i = 7; i >= 0; i--) v = (v << 8) | p[i];
    return v;
}

void pvri_zmq_hdr_pack(const pvri_zmq_hdr *h, unsigned char *out)
{
    zmqtx_put32(out + 0, h->magic);
    zmqtx_put16(out + 4, h->version);
    zmqtx_put16(out + 6, h->kind);
    zmqtx_put64(out + 8, h->job);
    memcpy(out + 16, h->token, 16);
    zmqtx_put32(out + 32, h->src);
    zmqtx_put32(out + 36, h->dst);
    zmqtx_put32(out + 40, h->tag);
    zmqtx_put32(out + 44, h->flags);
    zmqtx_put64(out + 48, h->seq);
    zmqtx_put64(out + 56, h->len);
    zmqtx_put64(out + 64, h->off);
    zmqtx_put64(out + 72, h->aux);
}

int pvri_zmq_hdr_unpack(const unsigned char *in, size_t n, pvri_zmq_hdr *h)
{
    if (n != PVRI_ZMQ_HDR_SIZE) return -1;
    h->magic = zmqtx_get32(in + 0);
    h->version = zmqtx_get16(in + 4);
    h->kind = zmqtx_get16(in + 6);
    h->job = zmqtx_get64(in + 8);
    memcpy(h->token, in + 16, 16);
    h->src = zmqtx_get32(in + 32);
    h->dst = zmqtx_get32(in + 36);
    h->tag = zmqtx_get32(in + 40);
    h->flags = zmqtx_get32(in + 44);
    h->seq = zmqtx_get64(in + 48);
    h->len = zmqtx_get64(in + 56);
    h->off = zmqtx_get64(in + 64);
    h->aux = zmqtx_get64(in + 72);
    return 0;
}

uint64_t pvri_zmq_job_hash(const char *job)
{
    uint64_t h = 0xcbf29ce484222325ull;
    for (const unsigned char *p = (const unsigned char *)(job ? job : ""); *p; p++) {
        h ^= *p;
        h *= 0x100000001b3ull;
    }
    return h;
}

static int zmqtx_hexval(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

int pvri_zmq_parse_token(const char *hex, uint8_t out[16])
{
    memset(out, 0, 16);
    if (!hex || !*hex) return 0;
    if (strlen(hex) != 32) return -1;
    for (int i = 0; i < 16; i++) {
        int hi = zmqtx_hexval((unsigned char)hex[2 * i]), lo = zmqtx_hexval((unsigned char)hex[2 * i + 1]);
        if (hi < 0 || lo < 0) return -1;
        out[i] = (uint8_t)(hi << 4 | lo);
    }
    return 0;
}

static const char *zmqtx_kind_name(unsigned k)
{
    static const char *const names[] = {"?",      "HELLO", "ACK",    "DATA",  "PUT",   "GETREQ",
                                        "GETREP", "FDONE", "FREADY", "NOTIFY", "BARIN", "BAROUT"};
    return k < PVRI_ZMQ_K_MAX_ ? names[k] : "?";
}

/* ---- 2. endpoints and token -------------------------------------------- */

typedef struct zmqtx_ep {
    char bind_url[ZMQTX_HOST_MAX + 32];    /* tcp://host:port as given */
    char connect_url[ZMQTX_HOST_MAX + 32]; /* "*"/0.0.0.0/:: mapped to loopback */
    char host[ZMQTX_HOST_MAX];
    long port;
    int ipv6;
} zmqtx_ep;

/* Parses one "host:port" (host may be "[v6]") of n bytes. where names the
 * entry for the message ("PVR_ENDPOINTS entry 2", "hosts.txt:3"). */
static pvr_status zmqtx_parse_ep(pvr_transport *t, const char *s, size_t n, const char *where,
                                 zmqtx_ep *ep)
{
    char host[ZMQTX_HOST_MAX], portbuf[16];
    const char *colon, *hs, *he;
    size_t hl, pl;
    long port;
    int v6 = 0;

    while (n && isspace((unsigned char)*s)) s++, n--;
    while (n && isspace((unsigned char)s[n - 1])) n--;
    if (n == 0) return pvri_transport_fail(t, PVR_EINVAL, "%s: empty endpoint", where);
    if (s[0] == '[') {
        const char *rb = memchr(s, ']', n);
        if (!rb) return pvri_transport_fail(t, PVR_EINVAL, "%s ('%.*s'): '[' without ']'", where, (int)n, s);
        hs = s + 1;
        he = rb;
        if ((size_t)(rb - s) + 1 >= n || rb[1] != ':')
            return pvri_transport_fail(t, PVR_EINVAL, "%s ('%.*s'): missing ':port' after ']'", where,
                                       (int)n, s);
        colon = rb + 1;
        v6 = 1;
    } else {
        colon = NULL;
        for (size_t i = 0; i < n; i++)
            if (s[i] == ':') {
                if (colon)
                    return pvri_transport_fail(t, PVR_EINVAL,
                                               "%s ('%.*s'): more than one ':' (write IPv6 as [addr]:port)",
                                               where, (int)n, s);
                colon = s + i;
            }
        if (!colon)
            return pvri_transport_fail(t, PVR_EINVAL, "%s ('%.*s'): missing ':port' (want host:port)", where,
                                       (int)n, s);
        hs = s;
        he = colon;
    }
    hl = (size_t)(he - hs);
    if (hl == 0) return pvri_transport_fail(t, PVR_EINVAL, "%s ('%.*s'): empty host", where, (int)n, s);
    if (hl >= sizeof host)
        return pvri_transport_fail(t, PVR_EINVAL, "%s: host longer than %d characters", where,
                                   (int)sizeof host - 1);
    for (size_t i = 0; i < hl; i++) {
        unsigned char c = (unsigned char)hs[i];
        if (!(isalnum(c) || c == '.' || c == '-' || c == '_' || c == '*' || (v6 && (c == ':' || c == '%'))))
            return pvri_transport_fail(t, PVR_EINVAL, "%s ('%.*s'): bad character '%c' in host", where,
                                       (int)n, s, c);
    }
    memcpy(host, hs, hl);
    host[hl] = 0;
    pl = n - (size_t)(colon + 1 - s);
    if (pl == 0 || pl >= sizeof portbuf)
        return pvri_transport_fail(t, PVR_EINVAL, "%s ('%.*s'): port missing or too long", where, (int)n, s);
    memcpy(portbuf, colon + 1, pl);
    portbuf[pl] = 0;
    for (size_t i = 0; i < pl; i++)
        if (!isdigit((unsigned char)portbuf[i]))
            return pvri_transport_fail(t, PVR_EINVAL, "%s ('%.*s'): port '%s' is not a number", where,
                                       (int)n, s, portbuf);
    port = strtol(portbuf, NULL, 10);
    if (port < 1 || port > 65535)
        return pvri_transport_fail(t, PVR_EINVAL, "%s ('%.*s'): port %ld outside 1..65535", where, (int)n, s,
                                   port);
    ep->ipv6 = v6;
    memcpy(ep->host, host, hl + 1);
    ep->port = port;
    snprintf(ep->bind_url, sizeof ep->bind_url, v6 ? "tcp://[%s]:%ld" : "tcp://%s:%ld", host, port);
    if (strcmp(host, "*") == 0 || strcmp(host, "0.0.0.0") == 0)
        snprintf(ep->connect_url, sizeof ep->connect_url, "tcp://127.0.0.1:%ld", port);
    else if (v6 && strcmp(host, "::") == 0)
        snprintf(ep->connect_url, sizeof ep->connect_url, "tcp://[::1]:%ld", port);
    else
        snprintf(ep->connect_url, sizeof ep->connect_url, "%s", ep->bind_url);
    return PVR_OK;
}

/* "host:port,host:port,..." with exactly size entries. */
static pvr_status zmqtx_parse_list(pvr_transport *t, const char *list, int size, zmqtx_ep *eps)
{
    const char *p = list;
    int i = 0;
    for (;;) {
        const char *comma = strchr(p, ',');
        size_t n = comma ? (size_t)(comma - p) : strlen(p);
        char where[64];
        pvr_status s;
        if (i >= size) {
            int extra = 1;
            for (const char *q = p; (q = strchr(q, ',')); q++) extra++;
            return pvri_transport_fail(t, PVR_EINVAL, "endpoint list has %d entries but the job has %d ranks",
                                       size + extra, size);
        }
        snprintf(where, sizeof where, "endpoint list entry %d", i);
        if ((s = zmqtx_parse_ep(t, p, n, where, &eps[i]))) return s;
        i++;
        if (!comma) break;
        p = comma + 1;
    }
    if (i != size)
        return pvri_transport_fail(t, PVR_EINVAL, "endpoint list has %d entries but the job has %d ranks", i,
                                   size);
    return PVR_OK;
}

/* One "host:port" per line; '#' starts a comment; blank lines ignored. */
static pvr_status zmqtx_parse_hosts_file(pvr_transport *t, const char *path, int size, zmqtx_ep *eps)
{
    FILE *f = fopen(path, "r");
    char line[1024];
    int i = 0, lineno = 0;
    pvr_status s = PVR_OK;
    if (!f)
        return pvri_transport_fail(t, errno == ENOENT ? PVR_ENOENT : PVR_EIO, "PVR_HOSTS_FILE '%s': %s", path,
                                   strerror(errno));
    while (fgets(line, sizeof line, f)) {
        char *hash, where[PVR_ERR_MAX / 2];
        size_t n = strlen(line);
        lineno++;
        if (n == sizeof line - 1 && line[n - 1] != '\n' && !feof(f)) {
            s = pvri_transport_fail(t, PVR_EINVAL, "%s:%d: line longer than %d characters", path, lineno,
                                    (int)sizeof line - 2);
            break;
        }
        if ((hash = strchr(line, '#'))) *hash = 0;
        n = strlen(line);
        while (n && isspace((unsigned char)line[n - 1])) line[--n] = 0;
        {
            const char *b = line;
            while (*b && isspace((unsigned char)*b)) b++;
            if (!*b) continue;
            if (i >= size) {
                s = pvri_transport_fail(t, PVR_EINVAL, "%s:%d: more than %d endpoints for a %d-rank job", path,
                                        lineno, size, size);
                break;
            }
            snprintf(where, sizeof where, "%.200s:%d", path, lineno);
            if ((s = zmqtx_parse_ep(t, b, strlen(b), where, &eps[i]))) break;
            i++;
        }
    }
    if (!s && ferror(f)) s = pvri_transport_fail(t, PVR_EIO, "PVR_HOSTS_FILE '%s': read error", path);
    fclose(f);
    if (!s && i != size)
        s = pvri_transport_fail(t, PVR_EINVAL, "%s: %d endpoints for a %d-rank job", path, i, size);
    return s;
}

/* ---- 3. state ---------------------------------------------------------- */

/* A received (or being reassembled) DATA / NOTIFY message. Its payload
 * stays in the zmq messages it arrived in, one per piece, until a recv
 * copies them out. */
typedef struct zmqtx_node {
    struct zmqtx_node *next;
    int kind; /* DATA or NOTIFY */
    int tag;
    size_t len;     /* message length */
    size_t got;     /* bytes in the pieces so far; == len once complete */
    int npiece;     /* pieces held */
    int maxpiece;   /* pieces the message has (piece[] entries) */
    zmq_msg_t *piece; /* in order; == &one when maxpiece is 1 */
    zmq_msg_t one;
} zmqtx_node;

typedef struct zmqtx_queue {
    zmqtx_node *head, *tail;
    size_t bytes; /* payloads + node overhead queued, bounded by queue_max for peers */
} zmqtx_queue;

typedef struct zmqtx_conn {
    unsigned char id[256];
    size_t len; /* 0: no connection bound to this rank yet */
} zmqtx_conn;

typedef struct zmqtx {
    char ipc_path[96];           /* the file of our ipc:// endpoint, or "" */
    void *ctx;
    void *router;   /* bound on my endpoint; receives everything */
    void **dealers; /* [size], to each peer; NULL for me */
    void **mons;    /* [size] PAIR sockets reading each dealer's monitor */
    zmq_pollitem_t *items; /* [size + 1] router, then the monitors */
    int nitems;
    double *lost_at; /* [size] when the connection to a peer closed, 0 while up */
    zmqtx_ep *eps;
    int nranks;
    uint64_t job;
    uint8_t token[16];

    uint64_t *send_seq, *recv_seq; /* [size] */
    zmqtx_queue *queue;            /* [size] unmatched DATA / NOTIFY per source */
    zmqtx_node **partial;          /* [size] DATA message being reassembled, counted in queue[].bytes */
    zmqtx_conn *conn;              /* [size] routing id bound to each source */

    unsigned char *acked;     /* [size] open: peer ACKed my HELLO */
    uint64_t *fdone, *fready; /* [size] counts of FDONE / FREADY received */
    uint64_t fence_epoch;
    uint64_t *barin; /* [size] on rank 0: BARIN received */
    uint64_t barout; /* BAROUT received */
    uint64_t bar_epoch;

    unsigned char *win;
    size_t win_len;

    /* the one get in flight */
    int get_src;
    uint64_t get_id, get_next;
    unsigned char *get_buf;
    size_t get_off, get_len, get_got;
    int get_state; /* 0 none, 1 waiting, 2 done, 3 refused */

    int in_progress; /* progress engine running: sends must not recurse */
    size_t queue_max; /* per source: PVR_ZMQ_QUEUE_MB, default 1024 MiB */
    uint64_t dropped;
    char last_drop[PVR_ERR_MAX];

    /* security */
    int sec;                  /* ZMQTX_SEC_*: NULL (no token), PLAIN (token), CURVE (PVR_ZMQ_CURVE=1) */
    int curve;                /* sec == ZMQTX_SEC_CURVE */
    pvri_zmq_curve_keys keys; /* wiped at close */
    char plain_pass[65];      /* PLAIN password, wiped at close */
    struct zmqtx_zap *zap;    /* the ZAP handler thread, PLAIN and CURVE */
    void *zap_pair;           /* my end of the PAIR to it: "stop" out, refusal notes in */
    char zap_note[PVR_ERR_MAX / 2]; /* its last note (why it refused whom) */
    void *rmon;               /* PAIR reading the ROUTER's handshake events */
    uint64_t refused;         /* connections that failed the handshake */
    char last_refused[PVR_ERR_MAX];
    char best_refused[PVR_ERR_MAX]; /* the most telling one: a refusal or mismatch over a hang-up */
    int best_rank;            /* its rank: 2 refused/mismatch, 1 other protocol error, 0 hang-up */
    uint16_t *hs_event;       /* [size] a handshake failure on my DEALER to r that */
    uint32_t *hs_value;       /* [size]   cannot heal (r refused me / speaks another mechanism) */
} zmqtx;

static zmqtx *zmqtx_st(pvr_transport *t) { return (zmqtx *)pvri_tstate(t); }

extern const pvr_transport_ops pvri_zmq_ops;

uint64_t pvri_zmq_dropped(pvr_transport *t)
{
    return t && t->ops == &pvri_zmq_ops && t->state ? zmqtx_st(t)->dropped : 0;
}

const char *pvri_zmq_last_drop(pvr_transport *t)
{
    return t && t->ops == &pvri_zmq_ops && t->state ? zmqtx_st(t)->last_drop : "";
}

uint64_t pvri_zmq_refused(pvr_transport *t)
{
    return t && t->ops == &pvri_zmq_ops && t->state ? zmqtx_st(t)->refused : 0;
}

const char *pvri_zmq_last_refused(pvr_transport *t)
{
    return t && t->ops == &pvri_zmq_ops && t->state ? zmqtx_st(t)->last_refused : "";
}

int pvri_zmq_curve(pvr_transport *t)
{
    return t && t->ops == &pvri_zmq_ops && t->state ? zmqtx_st(t)->curve : 0;
}

static const char *zmqtx_sec_name(int sec)
{
    return sec == ZMQTX_SEC_CURVE ? "CURVE" : sec == ZMQTX_SEC_PLAIN ? "PLAIN" : "NULL";
}

const char *pvri_zmq_security(pvr_transport *t)
{
    return t && t->ops == &pvri_zmq_ops && t->state ? zmqtx_sec_name(zmqtx_st(t)->sec) : "";
}

int pvri_zmq_plain_password(const uint8_t token[16], char out[65])
{
    static const char label[] = "pvr-plain-password";
    unsigned char in[16 + sizeof label], h[32];
    if (sodium_init() < 0) return -1;
    memcpy(in, token, 16);
    memcpy(in + 16, label, sizeof label - 1);
    crypto_generichash(h, sizeof h, in, 16 + sizeof label - 1, NULL, 0);
    sodium_bin2hex(out, 65, h, sizeof h);
    sodium_memzero(in, sizeof in);
    sodium_memzero(h, sizeof h);
    return 0;
}

int pvri_zmq_curve_derive(const uint8_t token[16], pvri_zmq_curve_keys *k)
{
    static const char srv[] = "pvr-curve-server", cli[] = "pvr-curve-client";
    unsigned char in[16 + sizeof srv];
    if (sodium_init() < 0) return -1;
    memcpy(in, token, 16);
    memcpy(in + 16, srv, sizeof srv - 1);
    crypto_generichash(k->server_secret, 32, in, 16 + sizeof srv - 1, NULL, 0);
    memcpy(in + 16, cli, sizeof cli - 1);
    crypto_generichash(k->client_secret, 32, in, 16 + sizeof cli - 1, NULL, 0);
    sodium_memzero(in, sizeof in);
    if (crypto_scalarmult_base(k->server_public, k->server_secret) != 0 ||
        crypto_scalarmult_base(k->client_public, k->client_secret) != 0)
        return -1;
    return 0;
}

/* A node for a message of len bytes in maxpiece pieces, every piece an
 * empty zmq message; NULL when out of memory. */
static zmqtx_node *zmqtx_node_new(int kind, int tag, size_t len, int maxpiece)
{
    zmqtx_node *n = malloc(sizeof *n);
    if (!n) return NULL;
    n->next = NULL;
    n->kind = kind;
    n->tag = tag;
    n->len = len;
    n->got = 0;
    n->npiece = 0;
    n->maxpiece = maxpiece < 1 ? 1 : maxpiece;
    n->piece = n->maxpiece == 1 ? &n->one : malloc((size_t)n->maxpiece * sizeof *n->piece);
    if (!n->piece) {
        free(n);
        return NULL;
    }
    for (int i = 0; i < n->maxpiece; i++) zmq_msg_init(&n->piece[i]);
    return n;
}

/* What a node holds in memory: its payload and its bookkeeping. */
static size_t zmqtx_node_cost(const zmqtx_node *n)
{
    return n->len + sizeof *n + (n->maxpiece > 1 ? (size_t)n->maxpiece * sizeof *n->piece : 0);
}

/* Copies the payload (n->got bytes) to buf. */
static void zmqtx_node_copy(const zmqtx_node *n, unsigned char *buf)
{
    size_t o = 0;
    for (int i = 0; i < n->npiece; i++) {
        zmq_msg_t *m = &n->piece[i];
        size_t k = zmq_msg_size(m);
        if (k) memcpy(buf + o, zmq_msg_data(m), k);
        o += k;
    }
}

/* Appends n, whose cost is already counted in q->bytes. */
static void zmqtx_queue_link(zmqtx_queue *q, zmqtx_node *n)
{
    n->next = NULL;
    if (q->tail) q->tail->next = n; else q->head = n;
    q->tail = n;
}

static void zmqtx_queue_push(zmqtx_queue *q, zmqtx_node *n)
{
    q->bytes += zmqtx_node_cost(n);
    zmqtx_queue_link(q, n);
}

/* Removes and returns the first node of (kind, tag), or NULL. */
static zmqtx_node *zmqtx_queue_take(zmqtx_queue *q, int kind, int tag)
{
    zmqtx_node *prev = NULL;
    for (zmqtx_node *n = q->head; n; prev = n, n = n->next) {
        if (n->kind != kind || n->tag != tag) continue;
        if (prev) prev->next = n->next; else q->head = n->next;
        if (q->tail == n) q->tail = prev;
        n->next = NULL;
        q->bytes -= zmqtx_node_cost(n);
        return n;
    }
    return NULL;
}

static void zmqtx_node_free(zmqtx_node *n)
{
    for (int i = 0; i < n->maxpiece; i++) zmq_msg_close(&n->piece[i]);
    if (n->piece != &n->one) free(n->piece);
    free(n);
}

static pvr_status zmqtx_zfail(pvr_transport *t, const char *what)
{
    int e = zmq_errno();
    return pvri_transport_fail(t, e == ENOMEM ? PVR_ENOMEM : PVR_ETRANSPORT, "%s: %s", what, zmq_strerror(e));
}

/* Remaining milliseconds until deadline, at least 1 while time is left. */
static int zmqtx_left(double deadline)
{
    double left = deadline - pvri_now_ms();
    if (left <= 0) return 0;
    if (left > INT_MAX) return INT_MAX;
    return (int)ceil(left);
}

/* ---- 4. sending -------------------------------------------------------- */

/* Sends one frame [header][payload] to peer dst != me. Never blocks in
 * practice (HWM 0); if libzmq pushes back anyway, waits under the timeout. */
static pvr_status zmqtx_send_frame(pvr_transport *t, int dst, unsigned kind, uint32_t tag, uint64_t off,
                                   uint64_t aux, const void *buf, size_t len)
{
    zmqtx *z = zmqtx_st(t);
    unsigned char hb[PVRI_ZMQ_HDR_SIZE];
    pvri_zmq_hdr h;
    zmq_msg_t m;
    void *sock = z->dealers[dst];
    double deadline = pvri_now_ms() + t->timeout_ms;
    int rc;

    memset(&h, 0, sizeof h);
    h.magic = PVRI_ZMQ_MAGIC;
    h.version = PVRI_ZMQ_VERSION;
    h.kind = (uint16_t)kind;
    h.job = z->job;
    memcpy(h.token, z->token, 16);
    h.src = (uint32_t)t->rank;
    h.dst = (uint32_t)dst;
    h.tag = tag;
    h.seq = z->send_seq[dst] + 1;
    h.len = len;
    h.off = off;
    h.aux = aux;
    pvri_zmq_hdr_pack(&h, hb);

    if (zmq_msg_init_size(&m, len) != 0)
        return pvri_transport_fail(t, PVR_ENOMEM, "send to rank %d: no memory for %zu bytes", dst, len);
    if (len) memcpy(zmq_msg_data(&m), buf, len);

    /* The first part decides whether the message fits; the rest of a
     * multi-part message always follows it. */
    while ((rc = zmq_send(sock, hb, sizeof hb, ZMQ_SNDMORE | ZMQ_DONTWAIT)) < 0) {
        zmq_pollitem_t it = {sock, 0, ZMQ_POLLOUT, 0};
        int left;
        if (zmq_errno() != EAGAIN && zmq_errno() != EINTR) {
            zmq_msg_close(&m);
            return zmqtx_zfail(t, "send");
        }
        if (!(left = zmqtx_left(deadline))) {
            zmq_msg_close(&m);
            return pvri_transport_fail(t, PVR_ETIMEDOUT, "send %s to rank %d: queue full for %d ms",
                                       zmqtx_kind_name(kind), dst, t->timeout_ms);
        }
        if (!z->in_progress) {
            pvr_status s = pvri_zmq_progress(t, 0);
            if (s) {
                zmq_msg_close(&m);
                return s;
            }
            if (left > 10) left = 10;
        }
        if (zmq_poll(&it, 1, left) < 0 && zmq_errno() != EINTR) {
            zmq_msg_close(&m);
            return zmqtx_zfail(t, "send: poll");
        }
    }
    while (zmq_msg_send(&m, sock, 0) < 0) {
        if (zmq_errno() == EINTR) continue;
        zmq_msg_close(&m);
        return zmqtx_zfail(t, "send payload");
    }
    z->send_seq[dst]++;
    return PVR_OK;
}

/* Sends buf[0..len) as frames of at most PVRI_ZMQ_FRAG payload bytes, back
 * to back (one empty frame when len is 0). A DATA piece carries its offset
 * in the message (off) and the message length (aux); PUT and GETREP pieces
 * their window offset off + o and aux unchanged. */
static pvr_status zmqtx_send_pieces(pvr_transport *t, int dst, unsigned kind, uint32_t tag, uint64_t off,
                                    uint64_t aux, const void *buf, size_t len)
{
    const unsigned char *p = buf;
    size_t o = 0;
    do {
        size_t n = len - o < PVRI_ZMQ_FRAG ? len - o : PVRI_ZMQ_FRAG;
        int data = kind == PVRI_ZMQ_K_DATA;
        pvr_status s = zmqtx_send_frame(t, dst, kind, tag, data ? o : off + o, data ? len : aux,
                                        p ? p + o : NULL, n);
        if (s) return s;
        o += n;
    } while (o < len);
    return PVR_OK;
}

/* ---- 5. receiving ------------------------------------------------------ */

static void zmqtx_drop(pvr_transport *t, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

static void zmqtx_drop(pvr_transport *t, const char *fmt, ...)
{
    zmqtx *z = zmqtx_st(t);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(z->last_drop, sizeof z->last_drop, fmt, ap);
    va_end(ap);
    z->dropped++;
    pvri_transport_fail(t, PVR_OK, "dropped frame #%llu: %s", (unsigned long long)z->dropped, z->last_drop);
}

static void zmqtx_id_text(const unsigned char *id, size_t n, char *out, size_t cap)
{
    size_t o = 0;
    for (size_t i = 0; i < n && o + 3 < cap; i++) o += (size_t)snprintf(out + o, cap - o, "%02x", id[i]);
    if (cap) out[o < cap ? o : cap - 1] = 0;
}

/* Acts on one checked frame. payload is owned by the caller unless moved
 * into the queue (then *taken = 1). */
static pvr_status zmqtx_dispatch(pvr_transport *t, const pvri_zmq_hdr *h, zmq_msg_t *payload, int *taken)
{
    zmqtx *z = zmqtx_st(t);
    int src = (int)h->src;
    const unsigned char *data = zmq_msg_data(payload);
    size_t len = zmq_msg_size(payload);

    switch (h->kind) {
    case PVRI_ZMQ_K_HELLO:
        return zmqtx_send_frame(t, src, PVRI_ZMQ_K_ACK, 0, 0, 0, NULL, 0);
    case PVRI_ZMQ_K_ACK:
        z->acked[src] = 1;
        return PVR_OK;
    case PVRI_ZMQ_K_NOTIFY:
    case PVRI_ZMQ_K_DATA: {
        zmqtx_node *n = z->partial[src];
        uint64_t total = h->kind == PVRI_ZMQ_K_DATA ? h->aux : 0, off = h->kind == PVRI_ZMQ_K_DATA ? h->off : 0;
        uint64_t want;
        if (h->kind == PVRI_ZMQ_K_NOTIFY && (len || h->off || h->aux))
            return pvri_transport_fail(t, PVR_EPROTO, "notify from rank %d with a payload or offset", src);
        if (off == 0) {
            size_t held = z->queue[src].bytes, need;
            int pieces = 1;
            if (n && h->kind == PVRI_ZMQ_K_DATA)
                return pvri_transport_fail(t, PVR_EPROTO,
                                           "rank %d began a new message (tag %u) while its %zu-byte message of tag "
                                           "%d had %zu bytes",
                                           src, (unsigned)h->tag, n->len, n->tag, n->got);
            if (total <= z->queue_max && total > PVRI_ZMQ_FRAG)
                pieces = (int)((total + PVRI_ZMQ_FRAG - 1) / PVRI_ZMQ_FRAG);
            need = (size_t)(total <= z->queue_max ? total : 0) + sizeof *n +
                   (pieces > 1 ? (size_t)pieces * sizeof(zmq_msg_t) : 0);
            /* A peer may not make us hold more than queue_max bytes it sent
             * that nobody has received yet (a flood from a rank with the
             * token); a long message counts in full from its first piece. */
            if (total > z->queue_max || held > z->queue_max || need > z->queue_max - held)
                return pvri_transport_fail(t, PVR_EPROTO,
                                           "rank %d has %zu bytes queued that nobody received yet; %llu more would "
                                           "pass the %zu MiB limit (PVR_ZMQ_QUEUE_MB)",
                                           src, held, (unsigned long long)total, z->queue_max >> 20);
            n = zmqtx_node_new(h->kind, (int)h->tag, (size_t)total, pieces);
            if (!n) return pvri_transport_fail(t, PVR_ENOMEM, "recv: out of memory queueing a message");
            z->queue[src].bytes += zmqtx_node_cost(n);
            if (h->kind == PVRI_ZMQ_K_DATA) z->partial[src] = n;
        } else if (!n || h->tag != (uint32_t)n->tag || total != n->len || off != n->got) {
            return pvri_transport_fail(t, PVR_EPROTO,
                                       "rank %d: piece at offset %llu of a %llu-byte message of tag %u does not "
                                       "continue %s",
                                       src, (unsigned long long)off, (unsigned long long)total, (unsigned)h->tag,
                                       n ? "the message being received" : "any message");
        }
        want = total - off < PVRI_ZMQ_FRAG ? total - off : PVRI_ZMQ_FRAG;
        if (len != want) {
            if (z->partial[src] == n) z->partial[src] = NULL;
            z->queue[src].bytes -= zmqtx_node_cost(n);
            zmqtx_node_free(n);
            return pvri_transport_fail(t, PVR_EPROTO,
                                       "rank %d: piece at offset %llu of a %llu-byte message has %zu bytes, not %llu",
                                       src, (unsigned long long)off, (unsigned long long)total, len,
                                       (unsigned long long)want);
        }
        zmq_msg_move(&n->piece[n->npiece++], payload);
        n->got += len;
        if (n->got == n->len) {
            if (z->partial[src] == n) z->partial[src] = NULL;
            zmqtx_queue_link(&z->queue[src], n);
        }
        *taken = 1;
        return PVR_OK;
    }
    case PVRI_ZMQ_K_PUT:
        if (!z->win)
            return pvri_transport_fail(t, PVR_EPROTO, "put from rank %d while no window is exposed", src);
        if (h->off > z->win_len || len > z->win_len - h->off)
            return pvri_transport_fail(t, PVR_EPROTO,
                                       "put from rank %d: [%llu, +%zu) outside the %zu-byte window", src,
                                       (unsigned long long)h->off, len, z->win_len);
        if (len) memcpy(z->win + h->off, data, len);
        return PVR_OK;
    case PVRI_ZMQ_K_GETREQ: {
        uint64_t want;
        if (len != 8) return pvri_transport_fail(t, PVR_EPROTO, "get request from rank %d: bad size", src);
        want = zmqtx_get64(data);
        if (!z->win || h->off > z->win_len || want > z->win_len - h->off)
            return zmqtx_send_frame(t, src, PVRI_ZMQ_K_GETREP, 1, h->off, h->aux, NULL, 0);
        return zmqtx_send_pieces(t, src, PVRI_ZMQ_K_GETREP, 0, h->off, h->aux, z->win + h->off, (size_t)want);
    }
    case PVRI_ZMQ_K_GETREP: {
        size_t want;
        if (z->get_state != 1 || src != z->get_src || h->aux != z->get_id)
            return pvri_transport_fail(t, PVR_EPROTO, "unexpected get reply from rank %d (id %llu)", src,
                                       (unsigned long long)h->aux);
        if (h->tag != 0 && z->get_got == 0 && len == 0) {
            z->get_state = 3;
            return PVR_OK;
        }
        want = z->get_len - z->get_got < PVRI_ZMQ_FRAG ? z->get_len - z->get_got : PVRI_ZMQ_FRAG;
        if (h->tag != 0 || h->off != z->get_off + z->get_got || len != want)
            return pvri_transport_fail(t, PVR_EPROTO,
                                       "get reply from rank %d: %zu bytes from offset %llu (status %u), expected %zu "
                                       "from offset %zu of the %zu asked for",
                                       src, len, (unsigned long long)h->off, (unsigned)h->tag, want,
                                       z->get_off + z->get_got, z->get_len);
        if (len) memcpy(z->get_buf + z->get_got, data, len);
        z->get_got += len;
        if (z->get_got == z->get_len) z->get_state = 2;
        return PVR_OK;
    }
    case PVRI_ZMQ_K_FDONE:
    case PVRI_ZMQ_K_FREADY: {
        uint64_t *c = h->kind == PVRI_ZMQ_K_FDONE ? &z->fdone[src] : &z->fready[src];
        if (h->aux != *c + 1)
            return pvri_transport_fail(t, PVR_EPROTO, "fence %s from rank %d for epoch %llu, expected %llu",
                                       zmqtx_kind_name(h->kind), src, (unsigned long long)h->aux,
                                       (unsigned long long)(*c + 1));
        (*c)++;
        return PVR_OK;
    }
    case PVRI_ZMQ_K_BARIN:
        if (t->rank != 0 || h->aux != z->barin[src] + 1)
            return pvri_transport_fail(t, PVR_EPROTO, "unexpected barrier arrival from rank %d", src);
        z->barin[src]++;
        return PVR_OK;
    case PVRI_ZMQ_K_BAROUT:
        if (src != 0 || h->aux != z->barout + 1)
            return pvri_transport_fail(t, PVR_EPROTO, "unexpected barrier release from rank %d", src);
        z->barout++;
        return PVR_OK;
    default:
        return pvri_transport_fail(t, PVR_EPROTO, "frame kind %u from rank %d", h->kind, src);
    }
}

/* Checks one received multi-part message; drops it (counted) or hands it
 * to dispatch. parts[0] = routing id, parts[1] = header, parts[2] = payload. */
static pvr_status zmqtx_handle(pvr_transport *t, zmq_msg_t *parts, int nparts)
{
    zmqtx *z = zmqtx_st(t);
    pvri_zmq_hdr h;
    const unsigned char *id;
    size_t idlen;
    char idtxt[64];
    int src, bound = -1, taken = 0;
    pvr_status s;

    id = zmq_msg_data(&parts[0]);
    idlen = zmq_msg_size(&parts[0]);
    zmqtx_id_text(id, idlen, idtxt, sizeof idtxt);
    if (nparts != 3) {
        zmqtx_drop(t, "connection %s: %d parts, expected header + payload", idtxt, nparts - 1);
        return PVR_OK;
    }
    if (pvri_zmq_hdr_unpack(zmq_msg_data(&parts[1]), zmq_msg_size(&parts[1]), &h) != 0) {
        zmqtx_drop(t, "connection %s: header of %zu bytes, expected %u", idtxt, zmq_msg_size(&parts[1]),
                   PVRI_ZMQ_HDR_SIZE);
        return PVR_OK;
    }
    if (h.magic != PVRI_ZMQ_MAGIC) {
        zmqtx_drop(t, "connection %s: bad magic 0x%08x", idtxt, (unsigned)h.magic);
        return PVR_OK;
    }
    if (h.version != PVRI_ZMQ_VERSION) {
        zmqtx_drop(t, "connection %s: protocol version %u, expected %u", idtxt, h.version, PVRI_ZMQ_VERSION);
        return PVR_OK;
    }
    if (h.job != z->job) {
        zmqtx_drop(t, "connection %s: frame from another job (job id hash %016llx, ours %016llx)", idtxt,
                   (unsigned long long)h.job, (unsigned long long)z->job);
        return PVR_OK;
    }
    if (memcmp(h.token, z->token, 16) != 0) {
        zmqtx_drop(t, "connection %s: wrong job token", idtxt);
        return PVR_OK;
    }
    if (h.src >= (uint32_t)z->nranks || (int)h.src == t->rank) {
        zmqtx_drop(t, "connection %s: source rank %u out of range (size %d, me %d)", idtxt, (unsigned)h.src,
                   z->nranks, t->rank);
        return PVR_OK;
    }
    src = (int)h.src;
    if (h.dst != (uint32_t)t->rank) {
        zmqtx_drop(t, "connection %s: frame for rank %u reached rank %d", idtxt, (unsigned)h.dst, t->rank);
        return PVR_OK;
    }
    if (h.kind == 0 || h.kind >= PVRI_ZMQ_K_MAX_) {
        zmqtx_drop(t, "connection %s: unknown frame kind %u", idtxt, h.kind);
        return PVR_OK;
    }
    if (h.flags != 0) {
        zmqtx_drop(t, "connection %s: flags 0x%08x, expected 0", idtxt, (unsigned)h.flags);
        return PVR_OK;
    }
    if (zmq_msg_size(&parts[2]) > PVRI_ZMQ_FRAG) {
        zmqtx_drop(t, "connection %s: payload frame of %zu bytes, longer than the %u-byte piece limit", idtxt,
                   zmq_msg_size(&parts[2]), PVRI_ZMQ_FRAG);
        return PVR_OK;
    }
    if (h.len != zmq_msg_size(&parts[2])) {
        zmqtx_drop(t, "connection %s: header says %llu payload bytes, frame has %zu", idtxt,
                   (unsigned long long)h.len, zmq_msg_size(&parts[2]));
        return PVR_OK;
    }
    /* Which rank owns this connection? */
    for (int r = 0; r < z->nranks; r++)
        if (z->conn[r].len == idlen && idlen && memcmp(z->conn[r].id, id, idlen) == 0) {
            bound = r;
            break;
        }
    if (bound >= 0 && bound != src) {
        zmqtx_drop(t, "connection %s belongs to rank %d but the frame claims rank %d", idtxt, bound, src);
        return PVR_OK;
    }
    if (bound < 0 && z->conn[src].len) {
        zmqtx_drop(t, "connection %s claims rank %d, which already has another connection", idtxt, src);
        return PVR_OK;
    }
    if (h.seq <= z->recv_seq[src]) {
        zmqtx_drop(t, "rank %d: sequence number %llu already seen (replay?)", src, (unsigned long long)h.seq);
        return PVR_OK;
    }
    if (h.seq != z->recv_seq[src] + 1)
        return pvri_transport_fail(t, PVR_EPROTO, "rank %d: messages lost (sequence %llu, expected %llu)", src,
                                   (unsigned long long)h.seq, (unsigned long long)(z->recv_seq[src] + 1));
    if (bound < 0) {
        if (idlen == 0 || idlen > sizeof z->conn[src].id) {
            zmqtx_drop(t, "rank %d: unusable routing id of %zu bytes", src, idlen);
            return PVR_OK;
        }
        memcpy(z->conn[src].id, id, idlen);
        z->conn[src].len = idlen;
    }
    z->recv_seq[src] = h.seq;
    s = zmqtx_dispatch(t, &h, &parts[2], &taken);
    return s;
}

/* Receives one message if one is waiting: 1 got one, 0 none, -1 error. */
static int zmqtx_recv_one(pvr_transport *t, pvr_status *st)
{
    zmqtx *z = zmqtx_st(t);
    zmq_msg_t parts[3], extra;
    int n = 0, more = 1, rc;
    *st = PVR_OK;
    while (more) {
        zmq_msg_t *m = n < 3 ? &parts[n] : &extra;
        zmq_msg_init(m);
        rc = zmq_msg_recv(m, z->router, n == 0 ? ZMQ_DONTWAIT : 0);
        if (rc < 0) {
            int e = zmq_errno();
            zmq_msg_close(m);
            if (n == 0 && e == EAGAIN) return 0;
            if (e == EINTR && n == 0) return 0;
            for (int i = 0; i < n && i < 3; i++) zmq_msg_close(&parts[i]);
            *st = pvri_transport_fail(t, PVR_ETRANSPORT, "receive: %s", zmq_strerror(e));
            return -1;
        }
        more = zmq_msg_more(m);
        if (n >= 3) zmq_msg_close(&extra);
        n++;
    }
    *st = zmqtx_handle(t, parts, n);
    for (int i = 0; i < n && i < 3; i++) zmq_msg_close(&parts[i]);
    return *st ? -1 : 1;
}

/* Reads one event from monitor socket mon: 1 got one, 0 none waiting.
 * Frame 1 is a 16-bit event id and a 32-bit value (host order), frame 2
 * the endpoint. */
static int zmqtx_mon_event(void *mon, uint16_t *ev, uint32_t *val, char *ep, size_t epcap)
{
    zmq_msg_t m;
    int more, first = 1;
    zmq_msg_init(&m);
    if (zmq_msg_recv(&m, mon, ZMQ_DONTWAIT) < 0) {
        zmq_msg_close(&m);
        return 0;
    }
    *ev = 0;
    *val = 0;
    if (zmq_msg_size(&m) >= 6) {
        memcpy(ev, zmq_msg_data(&m), 2);
        memcpy(val, (const unsigned char *)zmq_msg_data(&m) + 2, 4);
    }
    more = zmq_msg_more(&m);
    zmq_msg_close(&m);
    if (epcap) ep[0] = 0;
    while (more) { /* the endpoint part */
        zmq_msg_init(&m);
        if (zmq_msg_recv(&m, mon, 0) < 0) {
            zmq_msg_close(&m);
            break;
        }
        if (first && epcap) {
            size_t n = zmq_msg_size(&m) < epcap - 1 ? zmq_msg_size(&m) : epcap - 1;
            memcpy(ep, zmq_msg_data(&m), n);
            ep[n] = 0;
            for (size_t i = 0; i < n; i++)
                if (!isprint((unsigned char)ep[i])) ep[i] = '?';
        }
        first = 0;
        more = zmq_msg_more(&m);
        zmq_msg_close(&m);
    }
    return 1;
}

/* Why a security handshake failed, from a monitor event, for a rank whose
 * mechanism is sec. server: the event is on my ROUTER (someone connecting
 * to me), else on my DEALER to a rank. */
static const char *zmqtx_hs_reason(int sec, int server, uint16_t ev, uint32_t val, char *buf, size_t n)
{
    const char *me = zmqtx_sec_name(sec);
    if (ev == ZMQ_EVENT_HANDSHAKE_FAILED_AUTH && server)
        snprintf(buf, n, "this rank's ZAP handler refused its credentials (status %u): %s", val,
                 sec == ZMQTX_SEC_CURVE ? "not this job's CURVE client key (another job token?)"
                                        : "not this job's PLAIN password: wrong job token");
    else if (ev == ZMQ_EVENT_HANDSHAKE_FAILED_AUTH)
        snprintf(buf, n,
                 "it refused this rank's %s credentials (status %u): wrong job token (PVR_TOKEN differs between "
                 "ranks?)",
                 me, val);
    else if (ev == ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL && val == ZMQ_PROTOCOL_ERROR_ZMTP_MECHANISM_MISMATCH)
        snprintf(buf, n, "security mechanism mismatch: %s",
                 sec == ZMQTX_SEC_PLAIN
                     ? "this rank authenticates with PLAIN (it has a job token), the other side does not: it has "
                       "PVR_ZMQ_CURVE=1, or no job token, or is an older pvr without handshake authentication"
                 : sec == ZMQTX_SEC_CURVE
                     ? "this rank has PVR_ZMQ_CURVE=1, the other side does not (or has no job token, or is an older "
                       "pvr)"
                     : "this rank has no job token and does not authenticate, the other side does: give every rank "
                       "the same PVR_TOKEN");
    else if (ev == ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL && val == ZMQ_PROTOCOL_ERROR_ZMTP_CRYPTOGRAPHIC)
        snprintf(buf, n, "CURVE cryptographic check failed (keys of another job token?)");
    else if (ev == ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL)
        snprintf(buf, n, "ZMTP handshake protocol error 0x%08x", val);
    else
        snprintf(buf, n,
                 "handshake failed: %s (the other side hung up: another security mechanism or job token, or not "
                 "a pvr rank?)",
                 zmq_strerror((int)val));
    return buf;
}

/* How telling a handshake failure is (see best_rank). */
static int zmqtx_hs_rank(uint16_t ev, uint32_t val)
{
    if (ev == ZMQ_EVENT_HANDSHAKE_FAILED_AUTH ||
        (ev == ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL && val == ZMQ_PROTOCOL_ERROR_ZMTP_MECHANISM_MISMATCH))
        return 2;
    return ev == ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL ? 1 : 0;
}

static void zmqtx_refuse(pvr_transport *t, int rank, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

static void zmqtx_refuse(pvr_transport *t, int rank, const char *fmt, ...)
{
    zmqtx *z = zmqtx_st(t);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(z->last_refused, sizeof z->last_refused, fmt, ap);
    va_end(ap);
    if (!z->refused || rank >= z->best_rank) {
        memcpy(z->best_refused, z->last_refused, sizeof z->best_refused);
        z->best_rank = rank;
    }
    z->refused++;
    pvri_transport_fail(t, PVR_OK, "refused connection #%llu: %s", (unsigned long long)z->refused,
                        z->last_refused);
}

/* Takes the ZAP thread's notes (why it refused whom); keeps the last. */
static void zmqtx_read_notes(zmqtx *z)
{
    char buf[sizeof z->zap_note];
    int n;
    if (!z->zap_pair) return;
    while ((n = zmq_recv(z->zap_pair, buf, sizeof buf - 1, ZMQ_DONTWAIT)) >= 0) {
        if ((size_t)n > sizeof buf - 1) n = (int)sizeof buf - 1;
        buf[n] = 0;
        memcpy(z->zap_note, buf, (size_t)n + 1);
    }
}

/* Reads connection events: a DISCONNECTED on the DEALER to rank r means
 * r's end went away (process gone, or closed); a failed handshake on any
 * socket is counted as refused; one on the DEALER to r that cannot heal
 * by retrying (r refused my credentials, or speaks another mechanism) is
 * kept, and the next wait for r fails with it. */
static void zmqtx_read_monitors(pvr_transport *t)
{
    zmqtx *z = zmqtx_st(t);
    char ep[128], why[PVR_ERR_MAX];
    uint16_t id;
    uint32_t val;
    zmqtx_read_notes(z);
    if (z->rmon)
        while (zmqtx_mon_event(z->rmon, &id, &val, ep, sizeof ep))
            if (id & ZMQTX_HS_FAILED) {
                int auth = id == ZMQ_EVENT_HANDSHAKE_FAILED_AUTH;
                if (auth) zmqtx_read_notes(z); /* written before the reply that caused the event */
                zmqtx_refuse(t, zmqtx_hs_rank(id, val), "incoming connection on %s: %s%s%.200s", ep,
                             zmqtx_hs_reason(z->sec, 1, id, val, why, sizeof why), auth && z->zap_note[0] ? "; " : "",
                             auth ? z->zap_note : "");
                if (auth) z->zap_note[0] = 0;
            }
    for (int r = 0; r < z->nranks; r++) {
        if (!z->mons[r]) continue;
        while (zmqtx_mon_event(z->mons[r], &id, &val, ep, sizeof ep)) {
            if (id == ZMQ_EVENT_DISCONNECTED && !z->lost_at[r]) z->lost_at[r] = pvri_now_ms();
            if (id == ZMQ_EVENT_CONNECTED) z->lost_at[r] = 0;
            if (id & ZMQTX_HS_FAILED) {
                zmqtx_refuse(t, zmqtx_hs_rank(id, val), "connection to rank %d (%s): %s", r, ep,
                             zmqtx_hs_reason(z->sec, 0, id, val, why, sizeof why));
                if (zmqtx_hs_rank(id, val) == 2 && !(id == ZMQ_EVENT_HANDSHAKE_FAILED_AUTH && val == 300)) {
                    /* (ZAP status 300 is a temporary failure) */
                    z->hs_event[r] = id;
                    z->hs_value[r] = val;
                }
            }
        }
    }
}

static int zmqtx_msg_is(zmq_msg_t *m, const char *s)
{
    size_t n = strlen(s);
    return zmq_msg_size(m) == n && memcmp(zmq_msg_data(m), s, n) == 0;
}

/* The ZAP handler (RFC 27) runs in a thread of its own, started at open
 * before any socket that needs it, stopped at close: a handshake never
 * waits for this rank to call the transport (a rank may compute for
 * minutes while a peer reconnects). It only reads what it was given at
 * start; its refusal notes go to the handle's thread over a PAIR (at most
 * ZMQTX_ZAP_NOTES waiting; more are dropped, the monitor still counts
 * the refusals). */
#define ZMQTX_ZAP_NOTES 16

typedef struct zmqtx_zap {
    pthread_t thread;
    int started;
    void *rep;  /* bound on ZMQTX_ZAP_URL; used by the thread only */
    void *pair; /* the thread's end of the PAIR */
    int sec;
    char pass[65];
    uint8_t client_public[32];
} zmqtx_zap;

/* Answers one request if one is waiting: 0 none, 1 answered. PLAIN admits
 * user PVRI_ZMQ_PLAIN_USER with the job's password; CURVE the job's client
 * key. A request is [version][request id][domain][address][routing id]
 * [mechanism] then [user][password] (PLAIN) or [client key] (CURVE); the
 * reply [version][request id][status code][status text][user id]
 * [metadata]. */
static int zmqtx_zap_answer(zmqtx_zap *a)
{
    zmq_msg_t p[8], extra;
    int n = 0, more = 1, ok = 0, want = a->sec == ZMQTX_SEC_CURVE ? 7 : 8;
    const char *mech = zmqtx_sec_name(a->sec), *why;
    char addr[64] = "?", note[PVR_ERR_MAX / 2];
    while (more) {
        zmq_msg_t *m = n < 8 ? &p[n] : &extra;
        zmq_msg_init(m);
        if (zmq_msg_recv(m, a->rep, n == 0 ? ZMQ_DONTWAIT : 0) < 0) {
            zmq_msg_close(m);
            if (n == 0) return 0;
            break;
        }
        more = zmq_msg_more(m);
        if (n >= 8) zmq_msg_close(&extra);
        n++;
    }
    if (n < 6 || !zmqtx_msg_is(&p[0], "1.0"))
        why = "malformed request";
    else if (!zmqtx_msg_is(&p[5], mech))
        why = a->sec == ZMQTX_SEC_CURVE ? "not CURVE" : "not PLAIN";
    else if (n != want)
        why = "malformed request";
    else if (a->sec == ZMQTX_SEC_CURVE) {
        ok = zmq_msg_size(&p[6]) == 32 && sodium_memcmp(zmq_msg_data(&p[6]), a->client_public, 32) == 0;
        why = "unknown client key (another job token?)";
    } else if (!zmqtx_msg_is(&p[6], PVRI_ZMQ_PLAIN_USER)) {
        why = "wrong user name";
    } else {
        ok = zmq_msg_size(&p[7]) == 64 && sodium_memcmp(zmq_msg_data(&p[7]), a->pass, 64) == 0;
        why = "wrong password: another job token";
    }
    if (n >= 4) {
        size_t l = zmq_msg_size(&p[3]) < sizeof addr - 1 ? zmq_msg_size(&p[3]) : sizeof addr - 1;
        memcpy(addr, zmq_msg_data(&p[3]), l);
        addr[l] = 0;
        for (size_t i = 0; i < l; i++)
            if (!isprint((unsigned char)addr[i])) addr[i] = '?';
    }
    if (!ok) { /* before the reply: the refusal event follows the reply */
        int k = snprintf(note, sizeof note, "ZAP: client %s refused: %s", addr, why);
        zmq_send(a->pair, note, k > 0 && (size_t)k < sizeof note ? (size_t)k : strlen(note), ZMQ_DONTWAIT);
    }
    zmq_send(a->rep, "1.0", 3, ZMQ_SNDMORE);
    if (n >= 2) zmq_send(a->rep, zmq_msg_data(&p[1]), zmq_msg_size(&p[1]), ZMQ_SNDMORE);
    else zmq_send(a->rep, "", 0, ZMQ_SNDMORE);
    zmq_send(a->rep, ok ? "200" : "400", 3, ZMQ_SNDMORE);
    if (ok) zmq_send(a->rep, "OK", 2, ZMQ_SNDMORE);
    else zmq_send(a->rep, "not a member of this job", 24, ZMQ_SNDMORE);
    zmq_send(a->rep, ok ? "pvr" : "", ok ? 3 : 0, ZMQ_SNDMORE);
    zmq_send(a->rep, "", 0, 0);
    for (int i = 0; i < n && i < 8; i++) zmq_msg_close(&p[i]);
    return 1;
}

static void *zmqtx_zap_main(void *arg)
{
    zmqtx_zap *a = arg;
    zmq_pollitem_t it[2];
    it[0].socket = a->rep;
    it[1].socket = a->pair;
    for (;;) {
        int rc;
        it[0].fd = it[1].fd = 0;
        it[0].events = it[1].events = ZMQ_POLLIN;
        it[0].revents = it[1].revents = 0;
        rc = zmq_poll(it, 2, -1);
        if (rc < 0) {
            if (zmq_errno() == EINTR) continue;
            break;
        }
        if (it[1].revents & ZMQ_POLLIN) break; /* the handle says stop */
        if (it[0].revents & ZMQ_POLLIN)
            while (zmqtx_zap_answer(a)) {
            }
    }
    return NULL;
}

/* Stops the ZAP thread (if it runs) and frees what zmqtx_zap_start made. */
static void zmqtx_zap_stop(zmqtx *z)
{
    zmqtx_zap *a = z->zap;
    if (!a) return;
    if (a->started) {
        zmq_send(z->zap_pair, "", 0, ZMQ_DONTWAIT);
        pthread_join(a->thread, NULL);
    }
    if (a->rep) zmq_close(a->rep);
    if (a->pair) zmq_close(a->pair);
    if (z->zap_pair) zmq_close(z->zap_pair);
    z->zap_pair = NULL;
    sodium_memzero(a, sizeof *a);
    free(a);
    z->zap = NULL;
}

static pvr_status zmqtx_setopt(pvr_transport *t, void *sock, int opt, int val, const char *name)
{
    if (zmq_setsockopt(sock, opt, &val, sizeof val) != 0) return zmqtx_zfail(t, name);
    return PVR_OK;
}

/* Binds the ZAP handler and starts its thread: before any socket that
 * authenticates exists. */
static pvr_status zmqtx_zap_start(pvr_transport *t)
{
    zmqtx *z = zmqtx_st(t);
    zmqtx_zap *a = calloc(1, sizeof *a);
    pvr_status s;
    int e;
    if (!a) return pvri_transport_fail(t, PVR_ENOMEM, "open: out of memory for the ZAP handler");
    z->zap = a;
    a->sec = z->sec;
    memcpy(a->pass, z->plain_pass, sizeof a->pass);
    memcpy(a->client_public, z->keys.client_public, sizeof a->client_public);
    if (!(a->rep = zmq_socket(z->ctx, ZMQ_REP)) || !(a->pair = zmq_socket(z->ctx, ZMQ_PAIR)) ||
        !(z->zap_pair = zmq_socket(z->ctx, ZMQ_PAIR)))
        return zmqtx_zfail(t, "socket");
    if ((s = zmqtx_setopt(t, a->rep, ZMQ_LINGER, 0, "ZMQ_LINGER")) ||
        (s = zmqtx_setopt(t, a->pair, ZMQ_LINGER, 0, "ZMQ_LINGER")) ||
        (s = zmqtx_setopt(t, z->zap_pair, ZMQ_LINGER, 0, "ZMQ_LINGER")) ||
        (s = zmqtx_setopt(t, a->pair, ZMQ_SNDHWM, ZMQTX_ZAP_NOTES, "ZMQ_SNDHWM")) ||
        (s = zmqtx_setopt(t, z->zap_pair, ZMQ_RCVHWM, ZMQTX_ZAP_NOTES, "ZMQ_RCVHWM")))
        return s;
    if (zmq_bind(a->rep, ZMQTX_ZAP_URL) != 0) return zmqtx_zfail(t, "bind ZAP handler");
    if (zmq_bind(z->zap_pair, ZMQTX_ZAP_PAIR) != 0 || zmq_connect(a->pair, ZMQTX_ZAP_PAIR) != 0)
        return zmqtx_zfail(t, "ZAP handler pair");
    if ((e = pthread_create(&a->thread, NULL, zmqtx_zap_main, a)) != 0)
        return pvri_transport_fail(t, PVR_ETRANSPORT, "open: cannot start the ZAP handler thread: %s",
                                   strerror(e));
    a->started = 1;
    return PVR_OK;
}

/* PVR_ETRANSPORT when rank r refused my credentials or speaks another
 * security mechanism (retrying cannot help). */
static pvr_status zmqtx_check_handshake(pvr_transport *t, int r, const char *what)
{
    zmqtx *z = zmqtx_st(t);
    char why[PVR_ERR_MAX];
    if (r < 0 || !z->hs_event || !z->hs_event[r]) return PVR_OK;
    return pvri_transport_fail(t, PVR_ETRANSPORT, "%s: rank %d (%s) cannot be reached: %s", what, r,
                               z->eps ? z->eps[r].connect_url : "?",
                               zmqtx_hs_reason(z->sec, 0, z->hs_event[r], z->hs_value[r], why, sizeof why));
}

/* zmqtx_check_handshake, then PVR_EPEERLOST when the connection to rank r
 * has been down for longer than a grace period (its last frames may still
 * be arriving on the other connection, r -> me, when r closed normally). */
static pvr_status zmqtx_check_peer(pvr_transport *t, int r, const char *what)
{
    zmqtx *z = zmqtx_st(t);
    double grace = t->timeout_ms < ZMQTX_LOST_GRACE_MS ? t->timeout_ms : ZMQTX_LOST_GRACE_MS;
    pvr_status s = zmqtx_check_handshake(t, r, what);
    if (s) return s;
    if (r < 0 || !z->lost_at || !z->lost_at[r] || pvri_now_ms() - z->lost_at[r] < grace) return PVR_OK;
    return pvri_transport_fail(t, PVR_EPEERLOST, "%s: rank %d (%s) is gone: its connection closed %.0f ms ago",
                               what, r, z->eps ? z->eps[r].connect_url : "?", pvri_now_ms() - z->lost_at[r]);
}

/* Waits up to ms for input, then handles everything that is waiting. */
pvr_status pvri_zmq_progress(pvr_transport *t, int ms)
{
    zmqtx *z;
    zmq_pollitem_t it;
    pvr_status s = PVR_OK;
    int rc;
    if (!t || t->ops != &pvri_zmq_ops || !t->state) return PVR_EINVAL;
    z = zmqtx_st(t);
    if (!z->router) {
        if (ms > 0) zmq_poll(NULL, 0, ms);
        return PVR_OK;
    }
    it.socket = z->router;
    it.fd = 0;
    it.events = ZMQ_POLLIN;
    it.revents = 0;
    rc = z->nitems ? zmq_poll(z->items, z->nitems, ms < 0 ? 0 : ms) : zmq_poll(&it, 1, ms < 0 ? 0 : ms);
    if (rc < 0) {
        if (zmq_errno() == EINTR) return PVR_OK;
        return zmqtx_zfail(t, "poll");
    }
    if (rc == 0) return PVR_OK;
    if (z->nitems > 1) zmqtx_read_monitors(t);
    z->in_progress++;
    while ((rc = zmqtx_recv_one(t, &s)) > 0) {
    }
    z->in_progress--;
    return rc < 0 ? s : PVR_OK;
}

/* ---- 6. ops ------------------------------------------------------------ */

/* Chooses the handshake mechanism: CURVE with PVR_ZMQ_CURVE=1 (checks
 * that it can work, derives the keys), else PLAIN whenever the job has a
 * token (derives the password), else NULL. */
static pvr_status zmqtx_sec_config(pvr_transport *t, const pvr_transport_config *cfg)
{
    zmqtx *z = zmqtx_st(t);
    int token = cfg->token && *cfg->token;
    /* cfg->zmq_curve: the field, else PVR_ZMQ_CURVE (pvr_transport_config_env) */
    if (cfg->zmq_curve == PVR_KNOB_ON) {
        if (!zmq_has("curve")) {
            int major, minor, patch;
            zmq_version(&major, &minor, &patch);
            return pvri_transport_fail(t, PVR_ENOTSUP,
                                       "PVR_ZMQ_CURVE=1, but this libzmq %d.%d.%d has no CURVE support "
                                       "(zmq_has(\"curve\") is 0): use a libzmq built with libsodium, or unset "
                                       "PVR_ZMQ_CURVE",
                                       major, minor, patch);
        }
        if (!token)
            return pvri_transport_fail(t, PVR_EINVAL,
                                       "PVR_ZMQ_CURVE=1 needs the job token the CURVE keys are derived from: set "
                                       "PVR_TOKEN (32 hex characters; pvr-run sets one) or cfg.token");
        if (pvri_zmq_curve_derive(z->token, &z->keys) != 0)
            return pvri_transport_fail(t, PVR_ETRANSPORT, "PVR_ZMQ_CURVE=1: libsodium failed to initialise");
        z->sec = ZMQTX_SEC_CURVE;
        z->curve = 1;
        return PVR_OK;
    }
    if (token) {
        if (pvri_zmq_plain_password(z->token, z->plain_pass) != 0)
            return pvri_transport_fail(t, PVR_ETRANSPORT, "handshake authentication: libsodium failed to initialise");
        z->sec = ZMQTX_SEC_PLAIN;
    }
    return PVR_OK;
}

/* The one place sockets get their security options: the ROUTER (server)
 * the PLAIN server role or the CURVE server secret, and the ZAP domain; a
 * DEALER (client) the PLAIN user and password, or the CURVE client key
 * pair and the server's public key. */
static pvr_status zmqtx_secure(pvr_transport *t, void *sock, int server)
{
    zmqtx *z = zmqtx_st(t);
    int one = 1;
    if (z->sec == ZMQTX_SEC_PLAIN) {
        if (server) {
            if (zmq_setsockopt(sock, ZMQ_PLAIN_SERVER, &one, sizeof one) != 0 ||
                zmq_setsockopt(sock, ZMQ_ZAP_DOMAIN, ZMQTX_ZAP_DOMAIN, strlen(ZMQTX_ZAP_DOMAIN)) != 0)
                return zmqtx_zfail(t, "PLAIN server options");
            return PVR_OK;
        }
        if (zmq_setsockopt(sock, ZMQ_PLAIN_USERNAME, PVRI_ZMQ_PLAIN_USER, strlen(PVRI_ZMQ_PLAIN_USER)) != 0 ||
            zmq_setsockopt(sock, ZMQ_PLAIN_PASSWORD, z->plain_pass, 64) != 0)
            return zmqtx_zfail(t, "PLAIN client options");
        return PVR_OK;
    }
    if (z->sec != ZMQTX_SEC_CURVE) return PVR_OK;
    if (server) {
        if (zmq_setsockopt(sock, ZMQ_CURVE_SERVER, &one, sizeof one) != 0 ||
            zmq_setsockopt(sock, ZMQ_CURVE_SECRETKEY, z->keys.server_secret, 32) != 0 ||
            zmq_setsockopt(sock, ZMQ_ZAP_DOMAIN, ZMQTX_ZAP_DOMAIN, strlen(ZMQTX_ZAP_DOMAIN)) != 0)
            return zmqtx_zfail(t, "CURVE server options");
        return PVR_OK;
    }
    if (zmq_setsockopt(sock, ZMQ_CURVE_SERVERKEY, z->keys.server_public, 32) != 0 ||
        zmq_setsockopt(sock, ZMQ_CURVE_PUBLICKEY, z->keys.client_public, 32) != 0 ||
        zmq_setsockopt(sock, ZMQ_CURVE_SECRETKEY, z->keys.client_secret, 32) != 0)
        return zmqtx_zfail(t, "CURVE client options");
    return PVR_OK;
}

/* ipc:// between ranks whose endpoints are both on loopback (see "One
 * host" above), with cfg->zmq_ipc on (PVR_ZMQ_IPC=1). */
static int zmqtx_ipc_on(const pvr_transport_config *cfg) { return cfg->zmq_ipc == PVR_KNOB_ON; }

static int zmqtx_loopback(const zmqtx_ep *ep)
{
    return strncmp(ep->connect_url, "tcp://127.", 10) == 0 || strncmp(ep->connect_url, "tcp://[::1]", 11) == 0 ||
           strcmp(ep->host, "localhost") == 0;
}

/* The ranks on this rank's host, by the host their endpoint names (every
 * loopback endpoint is this host): pvr_transport_node_size. */
static void zmqtx_node_of(pvr_transport *t, const zmqtx_ep *eps, int n, int me)
{
    int lo_me = zmqtx_loopback(&eps[me]), count = 0, index = 0;
    for (int r = 0; r < n; r++) {
        int same = lo_me ? zmqtx_loopback(&eps[r]) : !zmqtx_loopback(&eps[r]) && strcmp(eps[r].host, eps[me].host) == 0;
        if (!same) continue;
        if (r < me) index++;
        count++;
    }
    t->node_size = count;
    t->node_rank = index;
}

static void zmqtx_ipc_url(uint64_t job, const zmqtx_ep *ep, char *buf, size_t n)
{
    snprintf(buf, n, "ipc:///tmp/pvr-zmq-%016llx-%ld", (unsigned long long)job, ep->port);
}

/* Binds the ROUTER to ep. libzmq binds to addresses and interface names
 * only, so a host name ("localhost", "node7") is resolved here first. */
static pvr_status zmqtx_bind(pvr_transport *t, const zmqtx_ep *ep)
{
    zmqtx *z = zmqtx_st(t);
    struct addrinfo hints, *res = NULL;
    char addr[INET6_ADDRSTRLEN], url[sizeof ep->bind_url];
    int e, gai;
    if (zmq_bind(z->router, ep->bind_url) == 0) return PVR_OK;
    e = zmq_errno();
    if (e != ENODEV)
        return pvri_transport_fail(t, PVR_ETRANSPORT, "rank %d: cannot bind %s: %s", t->rank, ep->bind_url,
                                   zmq_strerror(e));
    memset(&hints, 0, sizeof hints);
    hints.ai_family = ep->ipv6 ? AF_UNSPEC : AF_INET;
    hints.ai_socktype = SOCK_STREAM;
    if ((gai = getaddrinfo(ep->host, NULL, &hints, &res)) != 0 || !res)
        return pvri_transport_fail(t, PVR_ETRANSPORT, "rank %d: cannot bind %s: host '%s' does not resolve (%s)",
                                   t->rank, ep->bind_url, ep->host, gai_strerror(gai));
    if (res->ai_family == AF_INET6)
        inet_ntop(AF_INET6, &((struct sockaddr_in6 *)(void *)res->ai_addr)->sin6_addr, addr, sizeof addr);
    else
        inet_ntop(AF_INET, &((struct sockaddr_in *)(void *)res->ai_addr)->sin_addr, addr, sizeof addr);
    snprintf(url, sizeof url, res->ai_family == AF_INET6 ? "tcp://[%s]:%ld" : "tcp://%s:%ld", addr, ep->port);
    freeaddrinfo(res);
    if (zmq_bind(z->router, url) != 0) {
        e = zmq_errno();
        return pvri_transport_fail(t, PVR_ETRANSPORT, "rank %d: cannot bind %s (%s): %s", t->rank, url,
                                   ep->bind_url, zmq_strerror(e));
    }
    return PVR_OK;
}

static void zmqtx_close(pvr_transport *t)
{
    zmqtx *z = zmqtx_st(t);
    int linger;
    if (!z) return;
    linger = t->timeout_ms > 0 && t->timeout_ms < ZMQTX_LINGER_MAX_MS ? t->timeout_ms : ZMQTX_LINGER_MAX_MS;
    if (z->queue)
        for (int r = 0; r < z->nranks; r++)
            for (zmqtx_node *n = z->queue[r].head, *next; n; n = next) {
                next = n->next;
                zmqtx_node_free(n);
            }
    if (z->partial)
        for (int r = 0; r < z->nranks; r++)
            if (z->partial[r]) zmqtx_node_free(z->partial[r]);
    if (z->mons)
        for (int r = 0; r < z->nranks; r++)
            if (z->mons[r]) {
                if (z->dealers && z->dealers[r]) zmq_socket_monitor(z->dealers[r], NULL, 0);
                zmq_close(z->mons[r]);
            }
    if (z->dealers)
        for (int r = 0; r < z->nranks; r++)
            if (z->dealers[r]) {
                zmq_setsockopt(z->dealers[r], ZMQ_LINGER, &linger, sizeof linger);
                zmq_close(z->dealers[r]);
            }
    if (z->router) {
        int zero = 0;
        if (z->rmon) zmq_socket_monitor(z->router, NULL, 0);
        zmq_setsockopt(z->router, ZMQ_LINGER, &zero, sizeof zero);
        zmq_close(z->router);
        if (z->ipc_path[0]) unlink(z->ipc_path); /* libzmq leaves the file */
    }
    if (z->rmon) zmq_close(z->rmon);
    zmqtx_zap_stop(z); /* after the ROUTER: no handshake can need it any more */
    if (z->ctx)
        while (zmq_ctx_term(z->ctx) != 0 && zmq_errno() == EINTR) {
        }
    free(z->dealers);
    free(z->eps);
    free(z->send_seq);
    free(z->recv_seq);
    free(z->queue);
    free(z->partial);
    free(z->conn);
    free(z->acked);
    free(z->fdone);
    free(z->fready);
    free(z->barin);
    free(z->win);
    free(z->mons);
    free(z->lost_at);
    free(z->items);
    free(z->hs_event);
    free(z->hs_value);
    sodium_memzero(&z->keys, sizeof z->keys);
    sodium_memzero(z->plain_pass, sizeof z->plain_pass);
    memset(z, 0, sizeof *z);
}

static pvr_status zmqtx_open(pvr_transport *t, const pvr_transport_config *cfg)
{
    zmqtx *z = zmqtx_st(t);
    const char *hosts = NULL;
    int n = cfg->size, me = cfg->rank, ipv6 = 0;
    pvr_status s;
    double deadline;

    if (n < 1) return pvri_transport_fail(t, PVR_EINVAL, "job size not set (PVR_SIZE or cfg.size)");
    if (n > ZMQTX_MAX_RANKS)
        return pvri_transport_fail(t, PVR_EINVAL, "job size %d exceeds %d ranks", n, ZMQTX_MAX_RANKS);
    if (me < 0 || me >= n)
        return pvri_transport_fail(t, PVR_EINVAL, "rank %d out of range 0..%d (PVR_RANK or cfg.rank)", me, n - 1);
    if (pvri_zmq_parse_token(cfg->token, z->token) != 0)
        return pvri_transport_fail(t, PVR_EINVAL, "job token must be 32 hexadecimal characters (PVR_TOKEN)");
    if ((s = zmqtx_sec_config(t, cfg))) return s;
    /* cfg->zmq_queue_mb: the field, else PVR_ZMQ_QUEUE_MB, checked by
     * pvr_transport_config_env; 0: the default */
    z->queue_max = (size_t)(cfg->zmq_queue_mb > 0 ? cfg->zmq_queue_mb : 1024) << 20;
    z->job = pvri_zmq_job_hash(cfg->job);
    z->nranks = n;
    t->rank = me;
    t->size = n;

    z->eps = calloc((size_t)n, sizeof *z->eps);
    z->dealers = calloc((size_t)n, sizeof *z->dealers);
    z->send_seq = calloc((size_t)n, sizeof *z->send_seq);
    z->recv_seq = calloc((size_t)n, sizeof *z->recv_seq);
    z->queue = calloc((size_t)n, sizeof *z->queue);
    z->conn = calloc((size_t)n, sizeof *z->conn);
    z->acked = calloc((size_t)n, 1);
    z->fdone = calloc((size_t)n, sizeof *z->fdone);
    z->fready = calloc((size_t)n, sizeof *z->fready);
    z->barin = calloc((size_t)n, sizeof *z->barin);
    z->mons = calloc((size_t)n, sizeof *z->mons);
    z->lost_at = calloc((size_t)n, sizeof *z->lost_at);
    z->items = calloc((size_t)n + 2, sizeof *z->items);
    z->partial = calloc((size_t)n, sizeof *z->partial);
    z->hs_event = calloc((size_t)n, sizeof *z->hs_event);
    z->hs_value = calloc((size_t)n, sizeof *z->hs_value);
    if (!z->mons || !z->lost_at || !z->items || !z->eps || !z->dealers || !z->send_seq || !z->recv_seq ||
        !z->queue || !z->conn || !z->acked || !z->fdone || !z->fready || !z->barin || !z->partial ||
        !z->hs_event || !z->hs_value)
        return pvri_transport_fail(t, PVR_ENOMEM, "open: out of memory for %d ranks", n);

    if (!cfg->endpoints || !*cfg->endpoints) hosts = cfg->hosts_file; /* or PVR_HOSTS_FILE */
    if (cfg->endpoints && *cfg->endpoints) {
        if ((s = zmqtx_parse_list(t, cfg->endpoints, n, z->eps))) return s;
    } else if (hosts && *hosts) {
        if ((s = zmqtx_parse_hosts_file(t, hosts, n, z->eps))) return s;
    } else if (n == 1) {
        return PVR_OK; /* a job of one needs no sockets */
    } else {
        return pvri_transport_fail(t, PVR_EINVAL,
                                   "no endpoints for a %d-rank job: set PVR_ENDPOINTS or PVR_HOSTS_FILE", n);
    }
    for (int r = 0; r < n; r++) ipv6 |= z->eps[r].ipv6;
    zmqtx_node_of(t, z->eps, n, me);

    if (!(z->ctx = zmq_ctx_new())) return zmqtx_zfail(t, "zmq_ctx_new");
    /* the ZAP handler must be bound before any handshake */
    if (z->sec != ZMQTX_SEC_NULL && (s = zmqtx_zap_start(t))) return s;
    if (!(z->router = zmq_socket(z->ctx, ZMQ_ROUTER))) return zmqtx_zfail(t, "socket");
    {
        /* No frame longer than a piece is taken in, before or after the
         * handshake: libzmq allocates a frame's announced size before
         * reading it. */
        int64_t mx = ZMQTX_ROUTER_MAXMSG;
        if (zmq_setsockopt(z->router, ZMQ_MAXMSGSIZE, &mx, sizeof mx) != 0)
            return zmqtx_zfail(t, "ZMQ_MAXMSGSIZE");
    }
    if (zmq_socket_monitor(z->router, ZMQTX_ROUTER_MON, ZMQTX_HS_FAILED) != 0)
        return zmqtx_zfail(t, "zmq_socket_monitor");
    if (!(z->rmon = zmq_socket(z->ctx, ZMQ_PAIR))) return zmqtx_zfail(t, "socket");
    if ((s = zmqtx_setopt(t, z->rmon, ZMQ_LINGER, 0, "ZMQ_LINGER"))) return s;
    if (zmq_connect(z->rmon, ZMQTX_ROUTER_MON) != 0) return zmqtx_zfail(t, "monitor connect");
    if ((s = zmqtx_setopt(t, z->router, ZMQ_RCVHWM, ZMQTX_RCVHWM, "ZMQ_RCVHWM")) ||
        (s = zmqtx_setopt(t, z->router, ZMQ_LINGER, 0, "ZMQ_LINGER")) ||
        (s = zmqtx_setopt(t, z->router, ZMQ_IPV6, ipv6, "ZMQ_IPV6")) || (s = zmqtx_secure(t, z->router, 1)))
        return s;
    if ((s = zmqtx_bind(t, &z->eps[me]))) return s;
    if (zmqtx_ipc_on(cfg) && zmqtx_loopback(&z->eps[me])) {
        char ipc[96];
        zmqtx_ipc_url(z->job, &z->eps[me], ipc, sizeof ipc);
        if (zmq_bind(z->router, ipc) != 0) {
            int e = zmq_errno();
            return pvri_transport_fail(t, PVR_ETRANSPORT, "rank %d: cannot bind %s: %s (PVR_ZMQ_IPC=0: TCP only)",
                                       t->rank, ipc, zmq_strerror(e));
        }
        snprintf(z->ipc_path, sizeof z->ipc_path, "%s", ipc + strlen("ipc://"));
    }
    for (int r = 0; r < n; r++) {
        unsigned char id[9];
        if (r == me) continue;
        if (!(z->dealers[r] = zmq_socket(z->ctx, ZMQ_DEALER))) return zmqtx_zfail(t, "socket");
        id[0] = 'P';
        zmqtx_put32(id + 1, (uint32_t)me);
        zmqtx_put32(id + 5, (uint32_t)z->job);
        if (zmq_setsockopt(z->dealers[r], ZMQ_ROUTING_ID, id, sizeof id) != 0)
            return zmqtx_zfail(t, "ZMQ_ROUTING_ID");
        {
            int64_t mx = ZMQTX_DEALER_MAXMSG;
            if (zmq_setsockopt(z->dealers[r], ZMQ_MAXMSGSIZE, &mx, sizeof mx) != 0)
                return zmqtx_zfail(t, "ZMQ_MAXMSGSIZE");
        }
        if ((s = zmqtx_setopt(t, z->dealers[r], ZMQ_SNDHWM, 0, "ZMQ_SNDHWM")) ||
            (s = zmqtx_setopt(t, z->dealers[r], ZMQ_RCVHWM, 1, "ZMQ_RCVHWM")) ||
            (s = zmqtx_setopt(t, z->dealers[r], ZMQ_LINGER, 0, "ZMQ_LINGER")) ||
            (s = zmqtx_setopt(t, z->dealers[r], ZMQ_RECONNECT_IVL, 50, "ZMQ_RECONNECT_IVL")) ||
            (s = zmqtx_setopt(t, z->dealers[r], ZMQ_RECONNECT_IVL_MAX, 500, "ZMQ_RECONNECT_IVL_MAX")) ||
            (s = zmqtx_setopt(t, z->dealers[r], ZMQ_IPV6, ipv6, "ZMQ_IPV6")) ||
            (s = zmqtx_secure(t, z->dealers[r], 0)))
            return s;
        {
            char mon[64];
            snprintf(mon, sizeof mon, "inproc://pvr-zmq-monitor-%d", r);
            if (zmq_socket_monitor(z->dealers[r], mon,
                                   ZMQ_EVENT_CONNECTED | ZMQ_EVENT_DISCONNECTED | ZMQTX_HS_FAILED) != 0)
                return zmqtx_zfail(t, "zmq_socket_monitor");
            if (!(z->mons[r] = zmq_socket(z->ctx, ZMQ_PAIR))) return zmqtx_zfail(t, "socket");
            if ((s = zmqtx_setopt(t, z->mons[r], ZMQ_LINGER, 0, "ZMQ_LINGER"))) return s;
            if (zmq_connect(z->mons[r], mon) != 0) return zmqtx_zfail(t, "monitor connect");
        }
        {
            char ipc[96];
            const char *url = z->eps[r].connect_url;
            if (zmqtx_ipc_on(cfg) && zmqtx_loopback(&z->eps[me]) && zmqtx_loopback(&z->eps[r])) {
                zmqtx_ipc_url(z->job, &z->eps[r], ipc, sizeof ipc);
                url = ipc;
            }
            if (zmq_connect(z->dealers[r], url) != 0) {
                int e = zmq_errno();
                return pvri_transport_fail(t, PVR_ETRANSPORT, "cannot connect to rank %d at %s: %s", r, url,
                                           zmq_strerror(e));
            }
        }
        if ((s = zmqtx_send_frame(t, r, PVRI_ZMQ_K_HELLO, 0, 0, 0, NULL, 0))) return s;
    }

    z->items[0].socket = z->router;
    z->items[0].events = ZMQ_POLLIN;
    z->items[1].socket = z->rmon;
    z->items[1].events = ZMQ_POLLIN;
    z->nitems = 2;
    for (int r = 0; r < n; r++)
        if (z->mons[r]) {
            z->items[z->nitems].socket = z->mons[r];
            z->items[z->nitems].events = ZMQ_POLLIN;
            z->nitems++;
        }

    /* Wait until every peer has heard my HELLO (it ACKs from its own open
     * or any later call). */
    deadline = pvri_now_ms() + t->timeout_ms;
    for (;;) {
        int missing = -1, nmissing = 0, left;
        for (int r = 0; r < n; r++)
            if (r != me && !z->acked[r]) {
                if (missing < 0) missing = r;
                nmissing++;
            }
        if (missing < 0) break;
        for (int r = 0; r < n; r++) /* a peer that refused me, or speaks another mechanism */
            if (r != me && !z->acked[r] && (s = zmqtx_check_handshake(t, r, "open"))) return s;
        if (!(left = zmqtx_left(deadline))) {
            /* the handshake's refusals say most; then the frames dropped */
            if (z->refused)
                return pvri_transport_fail(t, PVR_ETIMEDOUT,
                                           "open: rank %d (%s) did not answer within %d ms (%d peer(s) missing); "
                                           "%llu connection(s) refused in the security handshake: %.300s",
                                           missing, z->eps[missing].connect_url, t->timeout_ms, nmissing,
                                           (unsigned long long)z->refused, z->best_refused);
            if (z->dropped)
                return pvri_transport_fail(t, PVR_ETIMEDOUT,
                                           "open: rank %d (%s) did not answer within %d ms (%d peer(s) missing; "
                                           "same job and token?); %llu frame(s) dropped, last: %.200s",
                                           missing, z->eps[missing].connect_url, t->timeout_ms, nmissing,
                                           (unsigned long long)z->dropped, z->last_drop);
            return pvri_transport_fail(t, PVR_ETIMEDOUT,
                                       "open: rank %d (%s) did not answer within %d ms (%d peer(s) missing; "
                                       "started, same job, token and PVR_ZMQ_CURVE?)",
                                       missing, z->eps[missing].connect_url, t->timeout_ms, nmissing);
        }
        if ((s = pvri_zmq_progress(t, left))) return s;
    }
    t->errmsg[0] = 0;
    return PVR_OK;
}

static pvr_status zmqtx_send(pvr_transport *t, int dst, int tag, const void *buf, size_t len)
{
    zmqtx *z = zmqtx_st(t);
    if (dst == t->rank) { /* one piece of any length: it never crosses the wire */
        zmqtx_node *n = zmqtx_node_new(PVRI_ZMQ_K_DATA, tag, len, 1);
        if (!n) return pvri_transport_fail(t, PVR_ENOMEM, "send to self: out of memory");
        zmq_msg_close(&n->one);
        if (zmq_msg_init_size(&n->one, len) != 0) {
            zmq_msg_init(&n->one);
            zmqtx_node_free(n);
            return pvri_transport_fail(t, PVR_ENOMEM, "send to self: no memory for %zu bytes", len);
        }
        if (len) memcpy(zmq_msg_data(&n->one), buf, len);
        n->npiece = 1;
        n->got = len;
        zmqtx_queue_push(&z->queue[dst], n);
        return PVR_OK;
    }
    return zmqtx_send_pieces(t, dst, PVRI_ZMQ_K_DATA, (uint32_t)tag, 0, 0, buf, len);
}

static pvr_status zmqtx_recv(pvr_transport *t, int src, int tag, void *buf, size_t cap, size_t *len)
{
    zmqtx *z = zmqtx_st(t);
    double deadline = pvri_now_ms() + t->timeout_ms;
    pvr_status s;
    for (;;) {
        zmqtx_node *n = zmqtx_queue_take(&z->queue[src], PVRI_ZMQ_K_DATA, tag);
        int left;
        if (n) {
            size_t sz = n->len;
            *len = sz;
            if (sz > cap) {
                zmqtx_node_free(n);
                return pvri_transport_fail(t, PVR_EPROTO,
                                           "recv from rank %d tag %d: message of %zu bytes is longer than the "
                                           "%zu-byte buffer",
                                           src, tag, sz, cap);
            }
            zmqtx_node_copy(n, buf);
            zmqtx_node_free(n);
            return PVR_OK;
        }
        if (!(left = zmqtx_left(deadline)))
            return pvri_transport_fail(t, PVR_ETIMEDOUT, "recv from rank %d tag %d: nothing within %d ms", src,
                                       tag, t->timeout_ms);
        if ((s = zmqtx_check_peer(t, src, "recv"))) return s;
        if ((s = pvri_zmq_progress(t, left < 100 ? left : 100))) return s;
    }
}

static pvr_status zmqtx_sendrecv(pvr_transport *t, int dst, int stag, const void *sbuf, size_t slen, int src,
                                 int rtag, void *rbuf, size_t rcap, size_t *rlen)
{
    /* Sends never block (unbounded queues), so send-then-receive cannot
     * deadlock when both sides do it. */
    pvr_status s = zmqtx_send(t, dst, stag, sbuf, slen);
    if (s) return s;
    return zmqtx_recv(t, src, rtag, rbuf, rcap, rlen);
}

/* Waits until counter array c[r] >= target for every r != me (or, with
 * only >= 0, for that rank only). */
static pvr_status zmqtx_wait_counts(pvr_transport *t, const uint64_t *c, uint64_t target, int only,
                                    const char *what)
{
    zmqtx *z = zmqtx_st(t);
    double deadline = pvri_now_ms() + t->timeout_ms;
    pvr_status s;
    for (;;) {
        int missing = -1, left;
        for (int r = 0; r < z->nranks && missing < 0; r++)
            if (r != t->rank && (only < 0 || r == only) && c[r] < target) missing = r;
        if (missing < 0) return PVR_OK;
        if (!(left = zmqtx_left(deadline)))
            return pvri_transport_fail(t, PVR_ETIMEDOUT, "%s: waited %d ms for rank %d", what, t->timeout_ms,
                                       missing);
        if ((s = zmqtx_check_peer(t, missing, what))) return s;
        if ((s = pvri_zmq_progress(t, left < 100 ? left : 100))) return s;
    }
}

static pvr_status zmqtx_barrier(pvr_transport *t)
{
    zmqtx *z = zmqtx_st(t);
    uint64_t e = ++z->bar_epoch;
    pvr_status s;
    double deadline;
    if (z->nranks == 1) return PVR_OK;
    if (t->rank == 0) {
        if ((s = zmqtx_wait_counts(t, z->barin, e, -1, "barrier"))) return s;
        for (int r = 1; r < z->nranks; r++)
            if ((s = zmqtx_send_frame(t, r, PVRI_ZMQ_K_BAROUT, 0, 0, e, NULL, 0))) return s;
        return PVR_OK;
    }
    if ((s = zmqtx_send_frame(t, 0, PVRI_ZMQ_K_BARIN, 0, 0, e, NULL, 0))) return s;
    deadline = pvri_now_ms() + t->timeout_ms;
    while (z->barout < e) {
        int left = zmqtx_left(deadline);
        if (!left)
            return pvri_transport_fail(t, PVR_ETIMEDOUT, "barrier: waited %d ms for the release from rank 0",
                                       t->timeout_ms);
        if ((s = zmqtx_check_peer(t, 0, "barrier"))) return s;
        if ((s = pvri_zmq_progress(t, left < 100 ? left : 100))) return s;
    }
    return PVR_OK;
}

static pvr_status zmqtx_fence(pvr_transport *t)
{
    zmqtx *z = zmqtx_st(t);
    uint64_t e = ++z->fence_epoch;
    pvr_status s;
    for (int r = 0; r < z->nranks; r++)
        if (r != t->rank && (s = zmqtx_send_frame(t, r, PVRI_ZMQ_K_FDONE, 0, 0, e, NULL, 0))) return s;
    if ((s = zmqtx_wait_counts(t, z->fdone, e, -1, "fence (puts to me)"))) return s;
    for (int r = 0; r < z->nranks; r++)
        if (r != t->rank && (s = zmqtx_send_frame(t, r, PVRI_ZMQ_K_FREADY, 0, 0, e, NULL, 0))) return s;
    return zmqtx_wait_counts(t, z->fready, e, -1, "fence (peers applying puts)");
}

static pvr_status zmqtx_expose(pvr_transport *t, size_t len, void **base)
{
    zmqtx *z = zmqtx_st(t);
    size_t n = len ? len : 1;
    pvr_status s;
    if (z->win) return pvri_transport_fail(t, PVR_ESTATE, "expose: a window is already exposed");
    if (!(z->win = calloc(1, n)))
        return pvri_transport_fail(t, PVR_ENOMEM, "expose: no memory for a %zu-byte window", len);
    z->win_len = n;
    if ((s = zmqtx_barrier(t))) return s;
    *base = z->win;
    return PVR_OK;
}

static pvr_status zmqtx_unexpose(pvr_transport *t)
{
    zmqtx *z = zmqtx_st(t);
    pvr_status s = zmqtx_fence(t);
    free(z->win);
    z->win = NULL;
    z->win_len = 0;
    return s;
}

static pvr_status zmqtx_put(pvr_transport *t, int dst, size_t off, const void *buf, size_t len)
{
    zmqtx *z = zmqtx_st(t);
    if (off > z->win_len || len > z->win_len - off)
        return pvri_transport_fail(t, PVR_ERANGE, "put: [%zu, +%zu) outside the %zu-byte window", off, len,
                                   z->win_len);
    if (dst == t->rank) {
        if (len) memmove(z->win + off, buf, len);
        return PVR_OK;
    }
    return zmqtx_send_pieces(t, dst, PVRI_ZMQ_K_PUT, 0, off, 0, buf, len);
}

static pvr_status zmqtx_get(pvr_transport *t, int src, size_t off, void *buf, size_t len)
{
    zmqtx *z = zmqtx_st(t);
    unsigned char want[8];
    double deadline;
    pvr_status s;
    if (off > z->win_len || len > z->win_len - off)
        return pvri_transport_fail(t, PVR_ERANGE, "get: [%zu, +%zu) outside the %zu-byte window", off, len,
                                   z->win_len);
    if (src == t->rank) {
        if (len) memmove(buf, z->win + off, len);
        return PVR_OK;
    }
    z->get_src = src;
    z->get_id = ++z->get_next;
    z->get_buf = buf;
    z->get_off = off;
    z->get_len = len;
    z->get_got = 0;
    z->get_state = 1;
    zmqtx_put64(want, len);
    if ((s = zmqtx_send_frame(t, src, PVRI_ZMQ_K_GETREQ, 0, off, z->get_id, want, sizeof want))) {
        z->get_state = 0;
        return s;
    }
    deadline = pvri_now_ms() + t->timeout_ms;
    while (z->get_state == 1) {
        int left = zmqtx_left(deadline);
        if (!left) s = pvri_transport_fail(t, PVR_ETIMEDOUT, "get from rank %d: no reply within %d ms", src,
                                           t->timeout_ms);
        else if (!(s = zmqtx_check_peer(t, src, "get")))
            s = pvri_zmq_progress(t, left < 100 ? left : 100);
        if (s) {
            z->get_state = 0;
            return s;
        }
    }
    s = z->get_state == 2 ? PVR_OK
                          : pvri_transport_fail(t, PVR_EPROTO, "get from rank %d: [%zu, +%zu) refused (outside its "
                                                "window or no window)", src, off, len);
    z->get_state = 0;
    return s;
}

static pvr_status zmqtx_notify(pvr_transport *t, int dst, int tag)
{
    zmqtx *z = zmqtx_st(t);
    if (dst == t->rank) {
        zmqtx_node *n = zmqtx_node_new(PVRI_ZMQ_K_NOTIFY, tag, 0, 1);
        if (!n) return pvri_transport_fail(t, PVR_ENOMEM, "notify: out of memory");
        n->npiece = 1;
        zmqtx_queue_push(&z->queue[dst], n);
        return PVR_OK;
    }
    return zmqtx_send_frame(t, dst, PVRI_ZMQ_K_NOTIFY, (uint32_t)tag, 0, 0, NULL, 0);
}

static pvr_status zmqtx_wait(pvr_transport *t, int src, int tag)
{
    zmqtx *z = zmqtx_st(t);
    double deadline = pvri_now_ms() + t->timeout_ms;
    pvr_status s;
    for (;;) {
        zmqtx_node *n = zmqtx_queue_take(&z->queue[src], PVRI_ZMQ_K_NOTIFY, tag);
        int left;
        if (n) {
            zmqtx_node_free(n);
            return PVR_OK;
        }
        if (!(left = zmqtx_left(deadline)))
            return pvri_transport_fail(t, PVR_ETIMEDOUT, "wait for notify from rank %d tag %d: nothing within %d ms",
                                       src, tag, t->timeout_ms);
        if ((s = zmqtx_check_peer(t, src, "wait"))) return s;
        if ((s = pvri_zmq_progress(t, left < 100 ? left : 100))) return s;
    }
}

const pvr_transport_ops pvri_zmq_ops = {
    .version = PVR_TRANSPORT_OPS_V2,
    .name = "zmq",
    .caps = PVR_CAP_TWO_SIDED | PVR_CAP_ONE_SIDED | PVR_CAP_NOTIFY | PVR_CAP_EMULATED | PVR_CAP_MULTI_HOST,
    .state_size = sizeof(zmqtx),
    .open = zmqtx_open,
    .close = zmqtx_close,
    .send = zmqtx_send,
    .recv = zmqtx_recv,
    .sendrecv = zmqtx_sendrecv,
    .barrier = zmqtx_barrier,
    .expose = zmqtx_expose,
    .unexpose = zmqtx_unexpose,
    .put = zmqtx_put,
    .get = zmqtx_get,
    .fence = zmqtx_fence,
    .notify = zmqtx_notify,
    .wait = zmqtx_wait,
};
