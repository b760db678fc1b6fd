/*
 * test_view.c - pvr-view as people and bad clients meet it.
 *
 *  - in a real browser (headless Chromium over its DevTools protocol,
 *    tests/view/cdp_drive.py): the page loads, a mouse drag orbits, a
 *    preset switch changes the picture, and each frame on screen equals a
 *    pvr-render image of the view the server says it rendered (PNG frames,
 *    so within 8-bit error: 1/255); the latencies from input to screen are
 *    logged (the measure). Skipped, saying so, only where Chromium
 *    is not installed;
 *  - bad requests get a 4xx naming the problem; a token is enforced;
 *  - clients that stall mid-request, never read a large frame, or vanish
 *    after asking do not stall the job: a well-behaved client still gets
 *    every frame, each within a bound;
 *  - a distributed job (2 shm ranks, rank 0 serving) gives the image of a
 *    one-process pvr-render within 8-bit and early-termination error.
 * Every server runs in its own process group under a time bound and is
 * ended (SIGTERM, then SIGKILL) by the test; only 127.0.0.1 is used.
 */
#include <criterion/criterion.h>
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#include <cjson/cJSON.h>
#include "pvr/pvr.h"
#include "support/launch.h"

#define VIEW PVR_BUILD_DIR "/bin/pvr-view"
#define RENDER PVR_BUILD_DIR "/bin/pvr-render"
#define RUN PVR_BUILD_DIR "/bin/pvr-run"

static char dir[256];

static void setup(void)
{
    snprintf(dir, sizeof dir, "/tmp/pvr-view-XXXXXX");
    cr_assert(mkdtemp(dir) != NULL);
}

static void teardown(void)
{
    char cmd[512];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0) cr_log_warn("cleanup of %s failed", dir);
}

TestSuite(view, .init = setup, .fini = teardown, .timeout = 150);

static void nap_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}

/* --- the server under test --------------------------------------------------- */

typedef struct srv {
    pid_t pid;
    int port;
    char log[300];
} srv;

/* Starts argv (NULL-terminated) in its own process group, output to a log,
 * and waits (at most 40 s) for the URL it prints. */
static void srv_start(srv *s, char *const argv[])
{
    double t0 = now_ms();
    snprintf(s->log, sizeof s->log, "%s/server.log", dir);
    s->port = 0;
    s->pid = fork();
    cr_assert(s->pid >= 0);
    if (s->pid == 0) {
        int fd = open(s->log, O_WRONLY | O_CREAT | O_TRUNC, 0600);
        setpgid(0, 0);
        if (fd >= 0) {
            dup2(fd, 1);
            dup2(fd, 2);
        }
        execv(argv[0], argv);
        _exit(127);
    }
    setpgid(s->pid, s->pid);
    while (now_ms() - t0 < 40000) {
        char buf[4096];
        FILE *f = fopen(s->log, "r");
        size_t n = f ? fread(buf, 1, sizeof buf - 1, f) : 0;
        const char *u;
        int st;
        if (f) fclose(f);
        buf[n] = 0;
        if ((u = strstr(buf, "http://127.0.0.1:"))) {
            s->port = atoi(u + 17);
            return;
        }
        if (waitpid(s->pid, &st, WNOHANG) == s->pid) {
            s->pid = -1;
            cr_assert_fail("the server exited before serving: %s", buf);
        }
        nap_ms(20);
    }
    cr_assert_fail("the server printed no URL in 40 s");
}

/* Ends the group: SIGTERM, up to 10 s, then SIGKILL. Returns the exit status. */
static int srv_stop(srv *s)
{
    double t0 = now_ms();
    int st = 0;
    if (s->pid <= 0) return -1;
    kill(-s->pid, SIGTERM);
    while (now_ms() - t0 < 10000) {
        if (waitpid(s->pid, &st, WNOHANG) == s->pid) {
            kill(-s->pid, SIGKILL); /* anything left of the group */
            s->pid = -1;
            return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
        }
        nap_ms(20);
    }
    kill(-s->pid, SIGKILL);
    waitpid(s->pid, &st, 0);
    s->pid = -1;
    cr_log_error("the server did not end within 10 s of SIGTERM");
    return -2;
}

