#!/usr/bin/env python3
"""Load test of `bodyschema serve` (issue 23): 16 clients stream frames at once, 100 idle TCP
connections sit open and one client sends garbage, for a bounded time; prints one JSON object
with the frame throughput, the p50/p99 frame latency, health's worst answer time and the
server's peak RSS. A benchmark, not a test: it asserts nothing.

    .venv-python/bin/python scripts/load-test.py [--server BIN] [--seconds 60] [--clients 16]
        [--idle 100] [--particles 50] [--window 2] [--json FILE]

It starts its own server on a free loopback port with a fresh data folder, and stops it.
"""

import argparse
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests", "python"))

import bodyschema_client as client  # noqa: E402
import grpc  # noqa: E402
from grpc_health.v1 import health_pb2, health_pb2_grpc  # noqa: E402


def default_binary():
    for build in ["release", "debug"]:
        path = os.path.join(client.REPO, "target", build, "bodyschema")
        if os.path.exists(path):
            return path
    return "bodyschema"


def start(binary, data_dir):
    process = subprocess.Popen([binary, "serve", "--listen", "127.0.0.1:0", "--data-dir", data_dir,
                                "--max-sessions", "32"],
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    for line in process.stdout:
        if line.startswith("listening on "):
            return process, line.split()[-1]
    raise RuntimeError("the server did not start")


def peak_rss_mb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return 0.0


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def percentile(values, q):
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--server", default=default_binary())
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--clients", type=int, default=16)
    parser.add_argument("--idle", type=int, default=100)
    parser.add_argument("--particles", type=int, default=50)
    parser.add_argument("--window", type=int, default=2)
    parser.add_argument("--json")
    args = parser.parse_args()

    tmp = tempfile.TemporaryDirectory()
    set_dir = os.path.join(tmp.name, "set")
    subprocess.run([args.server, "simulate", "--out", set_dir, "--frames", "4", "--seed", "1"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with open(os.path.join(set_dir, "frames.jsonl")) as f:
        records = [json.loads(line) for line in f if line.strip()]
    process, address = start(args.server, os.path.join(tmp.name, "data"))
    port = int(address.rsplit(":", 1)[1])
    stop_at = time.monotonic() + args.seconds
    latencies, errors, health_s = [], [], []
    lock = threading.Lock()

    def stream_client(k):
        stubs = client.connect(address)
        pb = stubs.pb
        frames = [client.frame_message(pb, set_dir, r) for r in records]
        session = stubs.calibration.CreateSession(pb.CreateSessionRequest(filter=pb.FilterParameters(
            particles=args.particles, window=args.window, seed=k)), timeout=600)
        sent = []

        def requests():
            n = 0
            while time.monotonic() < stop_at:
                sent.append(time.monotonic())
                yield pb.StreamRequest(session_id=session.session_id, frame=frames[n % len(frames)])
                n += 1
                # One frame in flight per client: the next is sent when its answer came.
                while len(sent) > len(got) and time.monotonic() < stop_at + 600:
                    time.sleep(0.005)

        got = []
        try:
            for _ in stubs.calibration.Stream(requests(), timeout=args.seconds + 900):
                got.append(time.monotonic())
                with lock:
                    latencies.append(got[-1] - sent[len(got) - 1])
        except grpc.RpcError as e:
            with lock:
                errors.append(f"client {k}: {e.code()}: {e.details()}")
        stubs.calibration.DeleteSession(pb.SessionRef(session_id=session.session_id), timeout=60)
        stubs.channel.close()

    def idle_connections():
        sockets = []
        for _ in range(args.idle):
            try:
                sockets.append(socket.create_connection(("127.0.0.1", port), timeout=5))
            except OSError as e:
                with lock:
                    errors.append(f"idle connection: {e}")
        while time.monotonic() < stop_at:
            time.sleep(0.5)
        for s in sockets:
            s.close()

    def garbage():
        sent = 0
        while time.monotonic() < stop_at:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
                    s.sendall(os.urandom(8192))
                    sent += 1
            except OSError:
                pass
            time.sleep(0.1)

    def health():
        channel = grpc.insecure_channel(address)
        stub = health_pb2_grpc.HealthStub(channel)
        while time.monotonic() < stop_at:
            start_s = time.monotonic()
            try:
                stub.Check(health_pb2.HealthCheckRequest(), timeout=5)
                with lock:
                    health_s.append(time.monotonic() - start_s)
            except grpc.RpcError as e:
                with lock:
                    errors.append(f"health: {e.code()}")
            time.sleep(0.5)
        channel.close()

    threads = [threading.Thread(target=stream_client, args=(k,)) for k in range(args.clients)]
    threads += [threading.Thread(target=idle_connections), threading.Thread(target=garbage),
                threading.Thread(target=health)]
    began = time.monotonic()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed = time.monotonic() - began
    rss = peak_rss_mb(process.pid)
    process.terminate()
    process.wait(timeout=60)
    report = {
        "benchmark": "bodyschema-load-test",
        "machine": {"cpu": cpu_model(), "cores": os.cpu_count()},
        "server": args.server,
        "seconds": round(elapsed, 1),
        "clients": args.clients,
        "idle_connections": args.idle,
        "particles": args.particles,
        "window": args.window,
        "frames": len(latencies),
        "throughput_frames_per_s": round(len(latencies) / elapsed, 3),
        "frame_latency_s": {
            "p50": percentile(latencies, 0.5),
            "p99": percentile(latencies, 0.99),
            "mean": statistics.mean(latencies) if latencies else None,
        },
        "health_worst_s": max(health_s) if health_s else None,
        "peak_rss_mb": round(rss, 1),
        "errors": errors,
    }
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    tmp.cleanup()


if __name__ == "__main__":
    main()
