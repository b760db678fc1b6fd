#!/usr/bin/env python3
"""cdp_drive.py - drives headless Chromium over its DevTools protocol (the
--remote-debugging-pipe transport: JSON messages ending in NUL on fds 3
and 4, so no WebSocket library is needed) through a pvr-view page, as a
person would: load it, orbit with the mouse, switch a preset.

usage: cdp_drive.py CHROMIUM URL OUTDIR

Writes OUTDIR/shot0.png (first frame), shot1.png (after the drag),
shot2.png (after the preset switch): screenshots of the <img> element at
one device pixel per image pixel. Prints one JSON object: each shot's view
(what the server says it rendered) and the latencies from each input event
to its frame on screen, measured in the page. Exits 1 on any failure, with
the reason on stderr. Every wait is bounded; Chromium is killed at the end.
"""
import base64
import json
import os
import select
import shutil
import subprocess
import sys
import tempfile
import time


class Cdp:
    def __init__(self, chromium, logf):
        self.prof = tempfile.mkdtemp(prefix="pvr-chromium-")
        r3, w3 = os.pipe()  # we write, Chromium reads on fd 3
        r4, w4 = os.pipe()  # Chromium writes on fd 4, we read

        def fds():
            os.dup2(r3, 3)
            os.dup2(w4, 4)

        self.proc = subprocess.Popen(
            [chromium, "--headless=new", "--remote-debugging-pipe", "--no-sandbox", "--disable-gpu",
             "--no-first-run", "--no-default-browser-check", "--disable-extensions",
             "--force-color-profile=srgb", "--hide-scrollbars", "--window-size=1000,1000",
             "--user-data-dir=" + self.prof, "about:blank"],
            stdin=subprocess.DEVNULL, stdout=logf, stderr=logf, pass_fds=(3, 4), preexec_fn=fds,
            start_new_session=True)
        os.close(r3)
        os.close(w4)
        self.wfd, self.rfd = w3, r4
        self.buf = b""
        self.next_id = 0
        self.session = None

    def close(self):
        try:
            os.killpg(self.proc.pid, 9)
        except OSError:
            pass
        try:
            self.proc.wait(timeout=10)
        except Exception:
            pass
        for fd in (self.wfd, self.rfd):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self.prof, ignore_errors=True)

    def call(self, method, params=None, timeout=20.0, session=True):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session and self.session:
            msg["sessionId"] = self.session
        data = json.dumps(msg).encode() + b"\0"
        while data:
            n = os.write(self.wfd, data)
            data = data[n:]
        end = time.time() + timeout
        while True:
            while b"\0" in self.buf:
                raw, self.buf = self.buf.split(b"\0", 1)
                m = json.loads(raw)
                if m.get("id") == self.next_id:
                    if "error" in m:
                        raise RuntimeError("%s: %s" % (method, m["error"]))
                    return m.get("result", {})
            left = end - time.time()
            if left <= 0:
                raise RuntimeError("%s: no answer in %.0f s" % (method, timeout))
            r, _, _ = select.select([self.rfd], [], [], left)
            if r:
                chunk = os.read(self.rfd, 1 << 20)
                if not chunk:
                    raise RuntimeError("Chromium closed the pipe (see its log)")
                self.buf += chunk

    def js(self, expr, timeout=20.0):
        r = self.call("Runtime.evaluate", {"expression": expr, "returnByValue": True, "awaitPromise": True},
                      timeout=timeout)
        if "exceptionDetails" in r:
            raise RuntimeError("page script failed: %s" % json.dumps(r["exceptionDetails"])[:400])
        return r.get("result", {}).get("value")


def wait_for(cdp, cond, what, timeout=60.0):
    end = time.time() + timeout
    while time.time() < end:
        v = cdp.js(cond)
        if v:
            return v
        time.sleep(0.05)
    st = cdp.js("JSON.stringify(window.pvr?{frames:pvr.frames,busy:pvr.busy,errors:pvr.errors}:null)"
                "+' '+document.getElementById('err').textContent")
    raise RuntimeError("timed out waiting for %s (page: %s)" % (what, st))


