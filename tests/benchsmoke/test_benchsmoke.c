/*
 * test_benchsmoke.c - `pvr-bench composite` end to end on a tiny sweep
 * (shm, p = 2, 64x64, 0% and 50% empty, 2 frames): it launches its own
 * ranks, every configuration passes its check against the one-process
 * composite, and the CSV has the header and one row per (strategy, empty,
 * mode): 0% empty runs sparse, dense and copy (shm), 50% sparse only
 * (--modes auto).
 * With --perturb (one input pixel changed after the reference was made)
 * the same run must fail loudly. Bad options of `composite` and `paper`
 * are usage errors (exit 2, the message names the option). Each run
 * has a time bound; no /dev/shm segment may remain.
 */
#include <criterion/criterion.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "pvr/pvr.h"
#include "support/launch.h"

#define RUN_BOUND_MS 50000

static const char *const bs_strategies[] = {"serial", "direct-send", "binary-swap"};

static void bs_skip_unless_shm(void)
{
    if (!pvr_transport_available("shm")) cr_skip_test("the shm backend is not built in");
}

/* Runs pvr-bench composite with the tiny sweep plus extra args. */
static void bs_run(const char *csv, const char *extra, pvrt_result *r)
{
    char bench[512], *argv[32];
    int n = 0;
    pvrt_build_path(bench, sizeof bench, "bin/pvr-bench");
    argv[n++] = bench;
    argv[n++] = "composite";
    argv[n++] = "--backends";
    argv[n++] = "shm";
    argv[n++] = "--procs";
    argv[n++] = "2";
    argv[n++] = "--sizes";
    argv[n++] = "64x64";
    argv[n++] = "--empty";
    argv[n++] = "0,50";
    argv[n++] = "--frames";
    argv[n++] = "2";
    argv[n++] = "--warmup";
    argv[n++] = "1";
    argv[n++] = "--timeout";
    argv[n++] = "40";
    argv[n++] = "--csv";
    argv[n++] = (char *)csv;
    if (!extra || strncmp(extra, "--wire", 6) != 0) { /* the three this test knows */
        argv[n++] = "--strategies";
        argv[n++] = "serial,direct-send,binary-swap";
    } else { /* formats apply to pixels on the wire: through the shm rings */
        argv[n++] = "--modes";
        argv[n++] = "copy";
    }
    if (extra) argv[n++] = (char *)extra;
    argv[n] = NULL;
    cr_assert_eq(pvrt_run(argv, NULL, RUN_BOUND_MS, r), 0, "could not start %s", bench);
    cr_assert(!r->timed_out, "pvr-bench composite timed out:\n%s", r->out);
}

/* Reads the CSV: the header line and the rows (each checked for 22 fields). */
static int bs_read_csv(const char *path, char *header, size_t hlen, char rows[][512], int maxrows)
{
    FILE *f = fopen(path, "r");
    char line[512];
    int n = 0;
    cr_assert(f, "no CSV at %s", path);
    cr_assert(fgets(header, (int)hlen, f), "empty CSV");
    header[strcspn(header, "\n")] = '\0';
    while (fgets(line, sizeof line, f)) {
        int commas = 0;
        line[strcspn(line, "\n")] = '\0';
        if (!*line) continue;
        for (const char *c = line; *c; c++) commas += *c == ',';
        cr_expect_eq(commas, 21, "row with %d fields: %s", commas + 1, line);
        if (n < maxrows) snprintf(rows[n], 512, "%s", line);
        n++;
    }
    fclose(f);
    return n;
}

static int bs_has_row(char rows[][512], int n, const char *prefix, const char *mode, const char *check)
{
    for (int i = 0; i < n; i++) {
        char *m, *c;
        if (strncmp(rows[i], prefix, strlen(prefix)) != 0) continue;
        m = strstr(rows[i], mode);
        /* the check is the last field but one (then bytes_in_place_max_rank) */
        c = strstr(rows[i], check);
        if (m && c && c > rows[i] && c[-1] == ',' && c[strlen(check)] == ',') return 1;
    }
    return 0;
}

/* No /dev/shm segment of the run's job (named in the output as "] job ID")
 * remains; other jobs may run beside a test run, so only this one counts. */
