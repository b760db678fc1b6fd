#!/usr/bin/python3
"""pvr against VTK's vtkFixedPointVolumeRayCastMapper (9.1, Debian's
python3-vtk9; the version run is printed and kept in the CSV) on one
machine, in one run, interleaved (make bench-peers; scripts/bench-peers.sh
calls this).

The scene (issue 10): Marschner-Lobb 256^3 quantized to uint8 (pvr reads
builtin:ml:256:uint8, VTK a raw copy of the same bytes that pvr's own
library writes, checked by sha256 and against an independent numpy
recomputation), 512x512, the 'transparent' preset as a ParaView JSON file on
the uint8 scale (scripts/peers/tf_transparent_uint8.json, read by both),
Phong shading with pvr's default lighting, half-voxel steps (--rate 2), the
default orbit camera, 1 and 2 threads.

Before timing, check renders compare the two images (scripts/peers/compare.py):
the ML scene with and without shading, and the CT head from an oblique,
asymmetric view (azimuth 30, elevation 20) that would show any mirrored or
rotated camera. Side-by-side pictures go to OUT/check_*.png.

Timing, per round and thread count, pvr then VTK (VTK first on odd rounds):
  pvr  pvr-render --frames R --orbit 0 --json: the 'render' phase (median of
       the R frames, the first of which also builds pvr's gradient cache);
  VTK  vtk_render.py under xvfb-run: one warm-up Render() (VTK builds its
       encoded normals there), then R timed renWin.Render() calls, median.
Each process is run under /usr/bin/time for its peak RSS and wall time, after
waiting (PEERS_QUIET_WAIT, default at most 60 s) for the machine to be idle
(busy below PEERS_QUIET = 0.3 cores); the CPU the rest of the machine used
during each run is recorded all the same.
Best and median over the rounds go to OUT/vtk.csv (every run to
OUT/vtk_runs.csv) and are printed.
"""
import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
PY = sys.executable


def cpu_busy_s():
    """Busy CPU seconds of the whole machine so far (/proc/stat, all cores)."""
    with open("/proc/stat") as fh:
        f = [int(x) for x in fh.readline().split()[1:]]
    return (sum(f[:8]) - f[3] - f[4]) / os.sysconf("SC_CLK_TCK")  # minus idle, iowait


def wait_quiet(max_cores, max_wait):
    """Waits (up to max_wait s) until the machine is idle: the busy CPU over
    a 2 s window below max_cores cores. Returns the seconds waited."""
    t0 = time.monotonic()
    while True:
        b0 = cpu_busy_s()
        time.sleep(2.0)
        if (cpu_busy_s() - b0) / 2.0 < max_cores or time.monotonic() - t0 >= max_wait:
            return time.monotonic() - t0