/* --- a small HTTP client (bounded) ------------------------------------------------ */

static int connect_to(int port)
{
    struct sockaddr_in a;
    struct timeval tv = {10, 0};
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    cr_assert(fd >= 0);
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((unsigned short)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
    cr_assert_eq(connect(fd, (struct sockaddr *)&a, sizeof a), 0, "connect: %s", strerror(errno));
    return fd;
}

typedef struct resp {
    int code;
    char head[4096];
    unsigned char *body;
    size_t len;
} resp;

/* Sends raw text, reads the whole answer (Connection: close). */
static void http_raw(int port, const char *raw, resp *r)
{
    int fd = connect_to(port);
    size_t cap = 1 << 16, n = 0;
    unsigned char *buf = malloc(cap);
    char *sep;
    ssize_t k;
    cr_assert(buf);
    cr_assert_eq(write(fd, raw, strlen(raw)), (ssize_t)strlen(raw));
    for (;;) {
        if (n == cap) {
            cap *= 2;
            buf = realloc(buf, cap);
            cr_assert(buf);
        }
        k = read(fd, buf + n, cap - n);
        if (k <= 0) break;
        n += (size_t)k;
    }
    close(fd);
    memset(r, 0, sizeof *r);
    r->code = n > 12 && memcmp(buf, "HTTP/1.", 7) == 0 ? atoi((char *)buf + 9) : -1;
    buf = realloc(buf, n + 1);
    buf[n] = 0;
    sep = strstr((char *)buf, "\r\n\r\n");
    if (sep) {
        size_t h = (size_t)(sep - (char *)buf);
        memcpy(r->head, buf, h < sizeof r->head - 1 ? h : sizeof r->head - 1);
        r->len = n - h - 4;
        r->body = malloc(r->len + 1);
        memcpy(r->body, sep + 4, r->len);
        r->body[r->len] = 0;
    }
    free(buf);
}

static void http_get(int port, const char *path, resp *r)
{
    char req[2048];
    snprintf(req, sizeof req, "GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n", path);
    http_raw(port, req, r);
}

static void resp_free(resp *r) { free(r->body); }

/* The value of header name (case as sent) into out. */
static int header(const resp *r, const char *name, char *out, size_t cap)
{
    const char *p = strstr(r->head, name), *e;
    size_t n;
    if (!p) return 0;
    p += strlen(name);
    while (*p == ':' || *p == ' ') p++;
    e = strstr(p, "\r\n");
    n = e ? (size_t)(e - p) : strlen(p);
    if (n >= cap) n = cap - 1;
    memcpy(out, p, n);
    out[n] = 0;
    return 1;
}

/* --- helpers ----------------------------------------------------------------------- */

static pvr_image *load(const char *path)
{
    pvr_image *img = NULL;
    pvr_err e;
    cr_assert_eq(pvr_image_read(path, &img, &e), PVR_OK, "%s", e.msg);
    return img;
}

/* Renders with pvr-render the view a frame's X-Pvr-View JSON describes. */
static pvr_image *render_view(const cJSON *v, const char *vol, const char *name)
{
    char cmd[2048], out[400];
    const cJSON *az = cJSON_GetObjectItem(v, "az"), *el = cJSON_GetObjectItem(v, "el"),
                *zoom = cJSON_GetObjectItem(v, "zoom"), *tf = cJSON_GetObjectItem(v, "tf"),
                *rate = cJSON_GetObjectItem(v, "rate"), *sh = cJSON_GetObjectItem(v, "shading"),
                *w = cJSON_GetObjectItem(v, "w"), *h = cJSON_GetObjectItem(v, "h");
    cr_assert(az && el && zoom && cJSON_IsString(tf) && rate && cJSON_IsString(sh) && w && h, "view lacks a field");
    snprintf(out, sizeof out, "%s/%s", dir, name);
    snprintf(cmd, sizeof cmd,
             "timeout 60 %s %s --azimuth %.3f --elevation %.3f --zoom %.4f --tf %s --rate %g --shading %s"
             " --size %dx%d -q -o %s",
             RENDER, vol, az->valuedouble, el->valuedouble, zoom->valuedouble, tf->valuestring, rate->valuedouble,
             sh->valuestring, w->valueint, h->valueint, out);
    cr_assert_eq(system(cmd), 0, "%s", cmd);
    return load(out);
}

static const char *find_chromium(void)
{
    static const char *const c[] = {"/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome", NULL};
    int i;
    for (i = 0; c[i]; i++)
        if (access(c[i], X_OK) == 0) return c[i];
    return NULL;
}

/* --- tests -------------------------------------------------------------------------- */

Test(view, browser_orbit_and_preset_match_pvr_render)
{
    const char *chromium = find_chromium();
    char *argv[] = {VIEW, "--port", "0", "--size", "192x160", "builtin:head", NULL};
    char url[128], shot[400];
    srv s;
    pvrt_result r;
    cJSON *js;
    int k;
    if (!chromium) {
        cr_skip_test("no Chromium (install Debian's chromium: make deps); the browser test cannot run");
        return;
    }
    srv_start(&s, argv);
    snprintf(url, sizeof url, "http://127.0.0.1:%d/?fmt=png", s.port);
    {
        char *dargv[] = {"python3", PVR_SOURCE_DIR "/tests/view/cdp_drive.py", (char *)chromium, url, dir, NULL};
        cr_assert_eq(pvrt_run(dargv, NULL, 120000, &r), 0);
    }
    srv_stop(&s);
    cr_assert(!r.timed_out && r.exit_code == 0, "the browser run failed (exit %d%s): %s", r.exit_code,
              r.timed_out ? ", timed out" : "", r.out);
    {
        const char *j = strchr(r.out, '{');
        cr_assert(j, "no JSON from the driver: %s", r.out);
        js = cJSON_Parse(j);
        cr_assert(js, "bad JSON from the driver: %s", r.out);
    }
    cr_log_info("browser run: %s", r.out);
    pvrt_result_free(&r);
    {
        /* the picture changed with the drag, and again with the preset */
        pvr_image *a, *b;
        for (k = 0; k < 2; k++) {
            snprintf(shot, sizeof shot, "%s/shot%d.png", dir, k);
            a = load(shot);
            snprintf(shot, sizeof shot, "%s/shot%d.png", dir, k + 1);
            b = load(shot);
            cr_expect_gt(pvr_image_max_abs_diff(a, b), 0.2, "shot %d and %d are alike: the view did not change", k,
                         k + 1);
            pvr_image_destroy(a);
            pvr_image_destroy(b);
        }
    }
    {
        const cJSON *v0 = cJSON_GetObjectItem(js, "view0"), *v1 = cJSON_GetObjectItem(js, "view1"),
                    *v2 = cJSON_GetObjectItem(js, "view2");
        cr_assert(v0 && v1 && v2);
        cr_expect(cJSON_GetObjectItem(v1, "az")->valuedouble != 0, "the drag did not turn the view");
        cr_expect_str_eq(cJSON_GetObjectItem(v2, "tf")->valuestring, "ct-bone");
        for (k = 0; k < 3; k++) {
            const cJSON *v = k == 0 ? v0 : k == 1 ? v1 : v2;
            char nm[32];
            pvr_image *ref, *got;
            double d;
            snprintf(nm, sizeof nm, "ref%d.png", k);
            ref = render_view(v, "builtin:head", nm);
            snprintf(shot, sizeof shot, "%s/shot%d.png", dir, k);
            got = load(shot);
            cr_assert_eq(pvr_image_width(got), pvr_image_width(ref), "shot %d is %dx%d", k, pvr_image_width(got),
                         pvr_image_height(got));
            cr_assert_eq(pvr_image_height(got), pvr_image_height(ref));
            d = pvr_image_max_abs_diff(got, ref);
            cr_expect_leq(d, 1.0 / 255 + 1e-6, "shot %d differs from pvr-render's image of its view by %g", k, d);
        }
    }
    {
        /* the measure: latency from input to frame on screen */
        const cJSON *l = cJSON_GetObjectItem(js, "lat_drag"), *e;
        double sum = 0, mx = 0;
        int n = 0;
        cJSON_ArrayForEach(e, l) {
            sum += e->valuedouble;
            if (e->valuedouble > mx) mx = e->valuedouble;
            n++;
        }
        cr_expect_gt(n, 1, "a drag gave only %d frame(s)", n);
        cr_log_info("event-to-screen latency while dragging (192x160 frames at half size, 1 process): mean %.1f ms,"
                    " max %.1f ms over %d frames",
                    n ? sum / n : 0, mx, n);
        cr_expect_eq(cJSON_GetObjectItem(js, "errors")->valueint, 0, "the page saw failed frames");
    }
    cJSON_Delete(js);
}

Test(view, bad_requests_get_4xx_with_a_reason)
{
    char *argv[] = {VIEW, "--port", "0", "--size", "64x64", "builtin:head", NULL};
    static const struct {
        const char *path;
        int code;
        const char *needle;
    } cases[] = {
        {"/render?az=abc", 400, "az"},
        {"/render?el=95", 400, "el"},
        {"/render?zoom=0", 400, "zoom"},
        {"/render?w=5", 400, "w="},
        {"/render?w=100000", 400, "w="},
        {"/render?h=1.5", 400, "h="},
        {"/render?rate=-1", 400, "rate"},
        {"/render?shading=toon", 400, "shading"},
        {"/render?fmt=tiff", 400, "fmt"},
        {"/render?bricks=2", 400, "bricks"},
        {"/render?tf=%25s%25n", 400, "tf='%s%n'"},
        {"/render?ramp=0,0,1", 400, "ramp"},
        {"/render?ramp=0,0,2,1", 400, "ramp"},
        {"/render?ramp=0,0,x,1", 400, "ramp"},
        {"/tf?name=nope", 400, "name"},
        {"/tf", 400, "name"},
        {"/etc/passwd", 404, "no such page"},
        {"/../../x", 404, "no such page"},
    };
    srv s;
    size_t i;
    resp r;
    srv_start(&s, argv);
    for (i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        http_get(s.port, cases[i].path, &r);
        cr_expect_eq(r.code, cases[i].code, "%s: got %d", cases[i].path, r.code);
        cr_expect(r.body && strstr((char *)r.body, cases[i].needle), "%s: reason '%s' lacks '%s'", cases[i].path,
                  r.body ? (char *)r.body : "", cases[i].needle);
        resp_free(&r);
    }
    http_raw(s.port, "POST /render HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\nConnection: close\r\n\r\nabc", &r);
    cr_expect_eq(r.code, 405, "POST: %d", r.code);
    resp_free(&r);
    http_raw(s.port, "THIS IS NOT HTTP\r\n\r\n", &r);
    cr_expect(r.code >= 400 && r.code < 500, "garbage: %d", r.code);
    resp_free(&r);
    {
        /* a header far larger than a request needs */
        size_t n = 200000;
        char *big = malloc(n + 100);
        cr_assert(big);
        strcpy(big, "GET / HTTP/1.1\r\nX-Big: ");
        memset(big + strlen(big), 'a', n);
        strcpy(big + 24 + n, "\r\n\r\n");
        http_raw(s.port, big, &r);
        free(big);
        cr_expect(r.code == 431 || r.code == 413 || r.code == 400 || r.code == -1, "huge header: %d", r.code);
        resp_free(&r);
    }
    /* still serving good requests */
    http_get(s.port, "/render?az=10", &r);
    cr_expect_eq(r.code, 200);
    cr_expect(r.len > 100 && r.body[0] == 0xff && r.body[1] == 0xd8, "not a JPEG");
    resp_free(&r);
    cr_expect_eq(srv_stop(&s), 0, "pvr-view should exit 0 on SIGTERM");
}

Test(view, token_is_enforced)
{
    char *argv[] = {VIEW, "--port", "0", "--size", "64x64", "--token", "0123456789abcdef", "builtin:head", NULL};
    srv s;
    resp r;
    srv_start(&s, argv);
    http_get(s.port, "/", &r);
    cr_expect_eq(r.code, 403);
    cr_expect(r.body && strstr((char *)r.body, "token"));
    resp_free(&r);
    http_get(s.port, "/render?token=0123456789abcdee", &r);
    cr_expect_eq(r.code, 403);
    resp_free(&r);
    http_get(s.port, "/info?token=0123456789abcdef", &r);
    cr_expect_eq(r.code, 200);
    cr_expect(r.body && strstr((char *)r.body, "\"presets\""));
    resp_free(&r);
    srv_stop(&s);
    /* a bind address that is not one is refused by name */
    {
        char *a2[] = {VIEW, "--port", "0", "--bind", "256.1.1.1", "builtin:head", NULL};
        pvrt_result pr;
        cr_assert_eq(pvrt_run(a2, NULL, 20000, &pr), 0);
        cr_expect(pr.exit_code == 2 && strstr(pr.out, "--bind"), "%s", pr.out);
        pvrt_result_free(&pr);
    }
}

/* Stalled, non-reading and vanished clients while a good one orbits. */
Test(view, slow_and_vanished_clients_do_not_stall_the_job)
{
    char *argv[] = {VIEW, "--port", "0", "--size", "128x128", "builtin:head", NULL};
    enum { NSTALL = 6, NSLOW = 4, NGONE = 6 };
    int stall[NSTALL], slow[NSLOW], i;
    srv s;
    resp r;
    double t0;
    srv_start(&s, argv);
    /* half a request line, then silence */
    for (i = 0; i < NSTALL; i++) {
        stall[i] = connect_to(s.port);
        cr_assert_eq(write(stall[i], "GET /render?az=", 15), 15);
    }
    /* large PNG frames asked for, never read */
    for (i = 0; i < NSLOW; i++) {
        char req[256];
        int rcv = 1024;
        slow[i] = connect_to(s.port);
        setsockopt(slow[i], SOL_SOCKET, SO_RCVBUF, &rcv, sizeof rcv);
        snprintf(req, sizeof req, "GET /render?w=1024&h=1024&fmt=png&az=%d HTTP/1.1\r\nHost: x\r\n\r\n", 100 + i);
        cr_assert_eq(write(slow[i], req, strlen(req)), (ssize_t)strlen(req));
    }
    /* ask and go */
    for (i = 0; i < NGONE; i++) {
        char req[256];
        int fd = connect_to(s.port);
        snprintf(req, sizeof req, "GET /render?az=%d HTTP/1.1\r\nHost: x\r\n\r\n", 200 + i);
        cr_assert_eq(write(fd, req, strlen(req)), (ssize_t)strlen(req));
        close(fd);
    }
    /* the good client: every frame, each within 10 s, the view it asked */
    for (i = 0; i < 8; i++) {
        char path[128], v[2100];
        double t1 = now_ms();
        snprintf(path, sizeof path, "/render?az=%d&w=96&h=96", 10 * i);
        http_get(s.port, path, &r);
        cr_expect_eq(r.code, 200, "frame %d: %d", i, r.code);
        cr_expect_lt(now_ms() - t1, 10000, "frame %d took %.0f ms", i, now_ms() - t1);
        cr_expect(header(&r, "X-Pvr-View", v, sizeof v) && strstr(v, "\"w\":96"), "frame %d view: %s", i, v);
        resp_free(&r);
    }
    t0 = now_ms();
    http_get(s.port, "/info", &r);
    cr_expect_eq(r.code, 200);
    cr_expect_lt(now_ms() - t0, 5000);
    resp_free(&r);
    for (i = 0; i < NSTALL; i++) close(stall[i]);
    for (i = 0; i < NSLOW; i++) close(slow[i]);
    cr_expect_eq(srv_stop(&s), 0, "pvr-view should exit 0 on SIGTERM");
}

/* Rank 0 of a 2-rank shm job serves; its frame is pvr-render's image. */
Test(view, distributed_job_serves_the_same_image)
{
    char *argv[] = {RUN, "-n", "2", "-t", "shm", "--", VIEW, "--transport", "shm", "--port", "0", "--size", "96x80",
                    "builtin:head", NULL};
    char p[400], v[2100];
    srv s;
    resp r;
    pvr_image *got, *ref;
    cJSON *vj;
    FILE *f;
    srv_start(&s, argv);
    http_get(s.port, "/render?az=40&el=15&tf=ct-skin&fmt=png", &r);
    cr_assert_eq(r.code, 200, "%d: %s", r.code, r.body ? (char *)r.body : "");
    cr_assert(header(&r, "X-Pvr-View", v, sizeof v));
    {
        char t[400];
        cr_assert(header(&r, "X-Pvr-Timing", t, sizeof t));
        cr_expect(strstr(t, "\"ranks\":2"), "%s", t);
    }
    snprintf(p, sizeof p, "%s/dist.png", dir);
    f = fopen(p, "wb");
    cr_assert(f);
    cr_assert_eq(fwrite(r.body, 1, r.len, f), r.len);
    fclose(f);
    {
        /* the same view with each rank's tint: rank 1's green shows */
        resp rb;
        char pb[400];
        pvr_image *a, *b;
        const float *pa, *pq;
        int i, greener = 0;
        http_get(s.port, "/render?az=40&el=15&tf=ct-skin&fmt=png&bricks=1", &rb);
        cr_assert_eq(rb.code, 200);
        snprintf(pb, sizeof pb, "%s/bricks.png", dir);
        f = fopen(pb, "wb");
        cr_assert(f);
        cr_assert_eq(fwrite(rb.body, 1, rb.len, f), rb.len);
        fclose(f);
        resp_free(&rb);
        a = load(p);
        b = load(pb);
        pa = pvr_image_cpixels(a);
        pq = pvr_image_cpixels(b);
        for (i = 0; i < 96 * 80; i++)
            greener += pq[4 * i + 1] > pq[4 * i] + 0.05f && pa[4 * i + 1] < pa[4 * i];
        cr_expect_gt(greener, 20, "rank 1's green tint on %d pixels only", greener);
        pvr_image_destroy(a);
        pvr_image_destroy(b);
    }
    resp_free(&r);
    {
        /* pvr-run says 128 + 15 for the signal it got; the ranks must have
         * ended by themselves, without an error */
        int rc = srv_stop(&s);
        char log[8192];
        FILE *lf = fopen(s.log, "r");
        size_t n = lf ? fread(log, 1, sizeof log - 1, lf) : 0;
        if (lf) fclose(lf);
        log[n] = 0;
        cr_expect(rc == 0 || rc == 143, "pvr-run: %d", rc);
        cr_expect(!strstr(log, "exited with status") && !strstr(log, "killed by signal"), "%s", log);
    }
    vj = cJSON_Parse(v);
    cr_assert(vj, "%s", v);
    ref = render_view(vj, "builtin:head", "dref.png");
    cJSON_Delete(vj);
    got = load(p);
    /* early termination per brick moves pixels by up to 1 - ert = 0.01 */
    cr_expect_leq(pvr_image_max_abs_diff(got, ref), 0.01 + 1.0 / 255, "%g", pvr_image_max_abs_diff(got, ref));
    pvr_image_destroy(got);
    pvr_image_destroy(ref);
}
