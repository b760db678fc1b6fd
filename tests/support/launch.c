/*
 * launch.c - run a job under a time bound, capture its output (launch.h).
 *
 * The child calls setpgid(0, 0) so the job (and everything it forks that
 * stays in the group) can be signalled as one. The parent polls the output
 * pipe and the child with a deadline; on expiry it sends SIGTERM to the
 * group, then SIGKILL after one second.
 */
#define _GNU_SOURCE
#include "support/launch.h"

#include <arpa/inet.h>
#include <dirent.h>
#include <errno.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#define LAUNCH_OUT_MAX (4u << 20)

static double launch_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

static void launch_append(pvrt_result *res, size_t *cap, const char *buf, size_t n)
{
    if (res->out_len + n > LAUNCH_OUT_MAX) n = LAUNCH_OUT_MAX - res->out_len;
    if (!n) return;
    if (res->out_len + n + 1 > *cap) {
        size_t nc = (*cap ? *cap : 4096);
        char *p;
        while (nc < res->out_len + n + 1) nc *= 2;
        p = realloc(res->out, nc);
        if (!p) return;
        res->out = p;
        *cap = nc;
    }
    memcpy(res->out + res->out_len, buf, n);
    res->out_len += n;
    res->out[res->out_len] = 0;
}

int pvrt_run(char *const argv[], char *const env[], int timeout_ms, pvrt_result *res)
{
    int fds[2];
    pid_t pid;
    size_t cap = 0;
    double t0, term_at = -1, kill_at = -1, exited_at = -1;
    int status = 0, reaped = 0, open_pipe = 1;

    memset(res, 0, sizeof *res);
    res->exit_code = -1;
    res->out = calloc(1, 1);
    if (pipe(fds) != 0) return -1;
    fflush(stdout);
    fflush(stderr);
    t0 = launch_now_ms();
    pid = fork();
    if (pid < 0) {
        close(fds[0]);
        close(fds[1]);
        return -1;
    }
    if (pid == 0) {
        setpgid(0, 0);
        dup2(fds[1], 1);
        dup2(fds[1], 2);
        close(fds[0]);
        close(fds[1]);
        for (int i = 0; env && env[i]; i++) putenv(env[i]);
        execvp(argv[0], argv);
        fprintf(stderr, "launch: cannot run %s: %s\n", argv[0], strerror(errno));
        _exit(127);
    }
    setpgid(pid, pid);
    close(fds[1]);

    for (;;) {
        double now = launch_now_ms();
        struct pollfd pfd;
        char buf[65536];
        if (!reaped) {
            pid_t w = waitpid(pid, &status, WNOHANG);
            if (w == pid) {
                reaped = 1;
                exited_at = now;
                res->elapsed_ms = now - t0;
                /* Nothing of the job may outlive it. */
                kill(-pid, SIGKILL);
            }
        }
        if (reaped && (!open_pipe || now - exited_at > 2000)) break;
        if (!reaped) {
            if (term_at < 0 && now - t0 > timeout_ms) {
                res->timed_out = 1;
                kill(-pid, SIGTERM);
                kill(pid, SIGTERM);
                term_at = now;
                kill_at = now + 1000;
            } else if (kill_at >= 0 && now > kill_at) {
                kill(-pid, SIGKILL);
                kill(pid, SIGKILL);
                kill_at = now + 1000;
            }
        }
        if (open_pipe) {
            pfd.fd = fds[0];
            pfd.events = POLLIN;
            pfd.revents = 0;
            if (poll(&pfd, 1, 20) > 0) {
                ssize_t n = read(fds[0], buf, sizeof buf);
                if (n > 0) launch_append(res, &cap, buf, (size_t)n);
                else if (n == 0 || (errno != EINTR && errno != EAGAIN)) open_pipe = 0;
            }
        } else {
            struct timespec ts = {0, 20000000L};
            nanosleep(&ts, NULL);
        }
    }
    close(fds[0]);
    if (WIFEXITED(status)) {
        res->exit_code = WEXITSTATUS(status);
    } else if (WIFSIGNALED(status)) {
        res->signaled = 1;
        res->exit_code = 128 + WTERMSIG(status);
    }
    return 0;
}

