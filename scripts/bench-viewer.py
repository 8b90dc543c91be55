#!/usr/bin/env python3
"""What the live view costs (issue 43), printed as JSON:

1. `calibrate` on one simulated set with and without `--rerun FILE.rrd`, alternately
   (`--runs` each): seconds per frame, the ratio, the recording's size;
2. `serve --viewer` while one client streams frames at `--rate` a second for `--seconds`,
   against the same without `--viewer`: the server's resident memory sampled every second
   (peak and last), frames answered, and the `--viewer-memory` limit it ran with.

    .venv-python/bin/python scripts/bench-viewer.py [--binary target/release/bodyschema]

Run it alone on the machine: it times the CPU.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(REPO, "tests", "python"))

import bodyschema_client as client  # noqa: E402
from test_viewer import free_port_pair  # noqa: E402


def cpu_name():
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor()


def rss_bytes(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


def calibrate(binary, set_dir, out, rerun=None):
    command = [binary, "calibrate", set_dir, "--out", out]
    if rerun:
        command += ["--rerun", rerun]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with open(out) as f:
        return json.load(f)["seconds_per_frame"]


def serve_and_stream(binary, data_dir, set_dir, records, seconds, rate, viewer_memory):
    command = [binary, "serve", "--listen", "127.0.0.1:0", "--data-dir", data_dir]
    if viewer_memory is not None:
        command += ["--viewer", str(free_port_pair()), "--viewer-memory", str(viewer_memory)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    address = None
    for line in process.stdout:
        if line.startswith("listening on "):
            address = line.split()[-1]
            break
    stubs = client.connect(address)
    pb = stubs.pb
    session = stubs.calibration.CreateSession(pb.CreateSessionRequest(filter=pb.FilterParameters(seed=1)))
    messages = [client.frame_message(pb, set_dir, r) for r in records]
    samples, answered, stop = [], [0], time.time() + seconds

    def sample():
        while time.time() < stop + 1:
            samples.append(rss_bytes(process.pid))
            time.sleep(1.0)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()

    def frames():
        k, start = 0, time.time()
        while time.time() < stop:
            frame = messages[k % len(messages)]
            frame.timestamp_s = k / rate
            yield pb.StreamRequest(session_id=session.session_id, frame=frame)
            k += 1
            time.sleep(max(0.0, start + k / rate - time.time()))

    for _ in stubs.calibration.Stream(frames()):
        answered[0] += 1
    sampler.join()
    process.terminate()
    process.wait(timeout=60)
    return {"frames_answered": answered[0], "rss_peak_bytes": max(samples), "rss_last_bytes": samples[-1],
            "rss_first_bytes": samples[0]}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--binary", default=os.path.join(REPO, "target", "release", "bodyschema"))
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=120.0)
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--viewer-memory", type=int, default=64 << 20)
    parser.add_argument("--skip-server", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        set_dir = os.path.join(tmp, "set")
        subprocess.run([args.binary, "simulate", "--out", set_dir, "--frames", str(args.frames), "--seed", "1"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        off, on = [], []
        recording = os.path.join(tmp, "run.rrd")
        for _ in range(args.runs):
            off.append(calibrate(args.binary, set_dir, os.path.join(tmp, "off.json")))
            on.append(calibrate(args.binary, set_dir, os.path.join(tmp, "on.json"), recording))
        report = {
            "benchmark": "viewer",
            "cpu": cpu_name(),
            "frames": args.frames,
            "calibrate_seconds_per_frame_off": off,
            "calibrate_seconds_per_frame_on": on,
            "overhead_ratio": min(on) / min(off),
            "recording_bytes": os.path.getsize(recording),
        }
        if not args.skip_server:
            with open(os.path.join(set_dir, "frames.jsonl")) as f:
                records = [json.loads(line) for line in f if line.strip()]
            report["viewer_memory_limit_bytes"] = args.viewer_memory
            report["stream_rate_hz"] = args.rate
            report["stream_seconds"] = args.seconds
            report["server_with_viewer"] = serve_and_stream(args.binary, os.path.join(tmp, "on"), set_dir, records,
                                                            args.seconds, args.rate, args.viewer_memory)
            report["server_without_viewer"] = serve_and_stream(args.binary, os.path.join(tmp, "off"), set_dir,
                                                               records, args.seconds, args.rate, None)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
