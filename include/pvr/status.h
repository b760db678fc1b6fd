/*
 * pvr/status.h - status codes shared by every pvr call.
 *
 * Every fallible pvr function returns a pvr_status; 0 (PVR_OK) is success.
 * The codes come from one X-macro list so the enum and the strings cannot
 * drift apart. pvr_strerror() returns static text and never NULL.
 *
 * Detail beyond the code (which file, which field, which peer) goes into a
 * caller-supplied pvr_err (see below) or into the handle's last-error text;
 * the library keeps no global error state and never prints, with one
 * exception: an mpi transport that initialized MPI itself and must end the
 * job with MPI_Abort after a timeout prints that one line first (the
 * process does not survive to report it; transport.h).
 *
 * Thread safety: everything here is thread-safe (no state).
 */
#ifndef PVR_STATUS_H
#define PVR_STATUS_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PVR_STATUS_LIST(X)                                                   \
    X(PVR_OK,         "success")                                             \
    X(PVR_EINVAL,     "invalid argument")                                    \
    X(PVR_ESTATE,     "call made in the wrong state or order")               \
    X(PVR_ENOTSUP,    "operation not supported")                             \
    X(PVR_ENOMEM,     "out of memory")                                       \
    X(PVR_ETIMEDOUT,  "timed out waiting for a peer")                        \
    X(PVR_EPROTO,     "protocol error: bad header or size from a peer")      \
    X(PVR_ETRANSPORT, "transport backend error")                             \
    X(PVR_EIO,        "input/output error")                                  \
    X(PVR_ENOENT,     "no such file")                                        \
    X(PVR_EFORMAT,    "malformed or unsupported file format")                \
    X(PVR_ETRUNCATED, "data shorter than its header says")                   \
    X(PVR_EOVERFLOW,  "size overflows")                                      \
    X(PVR_ERANGE,     "value out of range")                                  \
    X(PVR_EPEERLOST,  "a peer process was lost")                             \
    X(PVR_ECANCELED,  "operation canceled")

#define PVR_STATUS_ENUM_(name, text) name,
typedef enum pvr_status { PVR_STATUS_LIST(PVR_STATUS_ENUM_) PVR_STATUS_COUNT_ } pvr_status;
#undef PVR_STATUS_ENUM_

/* Static text for a status code; "unknown pvr status" out of range. Never NULL. */
const char *pvr_strerror(pvr_status s);

/* Symbolic name ("PVR_EINVAL") for a status code; "PVR_UNKNOWN" out of range. */
const char *pvr_status_name(pvr_status s);

/*
 * Optional detail for calls that have no handle (readers, parsers). Pass NULL
 * when the detail is not wanted. On failure msg holds one line naming the
 * problem ("headsq.nhdr: sizes: expected 3 values, got 2"); on success it is
 * left untouched.
 */
#define PVR_ERR_MAX 512
typedef struct pvr_err {
    char msg[PVR_ERR_MAX];
} pvr_err;

/* printf-style helper to fill a pvr_err (NULL-safe); returns s. */
pvr_status pvr_err_set(pvr_err *err, pvr_status s, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

#ifdef __cplusplus
}
#endif
#endif
