/*
 * pvr/loop.h - the "loop" transport: the ranks of a job are threads of one
 * process (as nng's inproc and SQLite's test VFS do for their layers).
 *
 * Always built in (it needs no library). A job object holds what the ranks
 * share: one message queue per rank, the barrier, the one-sided windows.
 * How p ranks are opened in one process:
 *
 *     pvr_loop_job *job;
 *     pvr_loop_job_create(p, 0, &job);
 *     ... in thread r (r = 0 .. p-1):
 *         pvr_transport_config cfg;
 *         pvr_transport_config_default(&cfg);
 *         cfg.rank = r;
 *         cfg.size = p;          (or 0: the job's size)
 *         cfg.loop_job = job;
 *         pvr_transport_open("loop", &cfg, &t, &err);
 *         ... pvr_composite(...), pvr_gather_image(...) ...
 *         pvr_transport_close(t);
 *     pvr_loop_job_release(job); (any time after the opens were started:
 *                                 the job lives until its last rank closes)
 *
 * Without a job, size 1 (rank -1 or 0) opens a private one-rank job, so
 * pvr_transport_open("loop", NULL, ...) works in a single process.
 *
 * Semantics are those of transport.h, as the other backends give them:
 *   - send/recv/sendrecv matched per (source, tag) in order; a send copies
 *     the message into the destination's queue and never blocks (buffering
 *     is unbounded: it is a test and threading transport); recv reports the
 *     real length, PVR_EPROTO when it exceeds cap (nothing written, the
 *     message stays queued; the handle is failed anyway);
 *   - every wait (recv, barrier, fence, expose, unexpose, wait) ends with
 *     PVR_ETIMEDOUT after the handle's timeout, or with PVR_EPEERLOST as
 *     soon as the rank waited for has closed its transport (messages it
 *     sent before closing are still delivered); a send to a closed rank is
 *     PVR_EPEERLOST; a receive from ourselves with nothing queued is
 *     PVR_ETIMEDOUT at once (nobody else can send it);
 *   - a barrier that fails withdraws this rank's arrival, so the other
 *     ranks cannot complete it without this rank;
 *   - one-sided: expose is collective (lengths must agree: PVR_EINVAL on
 *     every rank otherwise), windows are zeroed heap memory owned by the
 *     job; put/get are memcpy; fence is a barrier; notify/wait are
 *     zero-length messages of their own kind. Ordering comes from the job's
 *     mutex, which every message and barrier goes through.
 *   - PVR_CAP_LOADSTORE: peers' windows are in this address space, so the
 *     compositors read pixels in place as on shm. A closed rank's window
 *     stays allocated until the job ends, so a peer still reading it never
 *     reads freed memory (as a shm mapping outlives its peer).
 *     PVR_LOOP_NO_LOADSTORE drops the cap for the whole job: windows stay,
 *     only put/get reach them, and compositors take the copy path.
 *
 * A rank can be opened once per job; opening it again (even after close)
 * is PVR_ESTATE. At most PVR_LOOP_MAX_RANKS ranks.
 *
 * Thread safety: every handle is used by one thread at a time, as for any
 * transport; handles of one job may be used from different threads at once
 * (that is what it is for). The job functions are thread-safe.
 */
#ifndef PVR_LOOP_H
#define PVR_LOOP_H

#include "status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PVR_LOOP_MAX_RANKS 1024

/* pvr_loop_job_create flags */
#define PVR_LOOP_NO_LOADSTORE 1u /* no PVR_CAP_LOADSTORE: the copy path */

typedef struct pvr_loop_job pvr_loop_job;

/* A job of `size` ranks (1 .. PVR_LOOP_MAX_RANKS). PVR_EINVAL for a bad
 * size or unknown flags, PVR_ENOMEM. */
pvr_status pvr_loop_job_create(int size, unsigned flags, pvr_loop_job **out);
/* Drops the creator's reference; the job is freed when this and every
 * rank's transport are gone. NULL is harmless. */
void pvr_loop_job_release(pvr_loop_job *job);
/* Jobs of this process not yet freed (every one is freed once released and
 * all its ranks closed): tests check nothing is left behind, as they check
 * /dev/shm for shm. */
int pvr_loop_jobs_live(void);

#ifdef __cplusplus
}
#endif
#endif
