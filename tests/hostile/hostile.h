/*
 * hostile.h - helpers shared by the hostile-input suite (tests/hostile/).
 *
 * Every case runs a program of the build (pvr-render, pvr-run, ...) under a
 * time bound through pvrt_run (tests/support/launch.h: own process group,
 * killed on expiry, nothing left behind) and then asserts what a careless
 * or hostile user must get: a non-zero exit that is not a signal nor a
 * timeout, a message naming the problem, and no leftover file, process or
 * /dev/shm segment.
 *
 * Each test gets a fresh scratch folder (hst_dir) from hst_setup; the
 * TestSuite's .fini removes it.
 */
#ifndef PVR_TEST_HOSTILE_H
#define PVR_TEST_HOSTILE_H

#include <stddef.h>
#include "support/launch.h"

#define HST_RENDER PVR_BUILD_DIR "/bin/pvr-render"
#define HST_RUN PVR_BUILD_DIR "/bin/pvr-run"

/* The scratch folder of the running test (absolute, no trailing '/'). */
extern char hst_dir[256];

void hst_setup(void);
void hst_teardown(void);

/* hst_dir "/" name into buf (size cap); returns buf. */
const char *hst_path(char *buf, size_t cap, const char *name);

/* Writes n bytes to hst_dir/name (asserts on failure). */
void hst_write(const char *name, const void *data, size_t n);

/* 1 when hst_dir/name exists (any type). */
int hst_exists(const char *name);

/* Names in hst_dir other than those listed (NULL-terminated, may be NULL):
 * the count, and the first such name in first (if given). Used to prove
 * no temporary or partial file was left. */
int hst_extra_files(const char *const *allowed, char *first, size_t cap);

/* Runs argv (NULL-terminated) with extra environment env (may be NULL)
 * for at most bound_ms; asserts the program started. */
void hst_run(char *const argv[], char *const env[], int bound_ms, pvrt_result *r);

/* Runs `sh -c script` (with HST_RENDER etc. available as $RENDER, $RUN and
 * the scratch folder as $D, cwd = hst_dir). */
void hst_sh(const char *script, int bound_ms, pvrt_result *r);

/* Asserts a clean failure: not timed out, not signalled, exit 1..127, and
 * the output contains needle (case-sensitive; NULL = any message). */
void hst_expect_fail(const pvrt_result *r, const char *needle, const char *what);

/* 1 when this process may create mount namespaces (root + unshare -m); the
 * disk-full and short-/dev/shm cases need it and are skipped otherwise. */
int hst_can_unshare(void);

#endif
