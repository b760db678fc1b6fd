/*
 * bench_util.c - medians, size parsing, text tables, CSV and child
 * processes for pvr-bench (see bench_util.h).
 */
#define _DEFAULT_SOURCE
#include "bench_util.h"

#include <errno.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

static int bench_cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

double bench_median(const double *v, size_t n)
{
    double *c, m;
    if (n == 0) return 0.0;
    c = malloc(n * sizeof *c);
    if (!c) return v[0];
    memcpy(c, v, n * sizeof *c);
    qsort(c, n, sizeof *c, bench_cmp_double);
    m = (n % 2) ? c[n / 2] : 0.5 * (c[n / 2 - 1] + c[n / 2]);
    free(c);
    return m;
}

double bench_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

int bench_parse_size(const char *s, size_t *out)
{
    char *end;
    unsigned long long v;
    unsigned shift = 0;
    if (!s || !*s || *s == '-' || *s == '+') return -1;
    errno = 0;
    v = strtoull(s, &end, 10);
    if (errno || end == s) return -1;
    switch (*end) {
    case 'k': case 'K': shift = 10; end++; break;
    case 'm': case 'M': shift = 20; end++; break;
    case 'g': case 'G': shift = 30; end++; break;
    default: break;
    }
    if (shift && *end == 'i') end++;
    if (*end == 'b' || *end == 'B') end++;
    if (*end) return -1;
    if (shift && v > (SIZE_MAX >> shift)) return -1;
    v <<= shift;
    if (v > SIZE_MAX) return -1;
    *out = (size_t)v;
    return 0;
}

