"""The live view in a real browser: `bodyschema serve --viewer` on free loopback ports, a
simulated set streamed through a Calibration session and a Servo step, then rerun's web viewer (served by the
binary itself) opened in headless Chromium through chromedriver, on SwiftShader's software GL.
The test reads the viewer's own state through its page handle (the WebHandle rerun's
index.html starts, caught as it starts): a recording is open, it is the server's, its `frame`
timeline spans the session's frames, and the app has not panicked. A screenshot is kept for
people (`--screenshot FILE`).

Run by `make test` (service/tests/python_client.rs):
    .venv-python/bin/python tests/python/test_viewer.py [--server BIN] [--screenshot FILE]
Needs Debian's `chromium` and `chromium-driver` (scripts/install-deps.sh installs them).
"""

import argparse
import base64
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import urllib.error
import urllib.request

import bodyschema_client as client

BINARY = os.environ.get("BODYSCHEMA_BIN", os.path.join(client.REPO, "target", "debug", "bodyschema"))
SCREENSHOT = None
FRAMES = 6
FILTER = dict(particles=40, seed=3, window=2)
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"


def free_port_pair():
    """A port P with P and P + 1 free (the viewer's web port and its proxy's)."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port >= 65535:
            continue
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port + 1))
            except OSError:
                continue
        return port
    raise RuntimeError("no two free neighbouring ports")


def start_server(data_dir, viewer_port):
    """`bodyschema serve --viewer PORT`; returns (process, gRPC address, viewer URL)."""
    process = subprocess.Popen(
        [BINARY, "serve", "--listen", "127.0.0.1:0", "--data-dir", data_dir, "--viewer", str(viewer_port)],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )
    found = {}

    def read_lines():
        for line in process.stdout:
            if line.startswith("viewer at "):
                found["viewer"] = line.split()[-1]
            if line.startswith("listening on "):
                found["address"] = line.split()[-1]
                return

    reader = threading.Thread(target=read_lines, daemon=True)
    reader.start()
    reader.join(timeout=300)
    if "address" not in found or "viewer" not in found:
        process.kill()
        raise RuntimeError(f"the server did not start with its viewer (read: {found})")
    return process, found["address"], found["viewer"]


class WebDriver:
    """Just enough of the W3C WebDriver protocol (JSON over HTTP) to drive chromedriver."""

    def __init__(self):
        self.port = free_port_pair()
        self.process = subprocess.Popen([CHROMEDRIVER, f"--port={self.port}"], stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)
        self.base = f"http://127.0.0.1:{self.port}"
        deadline = time.time() + 60
        while True:
            try:
                self.call("GET", "/status")
                break
            except (urllib.error.URLError, ConnectionError):
                if time.time() > deadline:
                    raise
                time.sleep(0.2)
        arguments = [
            "--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,900",
            # A software GL for WebGL2 on a machine without a GPU.
            "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
        ]
        capabilities = {"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {"binary": CHROMIUM, "args": arguments},
        }}}
        self.session = self.call("POST", "/session", capabilities)["sessionId"]

    def call(self, method, path, body=None):
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(self.base + path, data=data, method=method,
                                         headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(request, timeout=300) as response:
            return json.loads(response.read())["value"]

    def open(self, url, before_scripts=""):
        """Opens `url`, with `before_scripts` run in every new document before the page's own."""
        if before_scripts:
            self.call("POST", f"/session/{self.session}/goog/cdp/execute",
                      {"cmd": "Page.addScriptToEvaluateOnNewDocument", "params": {"source": before_scripts}})
        self.call("POST", f"/session/{self.session}/url", {"url": url})

    def script(self, source, *args):
        return self.call("POST", f"/session/{self.session}/execute/sync", {"script": source, "args": list(args)})

    def screenshot(self):
        return base64.b64decode(self.call("GET", f"/session/{self.session}/screenshot"))

    def quit(self):
        try:
            self.call("DELETE", f"/session/{self.session}")
        finally:
            self.process.terminate()
            self.process.wait(timeout=30)


# rerun's index.html keeps its WebHandle in a local; this catches it as the app starts
# (wasm_bindgen, the page's global, defines WebHandle when re_viewer.js has run).
CATCH_HANDLE = """
(function wait() {
  if (typeof wasm_bindgen !== "undefined" && wasm_bindgen.WebHandle) {
    const start = wasm_bindgen.WebHandle.prototype.start;
    wasm_bindgen.WebHandle.prototype.start = function (canvas) {
      window.__viewer_handle = this;
      return start.call(this, canvas);
    };
  } else {
    setTimeout(wait, 5);
  }
})();
"""