void pvrt_result_free(pvrt_result *res)
{
    if (!res) return;
    free(res->out);
    res->out = NULL;
    res->out_len = 0;
}

int pvrt_shm_count(const char *prefix, char *first, size_t firstlen)
{
    DIR *d = opendir("/dev/shm");
    struct dirent *e;
    int n = 0;
    size_t pl = strlen(prefix);
    if (first && firstlen) first[0] = 0;
    if (!d) return 0;
    while ((e = readdir(d)) != NULL) {
        if (strncmp(e->d_name, prefix, pl) != 0) continue;
        if (n == 0 && first && firstlen) snprintf(first, firstlen, "%s", e->d_name);
        n++;
    }
    closedir(d);
    return n;
}

const char *pvrt_build_path(char *buf, size_t len, const char *rel)
{
    snprintf(buf, len, "%s/%s", PVR_BUILD_DIR, rel);
    return buf;
}

char *const *pvrt_mpi_env(void)
{
    static char *const env[] = {"OMPI_ALLOW_RUN_AS_ROOT=1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1",
                                "OMPI_MCA_rmaps_base_oversubscribe=1", NULL};
    return env;
}

int pvrt_have_mpirun(void)
{
    pvrt_result r;
    char *argv[] = {"sh", "-c", "command -v mpirun >/dev/null 2>&1", NULL};
    int ok = pvrt_run(argv, NULL, 10000, &r) == 0 && r.exit_code == 0;
    pvrt_result_free(&r);
    return ok;
}

int pvrt_free_port(void)
{
    struct sockaddr_in a;
    socklen_t len = sizeof a;
    int port = 0, fd = socket(AF_INET, SOCK_STREAM, 0);
    if (fd < 0) return 0;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (bind(fd, (struct sockaddr *)&a, sizeof a) == 0 && getsockname(fd, (struct sockaddr *)&a, &len) == 0)
        port = ntohs(a.sin_port);
    close(fd);
    return port;
}

int pvrt_run_job(const char *backend, int p, const char *prog, const char *const *args, int bound_ms,
                 pvrt_result *r)
{
    char path[512], runner[512], np[16], *argv[64];
    int n = 0, mpi = strcmp(backend, "mpi") == 0;
    snprintf(np, sizeof np, "%d", p);
    pvrt_build_path(path, sizeof path, prog);
    if (mpi) {
        argv[n++] = "mpirun";
        argv[n++] = "--oversubscribe";
        argv[n++] = "-np";
        argv[n++] = np;
    } else {
        pvrt_build_path(runner, sizeof runner, "bin/pvr-run");
        argv[n++] = runner;
        argv[n++] = "-n";
        argv[n++] = np;
        argv[n++] = "-t";
        argv[n++] = (char *)backend;
        argv[n++] = "--";
    }
    argv[n++] = path;
    argv[n++] = "--transport";
    argv[n++] = (char *)backend;
    for (int i = 0; args && args[i] && n < 62; i++) argv[n++] = (char *)args[i];
    argv[n] = NULL;
    return pvrt_run(argv, mpi ? pvrt_mpi_env() : NULL, bound_ms, r);
}

int pvrt_job_shm_prefix(const char *out, const char *marker, char *prefix, size_t cap)
{
    const char *j = out ? strstr(out, marker) : NULL;
    size_t k = 0;
    if (cap) prefix[0] = 0;
    if (!j || cap < 6) return 0;
    memcpy(prefix, "pvr-", 4);
    k = 4;
    for (j += strlen(marker); *j && *j != '\n' && *j != ' ' && k + 1 < cap; j++) prefix[k++] = *j;
    prefix[k] = 0;
    if (k == 4) prefix[0] = 0;
    return k > 4;
}