int bench_parse_size_list(const char *s, size_t **out, size_t *n, char *err, size_t errlen)
{
    size_t cap = 0, cnt = 0, *arr = NULL;
    char *copy, *tok, *save = NULL;
    if (!s || !*s) {
        snprintf(err, errlen, "empty size list");
        return -1;
    }
    copy = strdup(s);
    if (!copy) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    for (tok = strtok_r(copy, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        size_t v;
        if (bench_parse_size(tok, &v) != 0) {
            snprintf(err, errlen, "bad size '%s' (use bytes or K/M/G, e.g. 64K)", tok);
            goto fail;
        }
        if (cnt == cap) {
            size_t nc = cap ? 2 * cap : 16;
            size_t *na = realloc(arr, nc * sizeof *na);
            if (!na) {
                snprintf(err, errlen, "out of memory");
                goto fail;
            }
            arr = na;
            cap = nc;
        }
        arr[cnt++] = v;
    }
    free(copy);
    if (cnt == 0) {
        snprintf(err, errlen, "empty size list");
        free(arr);
        return -1;
    }
    *out = arr;
    *n = cnt;
    return 0;
fail:
    free(copy);
    free(arr);
    return -1;
}

const char *bench_fmt_bytes(size_t b, char *buf, size_t len)
{
    if (b >= ((size_t)1 << 30) && b % ((size_t)1 << 30) == 0)
        snprintf(buf, len, "%zu GiB", b >> 30);
    else if (b >= ((size_t)1 << 20) && b % ((size_t)1 << 20) == 0)
        snprintf(buf, len, "%zu MiB", b >> 20);
    else if (b >= 1024 && b % 1024 == 0)
        snprintf(buf, len, "%zu KiB", b >> 10);
    else
        snprintf(buf, len, "%zu B", b);
    return buf;
}

/* ---- table ---- */

void bench_table_init(bench_table *tb, int ncol, const char *const *head)
{
    memset(tb, 0, sizeof *tb);
    if (ncol > BENCH_TABLE_MAXCOL) ncol = BENCH_TABLE_MAXCOL;
    tb->ncol = ncol;
    for (int i = 0; i < ncol; i++) {
        tb->head[i] = head[i];
        tb->width[i] = (int)strlen(head[i]);
    }
}

int bench_table_row(bench_table *tb, const char *const *cells)
{
    if (tb->nrow == tb->cap) {
        size_t nc = tb->cap ? 2 * tb->cap : 16;
        char **n = realloc(tb->cells, nc * (size_t)tb->ncol * sizeof *n);
        if (!n) return -1;
        tb->cells = n;
        tb->cap = nc;
    }
    for (int i = 0; i < tb->ncol; i++) {
        char *c = strdup(cells[i] ? cells[i] : "");
        int w;
        if (!c) {
            for (int j = 0; j < i; j++) free(tb->cells[tb->nrow * (size_t)tb->ncol + (size_t)j]);
            return -1;
        }
        tb->cells[tb->nrow * (size_t)tb->ncol + (size_t)i] = c;
        w = (int)strlen(c);
        if (w > tb->width[i]) tb->width[i] = w;
    }
    tb->nrow++;
    return 0;
}

void bench_table_print(const bench_table *tb, FILE *f)
{
    for (int i = 0; i < tb->ncol; i++)
        fprintf(f, "%-*s%s", tb->width[i], tb->head[i], i + 1 < tb->ncol ? "  " : "\n");
    for (int i = 0; i < tb->ncol; i++) {
        for (int k = 0; k < tb->width[i]; k++) fputc('-', f);
        fputs(i + 1 < tb->ncol ? "  " : "\n", f);
    }
    for (size_t r = 0; r < tb->nrow; r++)
        for (int i = 0; i < tb->ncol; i++)
            fprintf(f, "%-*s%s", tb->width[i], tb->cells[r * (size_t)tb->ncol + (size_t)i],
                    i + 1 < tb->ncol ? "  " : "\n");
}

void bench_table_free(bench_table *tb)
{
    for (size_t k = 0; k < tb->nrow * (size_t)tb->ncol; k++) free(tb->cells[k]);
    free(tb->cells);
    memset(tb, 0, sizeof *tb);
}

FILE *bench_csv_open(const char *path, const char *header)
{
    FILE *f = fopen(path, "w");
    if (!f) return NULL;
    fprintf(f, "%s\n", header);
    return f;
}

/* ---- child processes ---- */

int bench_self_exe(char *buf, size_t len)
{
    ssize_t n = readlink("/proc/self/exe", buf, len - 1);
    if (n <= 0 || (size_t)n >= len - 1) return -1;
    buf[n] = '\0';
    return 0;
}

int bench_self_dir(char *buf, size_t len)
{
    char *slash;
    if (bench_self_exe(buf, len) != 0) return -1;
    slash = strrchr(buf, '/');
    if (!slash) return -1;
    *slash = '\0';
    return 0;
}

static void bench_kill_group(pid_t pid)
{
    kill(-pid, SIGTERM);
    for (int i = 0; i < 30; i++) {
        struct timespec ts = {0, 100000000L};
        if (waitpid(pid, NULL, WNOHANG) == pid) {
            kill(-pid, SIGKILL); /* stragglers in the group */
            return;
        }
        nanosleep(&ts, NULL);
    }
    kill(-pid, SIGKILL);
    waitpid(pid, NULL, 0);
}

int bench_run_child(char *const argv[], double timeout_s, void (*on_line)(const char *, void *),
                    void *ctx)
{
    int fds[2], status = 0, timed_out = 0;
    pid_t pid;
    char buf[4096], line[8192];
    size_t ll = 0;
    double deadline = bench_now() + timeout_s;

    if (pipe(fds) != 0) return -1;
    fflush(stdout);
    fflush(stderr);
    pid = fork();
    if (pid < 0) {
        close(fds[0]);
        close(fds[1]);
        return -1;
    }
    if (pid == 0) {
        setpgid(0, 0);
        dup2(fds[1], STDOUT_FILENO);
        close(fds[0]);
        close(fds[1]);
        execvp(argv[0], argv);
        fprintf(stderr, "pvr-bench: cannot run %s: %s\n", argv[0], strerror(errno));
        _exit(127);
    }
    setpgid(pid, pid); /* both sides, so the group exists before we might kill it */
    close(fds[1]);
    for (;;) {
        struct pollfd pfd = {fds[0], POLLIN, 0};
        double left = deadline - bench_now();
        int pr;
        ssize_t n;
        if (left <= 0) {
            timed_out = 1;
            break;
        }
        pr = poll(&pfd, 1, left > 1.0 ? 1000 : (int)(left * 1000) + 1);
        if (pr < 0 && errno == EINTR) continue;
        if (pr < 0) break;
        if (pr == 0) continue;
        n = read(fds[0], buf, sizeof buf);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break; /* EOF: every writer closed */
        for (ssize_t i = 0; i < n; i++) {
            if (buf[i] == '\n' || ll + 1 >= sizeof line) {
                line[ll] = '\0';
                if (on_line) on_line(line, ctx);
                ll = 0;
                if (buf[i] == '\n') continue;
            }
            line[ll++] = buf[i];
        }
    }
    close(fds[0]);
    if (ll && !timed_out && on_line) {
        line[ll] = '\0';
        on_line(line, ctx);
    }
    if (timed_out) {
        bench_kill_group(pid);
        return -2;
    }
    /* Output closed; the child should be exiting. Bound that too. */
    for (;;) {
        pid_t w = waitpid(pid, &status, WNOHANG);
        struct timespec ts = {0, 20000000L};
        if (w == pid) break;
        if (w < 0 && errno != EINTR) return -1;
        if (bench_now() > deadline) {
            bench_kill_group(pid);
            return -2;
        }
        nanosleep(&ts, NULL);
    }
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
    return -1;
}

int bench_launcher_argv(char **argv, const char *backend, const char *np, const char *runner)
{
    int a = 0;
    if (strcmp(backend, "mpi") == 0) {
        argv[a++] = "mpirun";
        argv[a++] = "--oversubscribe";
        argv[a++] = "-np";
        argv[a++] = (char *)np;
        return a;
    }
    if (access(runner, X_OK) != 0) return -1;
    argv[a++] = (char *)runner;
    argv[a++] = "-n";
    argv[a++] = (char *)np;
    argv[a++] = "-t";
    argv[a++] = (char *)backend;
    argv[a++] = "--";
    return a;
}
