/*
 * zmq_internal.h - wire format and test hooks of the zmq backend.
 *
 * Not a public header: included by transports/zmq/zmq.c and by the zmq
 * tests (tests/zmq/), which forge frames with the same encoder to check
 * that the receiver drops them.
 *
 * Wire format. Every frame is one ZeroMQ multi-part message of exactly
 * two parts, sent on a DEALER socket to the peer's bound ROUTER (which
 * prepends the connection's routing id):
 *   part 1: an 80-byte header, little-endian, laid out as below;
 *   part 2: the payload, exactly `len` bytes (may be empty), at most
 *           PVRI_ZMQ_FRAG bytes.
 * A longer payload travels as several frames (pieces) of PVRI_ZMQ_FRAG
 * bytes, the last one shorter, sent back to back:
 *   DATA    off = offset of the piece in the message, aux = message length;
 *           the receiver reassembles them in order;
 *   PUT     each piece is a put of its own at window offset off;
 *   GETREP  each piece carries the window offset it was read from.
 * So no ZeroMQ frame is longer than PVRI_ZMQ_FRAG (the ROUTER's
 * ZMQ_MAXMSGSIZE), whatever the message length.
 *
 *   off size field
 *    0   4   magic    PVRI_ZMQ_MAGIC ("PVRZ")
 *    4   2   version  PVRI_ZMQ_VERSION
 *    6   2   kind     PVRI_ZMQ_K_*
 *    8   8   job      FNV-1a 64 of the job id string (PVR_JOB)
 *   16  16   token    the 128-bit job token (PVR_TOKEN, 32 hex chars), else 0
 *   32   4   src      sending rank
 *   36   4   dst      receiving rank
 *   40   4   tag      user tag (DATA, NOTIFY), status (GETREP)
 *   44   4   flags    0
 *   48   8   seq      per (src, dst) pair, 1, 2, 3, ... (every frame, pieces too)
 *   56   8   len      payload length of this frame in bytes
 *   64   8   off      window offset (PUT, GETREQ, GETREP), piece offset (DATA)
 *   72   8   aux      GETREQ/GETREP request id, epochs, message length (DATA)
 *
 * Version 2 (pieces, handshake authentication) replaced version 1 (one
 * frame per message of any length, no authentication).
 *
 * Thread safety: the helpers here are pure; the hooks take a handle and
 * follow the handle's one-thread rule.
 */
#ifndef PVRI_ZMQ_INTERNAL_H
#define PVRI_ZMQ_INTERNAL_H

#include <stddef.h>
#include <stdint.h>
#include "pvr/transport_plugin.h"

#define PVRI_ZMQ_MAGIC 0x5A525650u /* "PVRZ" read little-endian */
#define PVRI_ZMQ_VERSION 2u
#define PVRI_ZMQ_HDR_SIZE 80u
/* Largest payload of one frame; with a little room for CURVE, also the
 * ROUTER's ZMQ_MAXMSGSIZE, so the most a connection can make libzmq
 * allocate for one frame, before or after the security handshake. (The
 * fuzz harness, which compiles zmq.c into itself, makes it small so that
 * its short inputs reach the reassembly of pieces; every rank of a job
 * must use the same value.) */
#ifndef PVRI_ZMQ_FRAG
#define PVRI_ZMQ_FRAG (256u * 1024u)
#endif

enum {
    PVRI_ZMQ_K_HELLO = 1,   /* open: "I am up"; answered by ACK */
    PVRI_ZMQ_K_ACK = 2,     /* open: "I heard your HELLO" */
    PVRI_ZMQ_K_DATA = 3,    /* two-sided message (tag) */
    PVRI_ZMQ_K_PUT = 4,     /* one-sided put: payload goes to window[off] */
    PVRI_ZMQ_K_GETREQ = 5,  /* one-sided get request: aux=id, off, payload = u64 length */
    PVRI_ZMQ_K_GETREP = 6,  /* get reply: aux=id, tag=0 ok / 1 refused, payload = bytes */
    PVRI_ZMQ_K_FDONE = 7,   /* fence round 1: "my puts to you are sent", aux=epoch */
    PVRI_ZMQ_K_FREADY = 8,  /* fence round 2: "all puts to me are applied", aux=epoch */
    PVRI_ZMQ_K_NOTIFY = 9,  /* notify(tag) */
    PVRI_ZMQ_K_BARIN = 10,  /* barrier: arrived (to rank 0), aux=epoch */
    PVRI_ZMQ_K_BAROUT = 11, /* barrier: release (from rank 0), aux=epoch */
    PVRI_ZMQ_K_MAX_ = 12
};

