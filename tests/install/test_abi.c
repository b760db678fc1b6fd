/*
 * test_abi.c - libpvr.so exports the public API and nothing else.
 *
 * The truth is taken from outside the shared library: the public names are
 * the global pvr_* symbols that the static libpvr.a defines (nm), which
 * are the same objects the .so is linked from. Checks: dlopen of the
 * build's libpvr.so finds public functions (pvr_transport_open,
 * pvr_ctx_frame) and no internal one (pvri_transport_fail, pvri_now_ms,
 * pvri_shm_ops); every dynamic symbol the .so defines is a pvr_* name;
 * every global pvr_* symbol of libpvr.a is among them (nothing public was
 * hidden by the version script).
 */
#define _GNU_SOURCE
#include <criterion/criterion.h>
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "support/launch.h"

#define STEP_MS 60000

static void *abi_open(void)
{
    char so[512];
    void *h;
    pvrt_build_path(so, sizeof so, "lib/libpvr.so.0");
    h = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    cr_assert_not_null(h, "dlopen %s: %s", so, dlerror());
    return h;
}

/* The symbol names nm prints (one per line, column 3) for cmd. */
static char *abi_nm(const char *cmd)
{
    char *argv[] = {"sh", "-c", (char *)cmd, NULL};
    pvrt_result r;
    cr_assert_eq(pvrt_run(argv, NULL, STEP_MS, &r), 0);
    cr_assert(!r.timed_out && r.exit_code == 0, "%s: exit %d\n%s", cmd, r.exit_code, r.out);
    return r.out; /* the caller frees it */
}

/* 1 when name is a whole line of list. */
static int abi_has_line(const char *list, const char *name)
{
    size_t n = strlen(name);
    const char *p = list;
    while ((p = strstr(p, name)) != NULL) {
        if ((p == list || p[-1] == '\n') && (p[n] == '\n' || p[n] == 0)) return 1;
        p += n;
    }
    return 0;
}

TestSuite(abi, .timeout = 120);

Test(abi, dlsym_finds_public_and_not_internal)
{
    static const char *pub[] = {"pvr_transport_open", "pvr_ctx_frame", "pvr_strerror", "pvr_camera_orbit_up", NULL};
    static const char *priv[] = {"pvri_transport_fail", "pvri_now_ms", "pvri_shm_ops", "pvri_loop_ops",
                                 "pvri_head_data", NULL};
    void *h = abi_open();
    for (int i = 0; pub[i]; i++) cr_expect_not_null(dlsym(h, pub[i]), "public %s is not exported", pub[i]);
    for (int i = 0; priv[i]; i++) cr_expect_null(dlsym(h, priv[i]), "internal %s is exported", priv[i]);
    /* and a public one works through the handle */
    {
        const char *(*strerror_fn)(int) = NULL;
        *(void **)&strerror_fn = dlsym(h, "pvr_strerror");
        cr_assert_not_null(strerror_fn);
        cr_expect(strerror_fn(0) && *strerror_fn(0), "pvr_strerror(0) gave no text");
    }
    dlclose(h);
}

Test(abi, exports_exactly_the_public_names)
{
    char cmd[1024], so[512], a[512];
    char *dyn, *stat, *line, *save = NULL;
    int nstat = 0;
    pvrt_build_path(so, sizeof so, "lib/libpvr.so.0");
    pvrt_build_path(a, sizeof a, "lib/libpvr.a");
    snprintf(cmd, sizeof cmd, "nm -D --defined-only '%s' | awk 'NF == 3 { print $3 }'", so);
    dyn = abi_nm(cmd);
    /* global (upper-case type) defined symbols of the archive */
    snprintf(cmd, sizeof cmd, "nm --defined-only '%s' 2>/dev/null | awk 'NF == 3 && $2 ~ /^[A-Z]$/ { print $3 }'", a);
    stat = abi_nm(cmd);

    cr_assert(strlen(dyn) > 0, "no dynamic symbols in %s", so);
    for (line = strtok_r(dyn, "\n", &save); line; line = strtok_r(NULL, "\n", &save))
        cr_expect(strncmp(line, "pvr_", 4) == 0, "libpvr.so exports '%s', not a pvr_* name", line);
    free(dyn);

    dyn = abi_nm((snprintf(cmd, sizeof cmd, "nm -D --defined-only '%s' | awk 'NF == 3 { print $3 }'", so), cmd));
    save = NULL;
    for (line = strtok_r(stat, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
        if (strncmp(line, "pvr_", 4) != 0) continue;
        nstat++;
        cr_expect(abi_has_line(dyn, line), "public %s (in libpvr.a) is missing from libpvr.so", line);
    }
    cr_expect(nstat > 100, "only %d pvr_* symbols in libpvr.a", nstat);
    free(dyn);
    free(stat);
}
