/*
 * bench_util.h - what the pvr-bench subcommands share: the subcommand
 * entry points (listed in main.c's table), medians, size parsing, a plain
 * text table and CSV output, and running a child launcher with a time bound.
 *
 * A subcommand is `int name(int argc, char **argv)` where argv[0] is the
 * subcommand name; it returns the process exit status (0 ok, 1 failure,
 * 2 usage error) and prints its own --help.
 */
#ifndef PVR_BENCH_UTIL_H
#define PVR_BENCH_UTIL_H

#include <stddef.h>
#include <stdio.h>

/* ---- subcommands (one file each) ---- */
int bench_transport_main(int argc, char **argv);
int bench_render_main(int argc, char **argv);
int bench_accuracy_main(int argc, char **argv);
int bench_skip_main(int argc, char **argv);
int bench_composite_main(int argc, char **argv);
int bench_paper_main(int argc, char **argv);
int bench_model_main(int argc, char **argv);
int bench_compositor_main(int argc, char **argv);

/* ---- statistics ---- */
/* Median of n values (n >= 1); v is left untouched. 0 for n == 0. */
double bench_median(const double *v, size_t n);
/* Monotonic seconds. */
double bench_now(void);

/* ---- parsing ---- */
/* "1024", "64K", "16M", "1G" (binary units, optional trailing B / iB). 0 ok, -1 bad. */
int bench_parse_size(const char *s, size_t *out);
/* Comma-separated sizes into a malloc'd array; 0 ok, -1 bad (message in err). */
int bench_parse_size_list(const char *s, size_t **out, size_t *n, char *err, size_t errlen);
/* Human text for a byte count ("64 KiB"), into buf. Returns buf. */
const char *bench_fmt_bytes(size_t bytes, char *buf, size_t len);

/* ---- a simple left-aligned text table ---- */
#define BENCH_TABLE_MAXCOL 12
typedef struct bench_table {
    int ncol;
    const char *head[BENCH_TABLE_MAXCOL];
    int width[BENCH_TABLE_MAXCOL];
    char **cells; /* nrow * ncol strings */
    size_t nrow, cap;
} bench_table;

void bench_table_init(bench_table *tb, int ncol, const char *const *head);
/* Appends a row of ncol strings (copied). 0 ok, -1 out of memory. */
int bench_table_row(bench_table *tb, const char *const *cells);
void bench_table_print(const bench_table *tb, FILE *f);
void bench_table_free(bench_table *tb);

/* ---- CSV ---- */
/* Opens path and writes the header line. NULL on failure (errno set). */
FILE *bench_csv_open(const char *path, const char *header);

/* ---- child processes ---- */
/*
 * Runs argv (execvp) in its own process group with stdout to a pipe, for at
 * most timeout_s seconds (then SIGTERM, SIGKILL to the group). Each stdout
 * line is passed to on_line(line, ctx). stderr is inherited. Returns the
 * exit status (0..255), 128+signal when killed, -1 when it could not start,
 * -2 on timeout.
 */
int bench_run_child(char *const argv[], double timeout_s, void (*on_line)(const char *, void *),
                    void *ctx);
/* Directory of /proc/self/exe into buf (no trailing slash). 0 ok, -1 fail. */
int bench_self_dir(char *buf, size_t len);
/* Writes the launcher words that start np ranks of a job on backend into
 * argv: "mpirun --oversubscribe -np NP" for mpi, else "RUNNER -n NP -t
 * BACKEND --" (runner: the path of pvr-run). Returns how many it wrote, or
 * -1 when runner is needed and not executable. argv, np and runner must
 * outlive the call that runs it. */
int bench_launcher_argv(char **argv, const char *backend, const char *np, const char *runner);
/* Full path of /proc/self/exe into buf. 0 ok, -1 fail. */
int bench_self_exe(char *buf, size_t len);

#endif