static void bs_expect_no_segments(const char *out)
{
    char prefix[160];
    cr_assert(pvrt_job_shm_prefix(out, "] job ", prefix, sizeof prefix), "no job id in the output:\n%s", out);
    cr_expect_eq(pvrt_shm_count(prefix, NULL, 0), 0, "a /dev/shm segment (%s*) was left behind", prefix);
}

static void bs_csv_path(char *buf, size_t len, const char *tag)
{
    snprintf(buf, len, "/tmp/pvr-benchsmoke-%ld-%s.csv", (long)getpid(), tag);
}

Test(benchsmoke, tiny_sweep_passes_and_writes_csv, .timeout = 60)
{
    char csv[256], header[1024], rows[32][512];
    pvrt_result r;
    int n, i;
    bs_skip_unless_shm();
    bs_csv_path(csv, sizeof csv, "ok");
    bs_run(csv, NULL, &r);
    cr_expect_eq(r.exit_code, 0, "exit %d:\n%s", r.exit_code, r.out);
    cr_expect(strstr(r.out, "FAIL") == NULL, "a check failed:\n%s", r.out);
    cr_expect(strstr(r.out, "strategy") && strstr(r.out, "bound_ms"), "no table on stdout:\n%s", r.out);
    n = bs_read_csv(csv, header, sizeof header, rows, 32);
    cr_expect(strncmp(header, "strategy,backend,p,width,height,empty_pct,mode,frames,composite_ms,", 66) == 0,
              "header: %s", header);
    cr_expect(strstr(header, "bytes_sent_max_rank") && strstr(header, "bound_ms") && strstr(header, ",check"),
              "header: %s", header);
    cr_expect(strstr(header, ",bytes_in_place_max_rank"), "header: %s", header);
    /* 3 strategies x (0%: sparse + dense + copy, 50%: sparse) */
    cr_expect_eq(n, 12, "%d rows in %s:\n%s", n, csv, r.out);
    for (i = 0; i < 3; i++) {
        char pre[128];
        snprintf(pre, sizeof pre, "%s,shm,2,64,64,0,", bs_strategies[i]);
        cr_expect(bs_has_row(rows, n, pre, ",sparse,", "pass"), "no passing %s sparse row", pre);
        cr_expect(bs_has_row(rows, n, pre, ",dense,", "pass"), "no passing %s dense row", pre);
        cr_expect(bs_has_row(rows, n, pre, ",copy,", "pass"), "no passing %s copy row", pre);
        snprintf(pre, sizeof pre, "%s,shm,2,64,64,50,", bs_strategies[i]);
        cr_expect(bs_has_row(rows, n, pre, ",sparse,", "pass"), "no passing %s sparse row", pre);
    }
    /* the numbers are numbers: frames 2, times > 0, bytes: at least one
     * 64x32 half image went each way for a 0%-empty binary-swap, through
     * the transport in copy mode, read in place (shm) in the others */
    for (i = 0; i < n && i < 32; i++) {
        char s[24], b[8], m[8];
        int p, w, h, e, fr;
        double ms, cms, bytes;
        cr_assert_eq(sscanf(rows[i], "%23[^,],%7[^,],%d,%d,%d,%d,%7[^,],%d,%lf,%lf,%lf", s, b, &p, &w, &h, &e, m,
                            &fr, &ms, &cms, &bytes),
                     11, "row: %s", rows[i]);
        cr_expect_eq(fr, 2, "row: %s", rows[i]);
        cr_expect(ms > 0 && cms > 0 && cms <= ms * 1.0001 + 1e-3, "times in row: %s", rows[i]);
        if (strcmp(s, "binary-swap") == 0 && e == 0) {
            /* bytes_in_place_max_rank: the 20th field (then wire, rms_err) */
            const char *q = rows[i];
            double in_place;
            for (int k = 0; k < 19 && q; k++) {
                q = strchr(q, ',');
                if (q) q++;
            }
            in_place = q ? atof(q) : -1;
            cr_expect_geq(strcmp(m, "copy") == 0 ? bytes : in_place, 64.0 * 32 * 16, "row: %s", rows[i]);
            if (strcmp(m, "copy") == 0) cr_expect_eq(in_place, 0, "copy mode read in place: %s", rows[i]);
        }
    }
    unlink(csv);
    bs_expect_no_segments(r.out);
    pvrt_result_free(&r);
}

