/*
 * pvr-run - start the ranks of one shm or zmq job on this host.
 *
 *   pvr-run -n N -t shm|zmq [--hosts FILE] [--timeout MS] [--grace MS]
 *           -- PROGRAM ARGS...
 *
 * Every rank is PROGRAM started with fork/exec and these variables:
 * PVR_RANK, PVR_SIZE, PVR_JOB (pid + random hex, unique per job),
 * PVR_TRANSPORT, PVR_TOKEN (32 random hex characters from /dev/urandom),
 * PVR_TIMEOUT_MS (with --timeout) and, for zmq, PVR_ENDPOINTS (free
 * loopback ports found by binding port 0) or PVR_HOSTS_FILE (with --hosts).
 *
 * All ranks share one new process group that pvr-run controls; its leader
 * is a watchdog process forked before any rank. Each rank gets
 * PR_SET_PDEATHSIG, so it dies with pvr-run at once; but that reaches only
 * the direct child, not what a shell-wrapper PROGRAM started. The watchdog
 * covers those: it holds the read end of a pipe whose only writer is
 * pvr-run, so when pvr-run ends in any way (SIGKILL included) it reads
 * EOF, sends SIGTERM to every process of the group, SIGKILL after the
 * grace period to whatever is left, removes /dev/shm/pvr-<job>* (a
 * segment of a job killed during startup) and exits. It ignores SIGINT,
 * SIGTERM and SIGHUP (pvr-run ends ranks by signalling the group) and is
 * killed by pvr-run itself at a normal end. Processes are found by process
 * group in /proc; a rank that leaves the group (setsid) is out of reach.
 * The exit status is 0 when every rank exits 0, else the code of the first
 * rank to fail (its exit code, or 128 + signal; of several found failed at
 * once, one killed by a signal counts first, as the others' errors are
 * usually its consequence). When a rank fails, or
 * pvr-run gets SIGINT/SIGTERM/SIGHUP, the other ranks get SIGTERM and,
 * after the grace period (--grace, default 2000 ms), SIGKILL. After the
 * job, /dev/shm/pvr-<job>* is removed. Bad options: usage, exit 2.
 *
 * --hosts FILE must be a regular file of at most 1 MiB without NUL bytes;
 * it is opened non-blocking, so a FIFO, a device (/dev/zero) or a
 * directory is refused at once with a message naming it.
 *
 * Structure: options, job environment, start, the wait loop (signals are
 * blocked and taken synchronously with sigtimedwait), cleanup.
 */
#define _GNU_SOURCE
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <netinet/in.h>
#include <arpa/inet.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#define RUN_MAX_RANKS 1024
#define RUN_HOSTS_MAX (1 << 20) /* bytes of a --hosts file */

typedef struct run_rank {
    pid_t pid;
    int done;
    int code; /* exit code or 128 + signal */
} run_rank;

static void run_usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-run -n N -t shm|zmq [--hosts FILE] [--timeout MS] [--grace MS] -- PROGRAM [ARGS...]\n"
            "  -n, --np N          number of ranks (1..%d)\n"
            "  -t, --transport T   shm or zmq\n"
            "      --hosts FILE    zmq: one host:port line per rank ('#' comments); sets PVR_HOSTS_FILE\n"
            "      --timeout MS    transport timeout handed to the ranks as PVR_TIMEOUT_MS\n"
            "      --grace MS      wait between SIGTERM and SIGKILL when ending ranks (default 2000)\n"
            "  -h, --help          this text\n"
            "  -V, --version       print the version\n"
            "\n"
            "Starts N ranks of PROGRAM with PVR_RANK, PVR_SIZE, PVR_JOB, PVR_TRANSPORT and a\n"
            "per-job secret PVR_TOKEN in their environment (zmq: PVR_ENDPOINTS on 127.0.0.1);\n"
            "exits with the first failing rank's status and ends the others; removes the\n"
            "job's shared memory.\n"
            "\n"
            "examples:\n"
            "  pvr-run -n 8 -t shm -- pvr-render --transport shm builtin:head -o head.png\n"
            "  pvr-run -n 4 -t zmq --timeout 5000 -- pvr-render --compositor direct-send builtin:ml:128\n"
            "  PVR_ZMQ_CURVE=1 pvr-run -n 2 -t zmq --hosts hosts.txt -- ./my-host-app\n",
            RUN_MAX_RANKS);
}