typedef struct pvri_zmq_hdr {
    uint32_t magic;
    uint16_t version, kind;
    uint64_t job;
    uint8_t token[16];
    uint32_t src, dst, tag, flags;
    uint64_t seq, len, off, aux;
} pvri_zmq_hdr;

/* Encodes h into out (PVRI_ZMQ_HDR_SIZE bytes). */
void pvri_zmq_hdr_pack(const pvri_zmq_hdr *h, unsigned char *out);
/* Decodes n bytes; 0 on success, -1 when n != PVRI_ZMQ_HDR_SIZE. No field checks. */
int pvri_zmq_hdr_unpack(const unsigned char *in, size_t n, pvri_zmq_hdr *h);
/* FNV-1a 64 of a job id string (NULL hashes like ""). */
uint64_t pvri_zmq_job_hash(const char *job);
/* Parses a 32-hex-digit token into 16 bytes; NULL or "" gives zeros.
 * 0 on success, -1 when malformed. */
int pvri_zmq_parse_token(const char *hex, uint8_t out[16]);

/* CURVE keys of a job (PVR_ZMQ_CURVE=1), raw 32-byte Curve25519 keys:
 *   server_secret = BLAKE2b-256(token[16] || "pvr-curve-server")
 *   client_secret = BLAKE2b-256(token[16] || "pvr-curve-client")
 * (libsodium crypto_generichash, unkeyed; token = the 16 bytes the 32 hex
 * characters of PVR_TOKEN decode to, so upper and lower case agree), each
 * public key = crypto_scalarmult_base(secret). Every ROUTER is a CURVE
 * server with server_secret; every DEALER a client with the client pair
 * and server_public as ZMQ_CURVE_SERVERKEY; the ZAP handler admits only
 * client_public. */
typedef struct pvri_zmq_curve_keys {
    uint8_t server_public[32], server_secret[32];
    uint8_t client_public[32], client_secret[32];
} pvri_zmq_curve_keys;

/* Derives the job's keys from its token. 0 on success, -1 when libsodium
 * cannot be initialised. */
int pvri_zmq_curve_derive(const uint8_t token[16], pvri_zmq_curve_keys *k);

/* PLAIN credentials of a job (the default whenever it has a token):
 * user name PVRI_ZMQ_PLAIN_USER, password = the 64 lower-case hex digits
 * of BLAKE2b-256(token[16] || "pvr-plain-password") (libsodium
 * crypto_generichash, unkeyed), into out[65]. 0 on success, -1 when
 * libsodium cannot be initialised. */
#define PVRI_ZMQ_PLAIN_USER "pvr"
int pvri_zmq_plain_password(const uint8_t token[16], char out[65]);

/* Test hooks. They return 0/"" for a handle of another backend.
 * dropped/last_drop: frames that reached the frame checks and failed them.
 * refused/last_refused: connections that failed the ZMTP security
 * handshake (another mechanism on one side, another token's password or
 * keys, credentials the ZAP handler refused), incoming on my ROUTER or
 * outgoing from my DEALERs, so none of their frames reached the frame
 * checks. They are
 * read from socket monitors inside the progress engine. curve: 1 when the
 * handle runs with CURVE. security: the handshake mechanism, "PLAIN"
 * (a token, no PVR_ZMQ_CURVE), "CURVE" or "NULL" (no token). */
uint64_t pvri_zmq_dropped(pvr_transport *t);
const char *pvri_zmq_last_drop(pvr_transport *t);
uint64_t pvri_zmq_refused(pvr_transport *t);
const char *pvri_zmq_last_refused(pvr_transport *t);
int pvri_zmq_curve(pvr_transport *t);
const char *pvri_zmq_security(pvr_transport *t);
/* Runs the progress engine (receives, applies puts, serves gets) for up to
 * ms milliseconds without waiting for anything in particular. */
pvr_status pvri_zmq_progress(pvr_transport *t, int ms);

#endif