# The viewer's state as its page handle reports it (null until the app has started).
STATE = """
const h = window.__viewer_handle;
if (!h) { return null; }
const id = h.get_active_recording_id();
let range = null;
if (id) { range = h.get_timeline_time_range(id, "frame"); }
return {panicked: h.has_panicked(), recording: id || null, range: range ? JSON.parse(JSON.stringify(range)) : null};
"""


class ViewerTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.set_dir = os.path.join(cls.tmp.name, "set")
        subprocess.run([BINARY, "simulate", "--out", cls.set_dir, "--frames", str(FRAMES), "--seed", "1"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with open(os.path.join(cls.set_dir, "frames.jsonl")) as f:
            cls.records = [json.loads(line) for line in f if line.strip()]
        cls.server, cls.address, cls.viewer = start_server(os.path.join(cls.tmp.name, "data"), free_port_pair())
        cls.stubs = client.connect(cls.address)

    @classmethod
    def tearDownClass(cls):
        cls.server.terminate()
        try:
            cls.server.wait(timeout=60)
        except subprocess.TimeoutExpired:
            cls.server.kill()
        cls.server.stdout.close()
        cls.tmp.cleanup()

    def test_the_browser_shows_a_streamed_session(self):
        pb = self.stubs.pb
        session = self.stubs.calibration.CreateSession(pb.CreateSessionRequest(filter=pb.FilterParameters(**FILTER)))
        requests = (pb.StreamRequest(session_id=session.session_id, frame=client.frame_message(pb, self.set_dir, r))
                    for r in self.records)
        estimates = list(self.stubs.calibration.Stream(requests))
        self.assertEqual(len(estimates), FRAMES)
        # A servo step with the viewer on: shown under /servo/<session>/, answered as without it.
        frame = client.frame_message(pb, self.set_dir, self.records[-1])
        hand = self.stubs.hand.Get(pb.HandPoseRequest(session_id=session.session_id, encoders=frame.encoders))
        desired = pb.Pose()
        desired.CopyFrom(hand.calibrated)
        desired.z_m -= 0.05
        step = self.stubs.servo.Step(pb.ServoStepRequest(session_id=session.session_id, encoders=frame.encoders,
                                                         desired=desired))
        self.assertAlmostEqual(step.translation_error_m, 0.05, delta=1e-6)

        # The page itself, served by the binary (not downloaded).
        with urllib.request.urlopen(self.viewer.split("?")[0], timeout=60) as page:
            self.assertIn(b"re_viewer", page.read())

        browser = WebDriver()
        try:
            browser.open(self.viewer + "&renderer=webgl&hide_welcome_screen", CATCH_HANDLE)
            deadline, state = time.time() + 240, None
            while time.time() < deadline:
                state = browser.script(STATE)
                # The proxy sends the newest data first: wait for the whole session.
                if state and state["range"] == {"min": 0, "max": FRAMES - 1}:
                    break
                time.sleep(1.0)
            shot = browser.screenshot()
            if SCREENSHOT:
                with open(SCREENSHOT, "wb") as f:
                    f.write(shot)
        finally:
            browser.quit()
        self.assertIsNotNone(state, "the viewer app never started (no WebHandle)")
        self.assertFalse(state["panicked"], "the viewer panicked")
        self.assertIsNotNone(state["recording"], f"no recording open in the viewer: {state}")
        self.assertEqual(state["range"], {"min": 0, "max": FRAMES - 1},
                         f"the viewer's frame timeline does not span the session's {FRAMES} frames: {state}")
        self.assertTrue(shot.startswith(b"\x89PNG"), "a PNG screenshot")
        self.stubs.calibration.DeleteSession(pb.SessionRef(session_id=session.session_id))


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--server", help="the bodyschema binary")
    parser.add_argument("--screenshot", help="keep the viewer's screenshot here")
    args, rest = parser.parse_known_args()
    if args.server:
        BINARY = args.server
    SCREENSHOT = args.screenshot
    for tool in (CHROMIUM, CHROMEDRIVER):
        if not os.path.exists(tool):
            sys.exit(f"{tool} is missing: run `make deps` (scripts/install-deps.sh installs chromium and chromium-driver)")
    unittest.main(argv=[sys.argv[0], *rest])