static int run_parse_int(const char *s, long lo, long hi, long *out)
{
    char *end;
    long v;
    if (!s || !*s) return -1;
    errno = 0;
    v = strtol(s, &end, 10);
    if (errno || *end || v < lo || v > hi) return -1;
    *out = v;
    return 0;
}

static int run_random_hex(char *out, size_t nhex)
{
    unsigned char b[64];
    size_t nb = (nhex + 1) / 2, got = 0;
    int fd;
    if (nb > sizeof b) return -1;
    fd = open("/dev/urandom", O_RDONLY);
    if (fd < 0) return -1;
    while (got < nb) {
        ssize_t r = read(fd, b + got, nb - got);
        if (r <= 0) {
            if (r < 0 && errno == EINTR) continue;
            close(fd);
            return -1;
        }
        got += (size_t)r;
    }
    close(fd);
    for (size_t i = 0; i < nhex; i++) out[i] = "0123456789abcdef"[(b[i / 2] >> ((i % 2) * 4)) & 15];
    out[nhex] = 0;
    return 0;
}

/* Free loopback ports: bind all at once (so they differ), read, close. */
static char *run_endpoints(int n)
{
    int *fds = calloc((size_t)n, sizeof *fds);
    char *list = malloc((size_t)n * 24 + 1);
    size_t used = 0;
    int i, ok = 1;
    if (!fds || !list) {
        free(fds);
        free(list);
        return NULL;
    }
    list[0] = 0;
    for (i = 0; i < n; i++) fds[i] = -1;
    for (i = 0; i < n && ok; i++) {
        struct sockaddr_in a;
        socklen_t al = sizeof a;
        memset(&a, 0, sizeof a);
        a.sin_family = AF_INET;
        a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        a.sin_port = 0;
        fds[i] = socket(AF_INET, SOCK_STREAM, 0);
        if (fds[i] < 0 || bind(fds[i], (struct sockaddr *)&a, sizeof a) != 0 ||
            getsockname(fds[i], (struct sockaddr *)&a, &al) != 0) {
            ok = 0;
            break;
        }
        used += (size_t)snprintf(list + used, 25, "%s127.0.0.1:%u", i ? "," : "",
                                 (unsigned)ntohs(a.sin_port));
    }
    for (i = 0; i < n; i++)
        if (fds[i] >= 0) close(fds[i]);
    free(fds);
    if (!ok) {
        free(list);
        return NULL;
    }
    return list;
}

static const char *run_file_kind(mode_t m)
{
    if (S_ISDIR(m)) return "a directory";
    if (S_ISFIFO(m)) return "a FIFO";
    if (S_ISCHR(m)) return "a character device";
    if (S_ISBLK(m)) return "a block device";
    if (S_ISSOCK(m)) return "a socket";
    return "not a regular file";
}

/*
 * Number of host:port entries in a hosts file, or -1 with why (size
 * whylen) saying what is wrong. Opened non-blocking (a FIFO without a
 * writer must not block the open), refused unless a regular file, read
 * with a bound (a /proc file can claim size 0 and go on).
 */