IDLE = "window.pvr && pvr.frames >= %d && !pvr.busy && pvr.last && !pvr.last.half"


def shot(cdp, path):
    r = cdp.js("(()=>{const b=document.getElementById('v').getBoundingClientRect();"
               "return [b.left+window.scrollX,b.top+window.scrollY,b.width,b.height];})()")
    res = cdp.call("Page.captureScreenshot", {"format": "png", "clip": {
        "x": r[0], "y": r[1], "width": r[2], "height": r[3], "scale": 1}})
    with open(path, "wb") as f:
        f.write(base64.b64decode(res["data"]))
    return r


def main():
    if len(sys.argv) != 4:
        print(__doc__, file=sys.stderr)
        return 2
    chromium, url, outdir = sys.argv[1:]
    logf = open(os.path.join(outdir, "chromium.log"), "wb")
    cdp = Cdp(chromium, logf)
    out = {}
    try:
        t = cdp.call("Target.createTarget", {"url": "about:blank"}, session=False)
        a = cdp.call("Target.attachToTarget", {"targetId": t["targetId"], "flatten": True}, session=False)
        cdp.session = a["sessionId"]
        cdp.call("Page.enable")
        cdp.call("Runtime.enable")
        cdp.call("Emulation.setDeviceMetricsOverride",
                 {"width": 1000, "height": 1000, "deviceScaleFactor": 1, "mobile": False})
        cdp.call("Page.navigate", {"url": url})
        wait_for(cdp, IDLE % 1, "the first frame")
        out["view0"] = cdp.js("pvr.last.view")
        shot(cdp, os.path.join(outdir, "shot0.png"))
        n0 = cdp.js("pvr.frames")
        # orbit: press in the image, move in 24 steps, release
        r = cdp.js("(()=>{const b=document.getElementById('v').getBoundingClientRect();"
                   "return [b.left+b.width/2,b.top+b.height/2];})()")
        x, y = r
        cdp.call("Input.dispatchMouseEvent", {"type": "mousePressed", "x": x, "y": y, "button": "left",
                                              "buttons": 1, "clickCount": 1})
        for k in range(1, 25):
            cdp.call("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x + 3 * k, "y": y + k,
                                                  "button": "left", "buttons": 1})
            time.sleep(0.03)
        cdp.call("Input.dispatchMouseEvent", {"type": "mouseReleased", "x": x + 72, "y": y + 24,
                                              "button": "left", "buttons": 0, "clickCount": 1})
        wait_for(cdp, IDLE % (n0 + 1), "the frame after the drag")
        out["drag_frames"] = cdp.js("pvr.frames") - n0
        out["view1"] = cdp.js("pvr.last.view")
        shot(cdp, os.path.join(outdir, "shot1.png"))
        out["lat_drag"] = cdp.js("pvr.lat.slice(%d)" % n0)
        # a preset from the menu
        n1 = cdp.js("pvr.frames")
        cdp.js("(()=>{const s=document.getElementById('tf');s.value='ct-bone';"
               "s.dispatchEvent(new Event('change'));return 1;})()")
        wait_for(cdp, IDLE % (n1 + 1) + " && pvr.last.view.tf==='ct-bone'", "the frame after the preset switch")
        out["view2"] = cdp.js("pvr.last.view")
        shot(cdp, os.path.join(outdir, "shot2.png"))
        out["lat_preset"] = cdp.js("pvr.lat.slice(%d)" % n1)
        out["timing"] = cdp.js("pvr.last.timing")
        out["errors"] = cdp.js("pvr.errors")
        out["stats_text"] = cdp.js("document.getElementById('t').textContent")
    except Exception as e:  # noqa: BLE001 - any failure is reported, then Chromium goes
        print("cdp_drive: %s" % e, file=sys.stderr)
        cdp.close()
        return 1
    cdp.close()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