Test(benchsmoke, perturbed_input_fails_loudly, .timeout = 60)
{
    char csv[256], header[1024], rows[32][512];
    pvrt_result r;
    int n, i;
    bs_skip_unless_shm();
    bs_csv_path(csv, sizeof csv, "bad");
    bs_run(csv, "--perturb", &r);
    cr_expect_eq(r.exit_code, 1, "exit %d (expected 1):\n%s", r.exit_code, r.out);
    cr_expect(strstr(r.out, "FAILED") != NULL, "no FAILED line:\n%s", r.out);
    n = bs_read_csv(csv, header, sizeof header, rows, 32);
    cr_expect_eq(n, 12);
    for (i = 0; i < n && i < 32; i++) cr_expect(strstr(rows[i], ",FAIL,") != NULL, "row passed: %s", rows[i]);
    unlink(csv);
    bs_expect_no_segments(r.out);
    pvrt_result_free(&r);
}

Test(benchsmoke, bad_options_are_usage_errors, .timeout = 30)
{
    static const char *const bad[][3] = {
        {"composite", "--sizes", "64"},        {"composite", "--sizes", "0x10"},
        {"composite", "--empty", "101"},       {"composite", "--procs", "0"},
        {"composite", "--strategies", "fast"}, {"composite", "--modes", "compressed"},
        {"composite", "--frames", "0"},        {"composite", "--backends", "tcp"},
        {"paper", "--procs", "0"},             {"paper", "--shadings", "flat"},
        {"paper", "--sizes", "512"},           {"paper", "--backend", "mpi"},
    };
    char bench[512];
    pvrt_build_path(bench, sizeof bench, "bin/pvr-bench");
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        char *argv[] = {bench, (char *)bad[i][0], (char *)bad[i][1], (char *)bad[i][2], NULL};
        pvrt_result r;
        cr_assert_eq(pvrt_run(argv, NULL, 10000, &r), 0);
        cr_expect_eq(r.exit_code, 2, "%s %s %s: exit %d:\n%s", bad[i][0], bad[i][1], bad[i][2], r.exit_code, r.out);
        cr_expect(strstr(r.out, bad[i][1] + 2) != NULL, "%s %s %s: the message does not name the option:\n%s",
                  bad[i][0], bad[i][1], bad[i][2], r.out);
        pvrt_result_free(&r);
    }
}

/* --wire: one row per format, each checked against its own tolerance, its
 * max and RMS error against the float32 reference in the last columns: 0
 * or nearly for f32, larger for f16 and larger still for u8, within
 * 4e-3 and 3e-2. */
Test(benchsmoke, wire_formats_report_their_error, .timeout = 60)
{
    char csv[256], header[1024], rows[32][512];
    double err[3] = {-1, -1, -1};
    pvrt_result r;
    int n;
    bs_skip_unless_shm();
    bs_csv_path(csv, sizeof csv, "wire");
    bs_run(csv, "--wire=f32,f16,u8", &r);
    cr_expect_eq(r.exit_code, 0, "exit %d:\n%s", r.exit_code, r.out);
    n = bs_read_csv(csv, header, sizeof header, rows, 32);
    cr_expect(strstr(header, ",wire,rms_err"), "header: %s", header);
    for (int i = 0; i < n && i < 32; i++) {
        /* ...,max_abs_err,check,bytes_in_place_max_rank,wire,rms_err */
        char *f[22], *save = NULL, *tok;
        int k = 0;
        for (tok = strtok_r(rows[i], ",", &save); tok && k < 22; tok = strtok_r(NULL, ",", &save)) f[k++] = tok;
        cr_assert_eq(k, 22);
        if (strcmp(f[0], "binary-swap") || strcmp(f[5], "50") || strcmp(f[6], "copy")) continue;
        cr_expect_str_eq(f[18], "pass", "%s %s", f[20], f[18]);
        err[!strcmp(f[20], "f16") ? 1 : !strcmp(f[20], "u8") ? 2 : 0] = atof(f[17]);
        cr_expect_leq(atof(f[21]), atof(f[17]), "rms above max: %s %s", f[21], f[17]);
    }
    cr_expect(err[0] >= 0 && err[0] <= 1e-5, "f32 error %g:\n%s", err[0], r.out);
    cr_expect(err[1] > err[0] && err[1] <= 4e-3, "f16 error %g (f32 %g)", err[1], err[0]);
    cr_expect(err[2] > err[1] && err[2] <= 3e-2, "u8 error %g (f16 %g)", err[2], err[1]);
    unlink(csv);
    pvrt_result_free(&r);
}