static int run_count_hosts(const char *path, char *why, size_t whylen)
{
    struct stat sb;
    char *buf;
    size_t got = 0;
    int fd, n = 0, in_comment = 0, has_text = 0;
    fd = open(path, O_RDONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
    if (fd < 0) {
        snprintf(why, whylen, "cannot open it: %s", strerror(errno));
        return -1;
    }
    if (fstat(fd, &sb) != 0) {
        snprintf(why, whylen, "cannot stat it: %s", strerror(errno));
        close(fd);
        return -1;
    }
    if (!S_ISREG(sb.st_mode)) {
        snprintf(why, whylen, "it is %s, not a regular file", run_file_kind(sb.st_mode));
        close(fd);
        return -1;
    }
    if (sb.st_size > RUN_HOSTS_MAX) {
        snprintf(why, whylen, "it has %lld bytes, more than the %d a hosts file may have", (long long)sb.st_size,
                 RUN_HOSTS_MAX);
        close(fd);
        return -1;
    }
    buf = malloc((size_t)RUN_HOSTS_MAX + 1);
    if (!buf) {
        snprintf(why, whylen, "out of memory");
        close(fd);
        return -1;
    }
    while (got <= (size_t)RUN_HOSTS_MAX) {
        ssize_t r = read(fd, buf + got, (size_t)RUN_HOSTS_MAX + 1 - got);
        if (r == 0) break;
        if (r < 0) {
            if (errno == EINTR) continue;
            snprintf(why, whylen, "cannot read it: %s", strerror(errno));
            free(buf);
            close(fd);
            return -1;
        }
        got += (size_t)r;
    }
    close(fd);
    if (got > (size_t)RUN_HOSTS_MAX) {
        snprintf(why, whylen, "it holds more than the %d bytes a hosts file may have", RUN_HOSTS_MAX);
        free(buf);
        return -1;
    }
    for (size_t i = 0; i <= got; i++) {
        char c = i < got ? buf[i] : '\n';
        if (c == 0) {
            snprintf(why, whylen, "it holds a NUL byte (offset %zu): not a text file", i);
            free(buf);
            return -1;
        }
        if (c == '\n') {
            n += has_text;
            has_text = in_comment = 0;
        } else if (c == '#') {
            in_comment = 1;
        } else if (!in_comment && c != ' ' && c != '\t' && c != '\r') {
            has_text = 1;
        }
    }
    free(buf);
    return n;
}

static void run_cleanup_shm(const char *job)
{
    char prefix[160];
    size_t pl;
    DIR *d = opendir("/dev/shm");
    struct dirent *e;
    if (!d) return;
    pl = (size_t)snprintf(prefix, sizeof prefix, "pvr-%s", job);
    while ((e = readdir(d)) != NULL) {
        if (strncmp(e->d_name, prefix, pl) == 0) {
            char c = e->d_name[pl];
            /* exact job, or the job followed by a separator (not a longer id) */
            if (c == 0 || c == '-' || c == '.' || c == '_') {
                char name[300];
                snprintf(name, sizeof name, "/%s", e->d_name);
                shm_unlink(name);
            }
        }
    }
    closedir(d);
}

static double run_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

static void run_sleep_ms(long ms)
{
    struct timespec ts;
    ts.tv_sec = ms / 1000;
    ts.tv_nsec = (ms % 1000) * 1000000L;
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

/*
 * Sends sig to every live (not zombie) process of group pgid except
 * `except`, found in /proc; returns how many there were. sig 0 only
 * counts. Without /proc, kill(-pgid) (which reaches `except` too) and 1.
 */
static int run_group_signal(pid_t pgid, int sig, pid_t except)
{
    DIR *d;
    struct dirent *e;
    int n = 0;
    if (pgid <= 0) return 0;
    if (!(d = opendir("/proc"))) {
        if (sig) kill(-pgid, sig);
        return 1;
    }
    while ((e = readdir(d)) != NULL) {
        char path[64], buf[512], *rp, state;
        long pid, ppid, pgrp;
        ssize_t k;
        int fd;
        char *end;
        pid = strtol(e->d_name, &end, 10);
        if (*end || pid <= 0 || (pid_t)pid == except) continue;
        snprintf(path, sizeof path, "/proc/%ld/stat", pid);
        if ((fd = open(path, O_RDONLY | O_CLOEXEC)) < 0) continue;
        k = read(fd, buf, sizeof buf - 1);
        close(fd);
        if (k <= 0) continue;
        buf[k] = 0;
        /* "pid (comm) state ppid pgrp ...": comm may hold anything */
        if (!(rp = strrchr(buf, ')')) || sscanf(rp + 1, " %c %ld %ld", &state, &ppid, &pgrp) != 3) continue;
        if ((pid_t)pgrp != pgid || state == 'Z' || state == 'X') continue;
        n++;
        if (sig) kill((pid_t)pid, sig);
    }
    closedir(d);
    return n;
}

static void run_signal_all(run_rank *ranks, int n, pid_t pgid, pid_t watchdog, int sig)
{
    run_group_signal(pgid, sig, watchdog);
    for (int i = 0; i < n; i++)
        if (ranks[i].pid > 0 && !ranks[i].done) kill(ranks[i].pid, sig);
}

/*
 * The watchdog (see the header): leader of the ranks' process group, it
 * waits for EOF on `rfd` (pvr-run is gone), then ends the group: SIGTERM,
 * up to `grace` ms for it to empty, then SIGKILL until it has, and
 * removes the job's segments. Never returns.
 */
static void run_watchdog(int rfd, const char *job, long grace)
{
    pid_t me = getpid();
    char c;
    double until;
    signal(SIGINT, SIG_IGN);
    signal(SIGTERM, SIG_IGN);
    signal(SIGHUP, SIG_IGN);
    signal(SIGPIPE, SIG_IGN);
    for (;;) {
        ssize_t r = read(rfd, &c, 1);
        if (r == 0 || (r < 0 && errno != EINTR)) break;
    }
    if (run_group_signal(me, 0, me) > 0) {
        fprintf(stderr, "pvr-run: watchdog of job %s: pvr-run is gone; ending the job's processes\n", job);
        run_group_signal(me, SIGTERM, me);
        until = run_now_ms() + (double)grace;
        while (run_group_signal(me, 0, me) > 0 && run_now_ms() < until) run_sleep_ms(20);
        /* bounded: SIGKILL cannot be ignored; the rounds cover a process
         * forking while it is being killed */
        for (int round = 0; round < 500 && run_group_signal(me, SIGKILL, me) > 0; round++) run_sleep_ms(20);
    }
    run_cleanup_shm(job);
    _exit(0);
}

int main(int argc, char **argv)
{
    static const struct option longopts[] = {
        {"np", required_argument, NULL, 'n'},      {"transport", required_argument, NULL, 't'},
        {"hosts", required_argument, NULL, 'H'},   {"timeout", required_argument, NULL, 'T'},
        {"grace", required_argument, NULL, 'G'},   {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},       {NULL, 0, NULL, 0}};
    long n = 0, timeout = 0, grace = 2000;
    const char *transport = NULL, *hosts = NULL;
    char job[64], token[33], sizebuf[24], tobuf[24];
    char *endpoints = NULL;
    run_rank *ranks;
    sigset_t mask, oldmask;
    pid_t pgid = 0, watchdog = -1, launcher = getpid();
    int wd_pipe[2] = {-1, -1};
    int c, i, live, first_fail = -1, self_sig = 0, status = 0, batch_fail, batch_sig;
    double kill_at = -1;

    opterr = 0;
    while ((c = getopt_long(argc, argv, "+n:t:hV", longopts, NULL)) != -1) {
        switch (c) {
        case 'n':
            if (run_parse_int(optarg, 1, RUN_MAX_RANKS, &n)) {
                fprintf(stderr, "pvr-run: -n wants a rank count in 1..%d, got '%s'\n", RUN_MAX_RANKS,
                        optarg);
                run_usage(stderr);
                return 2;
            }
            break;
        case 't': transport = optarg; break;
        case 'H': hosts = optarg; break;
        case 'T':
            if (run_parse_int(optarg, 1, 86400000L, &timeout)) {
                fprintf(stderr, "pvr-run: --timeout wants milliseconds > 0, got '%s'\n", optarg);
                run_usage(stderr);
                return 2;
            }
            break;
        case 'G':
            if (run_parse_int(optarg, 0, 3600000L, &grace)) {
                fprintf(stderr, "pvr-run: --grace wants milliseconds >= 0, got '%s'\n", optarg);
                run_usage(stderr);
                return 2;
            }
            break;
        case 'h': run_usage(stdout); return 0;
        case 'V': printf("pvr-run %s\n", PVR_VERSION); return 0;
        default:
            if (optopt)
                fprintf(stderr, "pvr-run: bad or incomplete option '-%c'\n", optopt);
            else
                fprintf(stderr, "pvr-run: bad option '%s'\n", argv[optind - 1]);
            run_usage(stderr);
            return 2;
        }
    }
    if (n < 1 || !transport || optind >= argc) {
        fprintf(stderr, "pvr-run: %s\n", n < 1 ? "-n N is required"
                                     : !transport ? "-t shm|zmq is required"
                                                  : "no PROGRAM given after --");
        run_usage(stderr);
        return 2;
    }
    if (strcmp(transport, "shm") != 0 && strcmp(transport, "zmq") != 0) {
        fprintf(stderr, "pvr-run: transport must be shm or zmq, got '%s'\n", transport);
        run_usage(stderr);
        return 2;
    }
    if (hosts) {
        int nh;
        char why[160];
        if (strcmp(transport, "zmq") != 0) {
            fprintf(stderr, "pvr-run: --hosts only applies to -t zmq\n");
            run_usage(stderr);
            return 2;
        }
        nh = run_count_hosts(hosts, why, sizeof why);
        if (nh < 0) {
            fprintf(stderr, "pvr-run: --hosts '%s': %s\n", hosts, why);
            return 2;
        }
        if (nh < n) {
            fprintf(stderr, "pvr-run: hosts file '%s' lists %d endpoints, %ld ranks need one each\n",
                    hosts, nh, n);
            return 2;
        }
    }

    {
        char rnd[9];
        if (run_random_hex(rnd, 8) || run_random_hex(token, 32)) {
            fprintf(stderr, "pvr-run: cannot read /dev/urandom\n");
            return 1;
        }
        snprintf(job, sizeof job, "%lx-%s", (unsigned long)getpid(), rnd);
    }
    if (strcmp(transport, "zmq") == 0 && !hosts) {
        endpoints = run_endpoints((int)n);
        if (!endpoints) {
            fprintf(stderr, "pvr-run: cannot find %ld free loopback ports: %s\n", n, strerror(errno));
            return 1;
        }
    }
    ranks = calloc((size_t)n, sizeof *ranks);
    if (!ranks) {
        fprintf(stderr, "pvr-run: out of memory\n");
        return 1;
    }

    sigemptyset(&mask);
    sigaddset(&mask, SIGCHLD);
    sigaddset(&mask, SIGINT);
    sigaddset(&mask, SIGTERM);
    sigaddset(&mask, SIGHUP);
    sigprocmask(SIG_BLOCK, &mask, &oldmask);
    snprintf(sizebuf, sizeof sizebuf, "%ld", n);
    snprintf(tobuf, sizeof tobuf, "%ld", timeout);
    fflush(stdout);
    fflush(stderr);

    /* The watchdog first, so that even a SIGKILL during the start leaves
     * nothing behind; it leads the ranks' process group. */
    if (pipe(wd_pipe) != 0 || fcntl(wd_pipe[0], F_SETFD, FD_CLOEXEC) != 0 ||
        fcntl(wd_pipe[1], F_SETFD, FD_CLOEXEC) != 0) {
        fprintf(stderr, "pvr-run: pipe for the watchdog: %s\n", strerror(errno));
        return 1;
    }
    watchdog = fork();
    if (watchdog < 0) {
        fprintf(stderr, "pvr-run: fork for the watchdog: %s\n", strerror(errno));
        return 1;
    }
    if (watchdog == 0) {
        setpgid(0, 0);
        close(wd_pipe[1]);
        run_watchdog(wd_pipe[0], job, grace);
    }
    close(wd_pipe[0]);
    if (setpgid(watchdog, watchdog) != 0 && errno != EACCES) {
        fprintf(stderr, "pvr-run: cannot give the job its own process group: %s\n", strerror(errno));
        kill(watchdog, SIGKILL);
        waitpid(watchdog, NULL, 0);
        return 1;
    }
    pgid = watchdog;

    for (i = 0; i < n; i++) {
        pid_t pid = fork();
        if (pid < 0) {
            fprintf(stderr, "pvr-run: fork for rank %d: %s\n", i, strerror(errno));
            if (first_fail < 0) first_fail = 1;
            run_signal_all(ranks, i, pgid, watchdog, SIGTERM);
            kill_at = run_now_ms() + (double)grace;
            break;
        }
        if (pid == 0) {
            char rbuf[16];
            setpgid(0, pgid);
            prctl(PR_SET_PDEATHSIG, SIGKILL);
            if (getppid() != launcher) _exit(127); /* pvr-run already gone */
            sigprocmask(SIG_SETMASK, &oldmask, NULL);
            snprintf(rbuf, sizeof rbuf, "%d", i);
            setenv("PVR_RANK", rbuf, 1);
            setenv("PVR_SIZE", sizebuf, 1);
            setenv("PVR_JOB", job, 1);
            setenv("PVR_TRANSPORT", transport, 1);
            setenv("PVR_TOKEN", token, 1);
            if (timeout > 0) setenv("PVR_TIMEOUT_MS", tobuf, 1);
            else unsetenv("PVR_TIMEOUT_MS");
            unsetenv("PVR_ENDPOINTS");
            unsetenv("PVR_HOSTS_FILE");
            if (endpoints) setenv("PVR_ENDPOINTS", endpoints, 1);
            if (hosts) setenv("PVR_HOSTS_FILE", hosts, 1);
            execvp(argv[optind], argv + optind);
            fprintf(stderr, "pvr-run: cannot run '%s': %s\n", argv[optind], strerror(errno));
            _exit(127);
        }
        setpgid(pid, pgid); /* also done by the child: whichever runs first */
        ranks[i].pid = pid;
    }
    live = i;

    while (live > 0) {
        siginfo_t si;
        struct timespec ts;
        double wait_ms = 200;
        int sig;
        pid_t pid;
        int ws;
        if (kill_at >= 0) {
            double left = kill_at - run_now_ms();
            if (left <= 0) {
                run_signal_all(ranks, (int)n, pgid, watchdog, SIGKILL);
                kill_at = -1;
            } else if (left < wait_ms) {
                wait_ms = left;
            }
        }
        ts.tv_sec = (time_t)(wait_ms / 1000);
        ts.tv_nsec = (long)((wait_ms - (double)ts.tv_sec * 1000) * 1e6);
        sig = sigtimedwait(&mask, &si, &ts);
        if (sig == SIGINT || sig == SIGTERM || sig == SIGHUP) {
            if (!self_sig) self_sig = sig;
            fprintf(stderr, "pvr-run: got signal %d, ending the job\n", sig);
            run_signal_all(ranks, (int)n, pgid, watchdog, SIGTERM);
            if (kill_at < 0) kill_at = run_now_ms() + (double)grace;
        }
        /* Reap whatever exited (SIGCHLD may coalesce; poll on every turn).
         * Several ranks can be found dead in one turn: a rank killed by a
         * signal and the survivors that saw it go (they exit within a
         * millisecond with PVR_EPEERLOST). waitpid's order among them says
         * nothing about which came first, so within one turn a death by a
         * signal pvr-run did not send is the cause, else the lowest rank. */
        batch_fail = -1;
        batch_sig = 0;
        while ((pid = waitpid(-1, &ws, WNOHANG)) > 0) {
            int r, code;
            if (pid == watchdog) { /* killed by someone: no more cover */
                fprintf(stderr, "pvr-run: the watchdog ended unexpectedly\n");
                watchdog = -1;
                continue;
            }
            for (r = 0; r < n && ranks[r].pid != pid; r++) {}
            if (r == n) continue;
            ranks[r].done = 1;
            live--;
            if (WIFEXITED(ws)) {
                code = WEXITSTATUS(ws);
                if (code) fprintf(stderr, "pvr-run: rank %d exited with status %d\n", r, code);
            } else if (WIFSIGNALED(ws)) {
                code = 128 + WTERMSIG(ws);
                fprintf(stderr, "pvr-run: rank %d killed by signal %d (%s)\n", r, WTERMSIG(ws),
                        strsignal(WTERMSIG(ws)));
            } else {
                code = 1;
            }
            ranks[r].code = code;
            if (code && first_fail < 0) {
                int by_sig = WIFSIGNALED(ws) ? 1 : 0;
                if (batch_fail < 0 || (by_sig && !batch_sig)) {
                    batch_fail = code;
                    batch_sig = by_sig;
                }
            }
        }
        if (batch_fail > 0 && first_fail < 0) {
            first_fail = batch_fail;
            if (live > 0) {
                run_signal_all(ranks, (int)n, pgid, watchdog, SIGTERM);
                if (kill_at < 0) kill_at = run_now_ms() + (double)grace;
            }
        }
    }
    /* Stragglers a rank may have forked into the group, and the watchdog. */
    if (pgid > 0) kill(-pgid, SIGKILL);
    if (watchdog > 0) {
        kill(watchdog, SIGKILL);
        while (waitpid(watchdog, NULL, 0) < 0 && errno == EINTR) {
        }
    }
    close(wd_pipe[1]);
    run_cleanup_shm(job);
    free(ranks);
    free(endpoints);
    if (first_fail > 0) status = first_fail;
    else if (self_sig) status = 128 + self_sig;
    return status;
}