def run(cmd, xvfb=False, info=None):
    """Runs cmd under /usr/bin/time; returns (stdout, peak RSS KB, wall s).
    info, a dict, gets other_cpu_s: the CPU seconds the rest of the machine
    used meanwhile (busy time of all cores minus the command's user + sys),
    how much the run had to share the cores."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as tf:
        full = ["/usr/bin/time", "-f", "%M %e %U %S", "-o", tf.name] + cmd
        if xvfb:
            full = ["xvfb-run", "-a", "-s", "-screen 0 1024x768x24"] + full
        b0 = cpu_busy_s()
        p = subprocess.run(full, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        b1 = cpu_busy_s()
        if p.returncode != 0:
            sys.exit("bench_vtk: %s failed (exit %d):\n%s" % (" ".join(cmd), p.returncode, p.stderr[-2000:]))
        rss, wall, us, ss = tf.read().split()[-4:]
    if info is not None:
        info["other_cpu_s"] = max(0.0, b1 - b0 - float(us) - float(ss))
    return p.stdout, int(rss), float(wall)


def last_json(text):
    for line in reversed(text.strip().splitlines()):
        line = line.strip()
        if line.startswith("{"):
            return json.loads(line)
    sys.exit("bench_vtk: no JSON in output:\n" + text[-2000:])


def dump(build, spec, out):
    p = subprocess.run([PY, os.path.join(HERE, "volume.py"), "--lib", os.path.join(build, "lib", "libpvr.so"),
                        "--spec", spec, "--out", out], stdout=subprocess.PIPE, text=True, check=True)
    return json.loads(p.stdout)


def geometry_args(v):
    # "--x=VALUE": a value starting with '-' would read as an option
    return ["--raw=" + v["file"], "--dims=" + ",".join(str(d) for d in v["dims"]), "--type=" + v["type"],
            "--spacing=" + ",".join(repr(s) for s in v["spacing"]),
            "--origin=" + ",".join(repr(o) for o in v["origin"])]


def main():
    ap = argparse.ArgumentParser(description="pvr vs VTK FixedPoint, interleaved")
    ap.add_argument("--build", default="build")
    ap.add_argument("--rounds", type=int, default=int(os.environ.get("PEERS_ROUNDS", "4")))
    ap.add_argument("--repeat", type=int, default=int(os.environ.get("PEERS_REPEAT", "3")),
                    help="renders timed per process")
    ap.add_argument("--threads", default=os.environ.get("PEERS_THREADS", "1,2"))
    ap.add_argument("--n", type=int, default=int(os.environ.get("PEERS_N", "256")), help="ML volume edge")
    ap.add_argument("--quiet", type=float, default=float(os.environ.get("PEERS_QUIET", "0.3")),
                    help="before each timed run wait until the machine's busy CPU is below this many cores")
    ap.add_argument("--quiet-wait", type=float, default=float(os.environ.get("PEERS_QUIET_WAIT", "60")),
                    help="... but at most this many seconds (0: never wait)")
    a = ap.parse_args()
    out = os.path.join(a.build, "peers")
    os.makedirs(out, exist_ok=True)
    render = os.path.join(a.build, "bin", "pvr-render")
    vtkr = os.path.join(HERE, "vtk_render.py")
    tf_ml = os.path.join(HERE, "tf_transparent_uint8.json")
    tf_head = os.path.join(HERE, "tf_head_opaque.json")
    threads = [int(t) for t in a.threads.split(",")]
    spec = "builtin:ml:%d:uint8" % a.n
    with open("/proc/loadavg") as fh:
        load = fh.read().split()[:3]
    print("machine: %d cores, load average %s (other work on the machine shows up in the times)"
          % (os.cpu_count(), " ".join(load)))

    # --- the same bytes ------------------------------------------------------
    vol = dump(a.build, spec, os.path.join(out, "ml%d_uint8.raw" % a.n))
    print("volume %s: %d bytes, sha256 %s; numpy recomputation %s (%d voxels differ)"
          % (spec, vol["bytes"], vol["sha256"][:16], "identical" if vol["numpy_identical"] else "DIFFERS",
             vol["numpy_voxels_differing"]))
    small = dump(a.build, "builtin:ml:8:uint8", os.path.join(out, "ml8_uint8.raw"))
    head = dump(a.build, "builtin:head", os.path.join(out, "head_int16.raw"))

    # --- check renders: camera, TF, shading ----------------------------------
    checks = []
    scenes = [("ml-phong", spec, vol, tf_ml, "phong", 0, 0), ("ml-none", spec, vol, tf_ml, "none", 0, 0),
              ("head-phong", "builtin:head", head, tf_head, "phong", 30, 20),
              ("head-none", "builtin:head", head, tf_head, "none", 30, 20)]
    for label, pspec, v, tf, shading, az, el in scenes:
        pp, vp = os.path.join(out, "pvr_%s.png" % label), os.path.join(out, "vtk_%s.png" % label)
        view = ["--azimuth", str(az), "--elevation", str(el), "--rate", "2", "--shading", shading]
        run([render, pspec, "--tf", tf, "-q", "-o", pp] + view)
        vo, _, _ = run([PY, vtkr, "--tf", tf, "--repeat", "0", "--png", vp] + geometry_args(v) + view, xvfb=True)
        if last_json(vo)["sha256"] != v["sha256"]:
            sys.exit("bench_vtk: VTK holds other bytes than pvr for %s" % pspec)
        cp = subprocess.run([PY, os.path.join(HERE, "compare.py"), pp, vp, os.path.join(out, "check_%s.png" % label),
                             label], stdout=subprocess.PIPE, text=True, check=True)
        c = json.loads(cp.stdout)
        checks.append(c)
        print("check %-10s coverage IoU %.4f  bbox pvr %s vtk %s  centroid shift %.2f px  RMSE %5.2f/255"
              "  mean %.1f vs %.1f  corr %.4f" % (label, c["coverage_iou"], c["bbox_pvr"], c["bbox_vtk"],
                                                  c["centroid_shift_px"], c["rmse"], c["mean_pvr"], c["mean_vtk"],
                                                  c["corr"]))
        if c["coverage_iou"] < 0.95 or c["centroid_shift_px"] > 2:
            print("WARNING: %s: the two renderers frame the volume differently (camera mismatch?); see %s"
                  % (label, os.path.join(out, "check_%s.png" % label)))
    with open(os.path.join(out, "vtk_check.json"), "w") as fh:
        json.dump(checks, fh, indent=1)

    # --- timing, interleaved -------------------------------------------------
    base = ["--tf", tf_ml, "--rate", "2", "--shading", "phong"]
    runs = []
    vtk_version = set()
    for r in range(a.rounds):
        for t in threads:
            def one_pvr():
                info = {}
                so, rss, wall = run([render, spec, "--frames", str(a.repeat), "--orbit", "0", "--json",
                                     "--threads", str(t), "-o", os.path.join(out, "pvr_bench.png")] + base, info=info)
                js = last_json(so)
                if js["counters"]["rays_terminated"] != 0:
                    sys.exit("bench_vtk: %d rays terminated early: the TF is not transparent enough"
                             % js["counters"]["rays_terminated"])
                runs.append({"round": r, "threads": t, "peer": "pvr", "render_ms": 1e3 * js["phases"]["render"],
                             "rss_mb": rss / 1024.0, "wall_s": wall, "samples": js["counters"]["samples"],
                             "other_cpu_s": info["other_cpu_s"]})

            def one_vtk():
                info = {}
                so, rss, wall = run([PY, vtkr, "--threads", str(t), "--repeat", str(a.repeat)] + base +
                                    geometry_args(vol), xvfb=True, info=info)
                js = last_json(so)
                if js["threads"] != t:
                    sys.exit("bench_vtk: VTK mapper runs %d threads, asked %d" % (js["threads"], t))
                vtk_version.add(js["vtk"])
                runs.append({"round": r, "threads": t, "peer": "vtk", "render_ms": 1e3 * js["median_s"],
                             "rss_mb": rss / 1024.0, "wall_s": wall, "samples": "",
                             "other_cpu_s": info["other_cpu_s"]})

            for f in ((one_pvr, one_vtk) if r % 2 == 0 else (one_vtk, one_pvr)):
                waited = wait_quiet(a.quiet, a.quiet_wait) if a.quiet_wait > 0 else 0.0
                f()
                x = runs[-1]
                x["waited_s"] = round(waited, 1)
                print("round %d  %d thread%s  %-3s render %8.1f ms  wall %6.2f s  peak RSS %6.1f MB"
                      "  (others used %.1f CPU s meanwhile; waited %.0f s for quiet)"
                      % (r, t, "s" if t > 1 else " ", x["peer"], x["render_ms"], x["wall_s"], x["rss_mb"],
                         x["other_cpu_s"], waited), flush=True)

    # baseline RSS: the same programs on an 8^3 volume
    _, pvr_base, _ = run([render, "builtin:ml:8:uint8", "-q", "-o", os.path.join(out, "pvr_small.png")] + base)
    vo, vtk_base, _ = run([PY, vtkr, "--repeat", "1"] + base + geometry_args(small), xvfb=True)

    with open(os.path.join(out, "vtk_runs.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["round", "threads", "peer", "render_ms", "rss_mb", "wall_s", "samples",
                                           "other_cpu_s", "waited_s"])
        w.writeheader()
        w.writerows(runs)

    rows = []
    for t in threads:
        p = [x for x in runs if x["threads"] == t and x["peer"] == "pvr"]
        v = [x for x in runs if x["threads"] == t and x["peer"] == "vtk"]
        pb, pm = min(x["render_ms"] for x in p), statistics.median(x["render_ms"] for x in p)
        vb, vm = min(x["render_ms"] for x in v), statistics.median(x["render_ms"] for x in v)
        rows.append({"threads": t, "pvr_best_ms": round(pb, 1), "pvr_median_ms": round(pm, 1),
                     "vtk_best_ms": round(vb, 1), "vtk_median_ms": round(vm, 1),
                     "ratio_best": round(pb / vb, 3), "ratio_median": round(pm / vm, 3),
                     "pvr_wall_s": round(statistics.median(x["wall_s"] for x in p), 2),
                     "vtk_wall_s": round(statistics.median(x["wall_s"] for x in v), 2),
                     "pvr_rss_mb": round(max(x["rss_mb"] for x in p), 1),
                     "vtk_rss_mb": round(max(x["rss_mb"] for x in v), 1),
                     "pvr_rss_8cube_mb": round(pvr_base / 1024.0, 1), "vtk_rss_8cube_mb": round(vtk_base / 1024.0, 1),
                     "other_cpu_s_pvr": round(sum(x["other_cpu_s"] for x in p), 1),
                     "other_cpu_s_vtk": round(sum(x["other_cpu_s"] for x in v), 1),
                     "rounds": a.rounds, "renders_per_process": a.repeat,
                     "vtk_version": " ".join(sorted(vtk_version))})
    with open(os.path.join(out, "vtk.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)

    print()
    print("%s -> 512x512, transparent TF, phong, rate 2; best / median of %d rounds, %d renders each"
          % (spec, a.rounds, a.repeat))
    print("threads | pvr ms best  median | VTK ms best  median | pvr/VTK best  median | wall s pvr  VTK"
          " | peak RSS MB pvr  VTK (8^3: pvr  VTK)")
    for x in rows:
        print("%7d | %11.1f %7.1f | %11.1f %7.1f | %12.3f %7.3f | %10.2f %4.2f | %15.1f %4.1f (%9.1f %4.1f)"
              % (x["threads"], x["pvr_best_ms"], x["pvr_median_ms"], x["vtk_best_ms"], x["vtk_median_ms"],
                 x["ratio_best"], x["ratio_median"], x["pvr_wall_s"], x["vtk_wall_s"], x["pvr_rss_mb"],
                 x["vtk_rss_mb"], x["pvr_rss_8cube_mb"], x["vtk_rss_8cube_mb"]))
    for x in rows:
        print("  %d thread%s: the rest of the machine used %.1f CPU s during the pvr runs, %.1f during VTK's"
              % (x["threads"], "s" if x["threads"] > 1 else "", x["other_cpu_s_pvr"], x["other_cpu_s_vtk"]))
    print("CSV: %s (table), %s (every run); check images %s/check_*.png"
          % (os.path.join(out, "vtk.csv"), os.path.join(out, "vtk_runs.csv"), out))


if __name__ == "__main__":
    main()
