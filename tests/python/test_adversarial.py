"""Adversarial tests of `bodyschema serve` (issue 23): the real binary on loopback, tried as a
hostile or careless client would. One test per class of the issue; each asserts the status
codes, that health answers within 1 s during and after (on a channel opened beforehand), and
that the server's peak RSS (VmHWM in /proc) stays within RSS_BUDGET_MB.

RSS_BUDGET_MB: the server holds at most two shared renderers here (counted at 930 MB each at
320 × 240, what they allocate; resident on lavapipe about 12 bytes an atlas pixel, 700 MB:
`calibrate` peaks at 907 MB with one) plus the robot, the GPU device and the frames in work;
2.5 GB leaves room for that and none for a decoded 24000 × 24000 image or a 2 × 10^15-pixel PNG.

Run by `cargo test -p bodyschema --test python_client`:
    .venv-python/bin/python tests/python/test_adversarial.py [--server BIN]
"""

import argparse
import json
import os
import shutil
import signal
import socket
import sqlite3
import struct
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import zlib

import bodyschema_client as client
import grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc

BINARY = os.environ.get("BODYSCHEMA_BIN", os.path.join(client.REPO, "target", "debug", "bodyschema"))
RSS_BUDGET_MB = 2500
SMALL = dict(particles=20, seed=1, window=1)


class Server:
    """`bodyschema serve` on a free loopback port, with its log in a file and a health channel
    opened before any test traffic."""

    def __init__(self, data_dir, *extra):
        self.data_dir = data_dir
        self.log_path = data_dir.rstrip("/") + ".log"
        self.log = open(self.log_path, "w")
        self.process = subprocess.Popen(
            [BINARY, "serve", "--listen", "127.0.0.1:0", "--data-dir", data_dir, *extra],
            stdout=subprocess.PIPE, stderr=self.log, text=True,
        )
        found = {}

        def wait_for_address():
            for line in self.process.stdout:
                if line.startswith("listening on "):
                    found["address"] = line.split()[-1]
                    return

        reader = threading.Thread(target=wait_for_address, daemon=True)
        reader.start()
        reader.join(timeout=300)
        if "address" not in found:
            self.process.kill()
            raise RuntimeError(f"the server did not start listening (log: {self.log_path})")
        self.address = found["address"]
        self.stubs = client.connect(self.address)
        self.pb = self.stubs.pb
        self.health_channel = grpc.insecure_channel(self.address)
        self.health = health_pb2_grpc.HealthStub(self.health_channel)
        self.assert_healthy()

    def assert_healthy(self):
        """Health answers SERVING within 1 s."""
        status = self.health.Check(health_pb2.HealthCheckRequest(service=""), timeout=1.0).status
        assert status == health_pb2.HealthCheckResponse.SERVING, status

    def peak_rss_mb(self):
        with open(f"/proc/{self.process.pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
        return 0.0

    def logged(self):
        if not self.log.closed:
            self.log.flush()
        with open(self.log_path) as f:
            return f.read()

    def stop(self, how=signal.SIGTERM, timeout=60):
        """Stops the server; returns the seconds it took to exit."""
        start = time.monotonic()
        if self.process.poll() is None:
            self.process.send_signal(how)
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        elapsed = time.monotonic() - start
        for closeable in [self.stubs.channel, self.health_channel, self.process.stdout, self.log]:
            closeable.close()
        return elapsed


def png_chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png_claiming(width, height, idat=b""):
    """A grey 8-bit PNG whose header says width × height, with the given compressed data."""
    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    chunks = png_chunk(b"IHDR", header) + (png_chunk(b"IDAT", idat) if idat else b"") + png_chunk(b"IEND", b"")
    return b"\x89PNG\r\n\x1a\n" + chunks


def png_bomb(side):
    """A small PNG that inflates to side × side grey pixels of zero."""
    compressor = zlib.compressobj(9)
    row = b"\x00" * (side + 1)
    parts = [compressor.compress(row * 1000) for _ in range(side // 1000)]
    parts.append(compressor.compress(row * (side % 1000)))
    parts.append(compressor.flush())
    return png_claiming(side, side, b"".join(parts))


def jpeg_claiming(width, height):
    """The start of a baseline JPEG whose frame header says width × height."""
    sof = struct.pack(">BHHB", 8, height, width, 1) + bytes([1, 0x11, 0])
    return b"\xff\xd8" + b"\xff\xc0" + struct.pack(">H", len(sof) + 2) + sof + b"\xff\xd9"


class AdversarialTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.sets = os.path.join(cls.tmp.name, "sets")
        os.makedirs(cls.sets)
        cls.set_dir = os.path.join(cls.sets, "set")
        subprocess.run([BINARY, "simulate", "--out", cls.set_dir, "--frames", "2", "--seed", "1"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with open(os.path.join(cls.set_dir, "frames.jsonl")) as f:
            cls.records = [json.loads(line) for line in f if line.strip()]
        cls.server = Server(os.path.join(cls.tmp.name, "data"), "--sets-dir", cls.sets,
                            "--max-set-file-bytes", str(4 << 20))
        cls.pb = cls.server.pb

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()
        cls.tmp.cleanup()

    def tearDown(self):
        self.server.assert_healthy()
        self.assertLess(self.server.peak_rss_mb(), RSS_BUDGET_MB, "peak RSS over the budget")

    def expect(self, code, text, call, *args, **kwargs):
        """The call fails with `code` and a message containing `text`; returns the message."""
        with self.assertRaises(grpc.RpcError) as error:
            result = call(*args, **kwargs)
            if hasattr(result, "__iter__") and not hasattr(result, "DESCRIPTOR"):
                list(result)
        self.assertEqual(error.exception.code(), code, error.exception.details())
        self.assertIn(text, error.exception.details())
        return error.exception.details()

    def frame(self, k=0):
        return client.frame_message(self.pb, self.set_dir, self.records[k])

    def session(self, **filter_settings):
        settings = dict(SMALL, **filter_settings)
        return self.server.stubs.calibration.CreateSession(
            self.pb.CreateSessionRequest(filter=self.pb.FilterParameters(**settings)), timeout=600)

    def stream(self, session_id, frame):
        return self.server.stubs.calibration.Stream(iter([self.pb.StreamRequest(session_id=session_id, frame=frame)]),
                                                    timeout=600)

    def test_crash_images_claiming_huge_sizes_are_refused_before_decoding(self):
        pb = self.pb
        session = self.session()
        bombs = [
            pb.Image(encoding=pb.Image.PNG, data=png_claiming(1_000_000, 2_000_000_000)),
            pb.Image(encoding=pb.Image.PNG, data=png_bomb(24000)),
            pb.Image(encoding=pb.Image.JPEG, data=jpeg_claiming(65535, 65535)),
            pb.Image(encoding=pb.Image.RAW8, width=65535, height=65535, channels=3, data=bytes(10)),
            pb.Image(encoding=pb.Image.PNG, width=4_000_000_000, height=4_000_000_000, data=b"\x89PNG"),
        ]
        for image in bombs:
            frame = self.frame()
            frame.images[0].image.CopyFrom(image)
            self.expect(grpc.StatusCode.INVALID_ARGUMENT, "frame.images[0].image", self.stream,
                        session.session_id, frame)
            self.server.assert_healthy()
        # The session is as it was and takes a good frame.
        self.assertEqual(list(self.stream(session.session_id, self.frame()))[0].frames, 1)
        self.server.stubs.calibration.DeleteSession(pb.SessionRef(session_id=session.session_id))

    def test_crash_derived_values_that_overflow_are_refused(self):
        pb, stubs = self.pb, self.server.stubs
        overflowing = pb.Encoders(ports=[pb.PortReading(port="head", values_deg=[0, 0, 0, 0, 1.7e308, 1.7e308])])
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "encoders.ports[0]", stubs.hand.Get,
                    pb.HandPoseRequest(encoders=overflowing), timeout=60)
        desired = pb.Pose(z_m=0.3, qw=1.0)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "encoders.ports[0]", stubs.servo.Step,
                    pb.ServoStepRequest(encoders=overflowing, desired=desired), timeout=60)
        huge = pb.Encoders(joints_deg={"r_elbow": 1e300})
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "r_elbow", stubs.servo.Step,
                    pb.ServoStepRequest(encoders=huge, desired=desired), timeout=60)
        far = pb.Pose(x_m=1e300, qw=1.0)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "desired.x_m", stubs.servo.Step,
                    pb.ServoStepRequest(desired=far), timeout=60)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "encoders.ports[0]", stubs.robot.Render,
                    pb.RenderRequest(encoders=overflowing), timeout=60)
        # Finite, reasonable input still works.
        self.assertTrue(stubs.hand.Get(pb.HandPoseRequest(), timeout=60).raw.z_m != 0.0)

    def test_crash_learned_maps_with_absurd_values_and_absurd_joints_are_refused(self):
        pb, reaching = self.pb, self.server.stubs.reaching
        right = pb.MapRef(arm="right")
        rest = list(reaching.DescribeMaps(right, timeout=60).rest_deg)
        gaze = pb.Gaze(yaw_deg=-10.0, pitch_deg=-15.0, vergence_deg=12.0)
        for k in range(3):
            reaching.ReportObservation(pb.ReportObservationRequest(
                map=right, arm_deg=[r + k for r in rest], gaze=gaze, hand_offset_px=pb.StereoPixels()), timeout=60)
        saved = json.loads(reaching.SaveMaps(right, timeout=60).json)
        self.assertTrue(saved["forward"]["models"][0]["fields"], "the forward map has receptive fields")
        for path, value in [(("forward", "models", 0, "fields", 0, "lambda"), 2.0),
                            (("som", "units", 3, 4), 1e300), (("som", "scale", 0), -1.0), (("rest",), [0.0])]:
            absurd = json.loads(json.dumps(saved))
            node = absurd
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = value
            self.expect(grpc.StatusCode.INVALID_ARGUMENT, "json", reaching.LoadMaps,
                        pb.LearnedMapsBlob(map=right, json=json.dumps(absurd).encode()), timeout=60)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "arm_deg", reaching.OpenLoopPosture,
                    pb.OpenLoopPostureRequest(map=right, target=gaze, arm_deg=[1e300, 0.0, 0.0, 0.0]), timeout=60)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "perturbations", reaching.ReportPerturbations,
                    pb.ReportPerturbationsRequest(map=right, arm_deg=rest, perturbations=[
                        pb.Perturbation(delta_arm_deg=[1.0, 0.0, 0.0, 0.0])] * 1001), timeout=60)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "max_speed_deg_s", reaching.BlendedStep,
                    pb.BlendedStepRequest(map=right, arm_deg=rest, target=gaze, max_speed_deg_s=-1.0), timeout=60)
        # The maps are as they were.
        self.assertEqual(reaching.DescribeMaps(right, timeout=60).forward_map_samples, 3)

    def test_crash_maps_with_absurd_values_and_bad_outcomes_are_refused(self):
        pb, reach = self.pb, self.server.stubs.reachability
        right = pb.MapRef(arm="right")
        box = reach.DescribeMap(right, timeout=60)
        lo, hi = box.lower, box.upper
        for k in range(3):
            t = (k + 1) / 4
            reach.ReportOutcome(pb.ReportOutcomeRequest(map=right, gaze=pb.Gaze(
                yaw_deg=lo.yaw_deg + t * (hi.yaw_deg - lo.yaw_deg), pitch_deg=lo.pitch_deg + t * (hi.pitch_deg - lo.pitch_deg),
                vergence_deg=lo.vergence_deg + t * (hi.vergence_deg - lo.vergence_deg)), r=t, reached=t > 0.5), timeout=60)
        saved = json.loads(reach.SaveMap(right, timeout=60).json)
        self.assertTrue(saved["lwpr"]["fields"], "the map has receptive fields")
        for change in [("lambda", 2.0), ("sum_w", 1e308), ("beta0", 1e200)]:
            absurd = json.loads(json.dumps(saved))
            absurd["lwpr"]["fields"][0][change[0]] = change[1]
            self.expect(grpc.StatusCode.INVALID_ARGUMENT, "json", reach.LoadMap,
                        pb.MapBlob(map=right, json=json.dumps(absurd).encode()), timeout=60)
        far = json.loads(json.dumps(saved))
        far["attempts"][0]["gaze"] = [1e300, 0.0, 0.2]
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "json", reach.LoadMap,
                    pb.MapBlob(map=right, json=json.dumps(far).encode()), timeout=60)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "json", reach.LoadMap,
                    pb.MapBlob(map=right, json=b"\xff\xfe{"), timeout=60)
        inside = dict(yaw_deg=(lo.yaw_deg + hi.yaw_deg) / 2, pitch_deg=(lo.pitch_deg + hi.pitch_deg) / 2,
                      vergence_deg=(lo.vergence_deg + hi.vergence_deg) / 2)
        for field, value in [("yaw_deg", 1e300), ("yaw_deg", hi.yaw_deg + 30.0), ("vergence_deg", -1.0)]:
            gaze = pb.Gaze(**dict(inside, **{field: value}))
            self.expect(grpc.StatusCode.INVALID_ARGUMENT, f"gaze.{field}", reach.ReportOutcome,
                        pb.ReportOutcomeRequest(map=right, gaze=gaze, r=0.5), timeout=60)
        for r in [2.0, -0.1, float("nan")]:
            self.expect(grpc.StatusCode.INVALID_ARGUMENT, "r", reach.ReportOutcome,
                        pb.ReportOutcomeRequest(map=right, gaze=pb.Gaze(**inside), r=r), timeout=60)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "gaze[0].yaw_deg", reach.Query,
                    pb.QueryRequest(map=right, gaze=[pb.Gaze(yaw_deg=1e300)]), timeout=60)
        # The map is as it was, and every value it answers with is finite.
        self.assertEqual(reach.DescribeMap(right, timeout=60).attempts, len(saved["attempts"]))
        answer = reach.Query(pb.QueryRequest(map=right, gaze=[pb.Gaze(**inside)]), timeout=60).results[0]
        self.assertTrue(0.0 <= answer.r <= 1.0)

    def replay(self, path, layout="", session_id=None):
        pb = self.pb
        if session_id is None:
            session_id = self.replay_session.session_id
        return self.server.stubs.calibration.Replay(pb.ReplayRequest(session_id=session_id, path=path, layout=layout),
                                                    timeout=120)

    def test_files_replay_reads_only_regular_files_under_the_sets_dir(self):
        pb = self.pb
        outside = os.path.join(self.tmp.name, "outside")
        os.makedirs(outside, exist_ok=True)
        with open(os.path.join(outside, "secret.txt"), "w") as f:
            f.write("TOPSECRET line\n")
        links = {"link-out": outside, "zero-link.toml": "/dev/zero"}
        for name, target in links.items():
            if not os.path.lexists(os.path.join(self.sets, name)):
                os.symlink(target, os.path.join(self.sets, name))
        fifo = os.path.join(self.sets, "fifo.toml")
        if not os.path.exists(fifo):
            os.mkfifo(fifo)
        with open(os.path.join(self.sets, "secret.toml"), "w") as f:
            f.write("TOPSECRET = [ this is not toml\n")
        # A set whose frames name files outside it, and a dump whose images are not PPMs.
        escaping = os.path.join(self.sets, "escaping")
        shutil.copytree(self.set_dir, escaping, dirs_exist_ok=True)
        with open(os.path.join(escaping, "frames.jsonl"), "w") as f:
            for r in self.records:
                f.write(json.dumps(dict(r, images={"left": "../../outside/secret.txt", "right": "/etc/passwd"})) + "\n")
        dump = os.path.join(self.sets, "dump")
        for folder in ["images/left", "images/right", "head", "rightArm"]:
            os.makedirs(os.path.join(dump, folder), exist_ok=True)
        for side in ["left", "right"]:
            with open(os.path.join(dump, "images", side, "data.log"), "w") as f:
                f.write("0 100.000 00000000.ppm\n")
            with open(os.path.join(dump, "images", side, "00000000.ppm"), "w") as f:
                f.write("TOPSECRET 320 240 255\n")
        with open(os.path.join(dump, "head", "data.log"), "w") as f:
            f.write("0 100.000 -25 0 -20 -10 0 5\n")
        with open(os.path.join(dump, "rightArm", "data.log"), "w") as f:
            f.write("0 100.000 " + " ".join(["10"] * 16) + "\n")
        big = os.path.join(self.sets, "big")
        shutil.copytree(self.set_dir, big, dirs_exist_ok=True)
        with open(os.path.join(big, "frames.jsonl"), "a") as f:
            f.write((" " * 1023 + "\n") * (5 << 10))

        self.replay_session = self.session()
        refused = [
            (grpc.StatusCode.INVALID_ARGUMENT, "path", lambda: self.replay("/etc")),
            (grpc.StatusCode.INVALID_ARGUMENT, "path", lambda: self.replay("../outside")),
            (grpc.StatusCode.INVALID_ARGUMENT, "path", lambda: self.replay("set/../../outside")),
            (grpc.StatusCode.NOT_FOUND, "path", lambda: self.replay("no-such-set")),
            (grpc.StatusCode.INVALID_ARGUMENT, "symbolic", lambda: self.replay("link-out")),
            (grpc.StatusCode.INVALID_ARGUMENT, "layout", lambda: self.replay("dump", layout="/dev/zero")),
            (grpc.StatusCode.INVALID_ARGUMENT, "symbolic", lambda: self.replay("dump", layout="zero-link.toml")),
            (grpc.StatusCode.INVALID_ARGUMENT, "regular", lambda: self.replay("dump", layout="fifo.toml")),
            (grpc.StatusCode.INVALID_ARGUMENT, "path", lambda: self.replay("dump", layout="secret.toml")),
            (grpc.StatusCode.INVALID_ARGUMENT, "over the limit", lambda: self.replay("big")),
        ]
        for code, text, call in refused:
            details = self.expect(code, text, call)
            self.assertNotIn("TOPSECRET", details)
            self.assertNotIn(self.tmp.name, details, "no server path beyond --sets-dir is named")
            self.server.assert_healthy()
        for name in ["escaping", "dump"]:
            with self.assertRaises(grpc.RpcError) as error:
                list(self.replay(name))
            self.assertIn(error.exception.code(), [grpc.StatusCode.INVALID_ARGUMENT, grpc.StatusCode.DATA_LOSS])
            self.assertNotIn("TOPSECRET", error.exception.details())
            self.assertNotIn("root:", error.exception.details())
        # The set itself replays, named relative to --sets-dir.
        answers = list(self.replay("set"))
        self.assertEqual(len(answers), len(self.records))
        self.server.stubs.calibration.DeleteSession(pb.SessionRef(session_id=self.replay_session.session_id))

    def test_stalls_long_work_never_blocks_health_or_the_session_reads(self):
        pb, stubs = self.pb, self.server.stubs
        # A map whose every query scans 20 000 attempts (no receptive field is active).
        left = pb.MapRef(arm="left")
        empty = json.loads(stubs.reachability.SaveMap(left, timeout=60).json)
        lo, hi = empty["lower"], empty["upper"]
        empty["attempts"] = [{"gaze": [lo[0] + (hi[0] - lo[0]) * (k % 97) / 97, lo[1] + (hi[1] - lo[1]) * (k % 89) / 89,
                                       lo[2] + (hi[2] - lo[2]) * (k % 83) / 83], "r": (k % 10) / 10, "reached": k % 2 == 0}
                             for k in range(20000)]
        stubs.reachability.LoadMap(pb.MapBlob(map=left, json=json.dumps(empty).encode()), timeout=120)
        gazes = [pb.Gaze(yaw_deg=-10.0 + k * 1e-3, pitch_deg=-15.0, vergence_deg=12.0) for k in range(10000)]
        session = self.session(particles=300, window=4)
        done = {}

        def query():
            done["query"] = len(stubs.reachability.Query(pb.QueryRequest(map=left, gaze=gazes), timeout=600).results)

        def frame():
            done["frame"] = list(self.stream(session.session_id, self.frame()))[0].frames

        workers = [threading.Thread(target=query), threading.Thread(target=frame)]
        for w in workers:
            w.start()
        reads = 0
        while any(w.is_alive() for w in workers):
            self.server.assert_healthy()
            if workers[1].is_alive():
                # Reads of a session never wait for its frame in work.
                stubs.calibration.GetEstimate(pb.SessionRef(session_id=session.session_id), timeout=60)
                stubs.calibration.ListSessions(pb.ListSessionsRequest(), timeout=60)
                stubs.hand.Get(pb.HandPoseRequest(session_id=session.session_id), timeout=60)
                reads += 1 if workers[1].is_alive() else 0
            time.sleep(0.2)
        for w in workers:
            w.join()
        self.assertEqual(done, {"query": 10000, "frame": 1})
        self.assertGreater(reads, 0, "the session was read while its frame was in work")
        # Cancelled renders give their GPU slot back only when their work ends; the server goes on.
        # (A 1 ms deadline expires before any render can answer: an idle machine rendered the
        # default view within 50 ms.)
        for _ in range(4):
            with self.assertRaises(grpc.RpcError):
                stubs.robot.Render(pb.RenderRequest(), timeout=0.001)
        self.server.assert_healthy()
        self.assertEqual(stubs.robot.Render(pb.RenderRequest(), timeout=600).width, 320)
        stubs.calibration.DeleteSession(pb.SessionRef(session_id=session.session_id))

    def test_limits_every_size_a_client_controls_is_bounded(self):
        pb, calibration = self.pb, self.server.stubs.calibration
        create = calibration.CreateSession
        for text, request in [
            ("filter.window_spacing", pb.CreateSessionRequest(filter=pb.FilterParameters(window=4, window_spacing=2**32 - 1))),
            ("--max-views-per-frame", pb.CreateSessionRequest(filter=pb.FilterParameters(particles=2000, window=16))),
            ("cameras[1]", pb.CreateSessionRequest(cameras=["left", "left"])),
            ("filter.lambda", pb.CreateSessionRequest(filter=pb.FilterParameters(**{"lambda": 1e308}))),
        ]:
            self.expect(grpc.StatusCode.INVALID_ARGUMENT, text, create, request, timeout=60)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "limit", calibration.History,
                    pb.HistoryRequest(limit=10**9), timeout=60)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "gaze", self.server.stubs.reachability.Query,
                    pb.QueryRequest(gaze=[pb.Gaze()] * 10001), timeout=60)
        session = self.session()
        twice = self.frame()
        twice.images.append(twice.images[0])
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "has an image already", self.stream, session.session_id, twice)
        self.expect(grpc.StatusCode.NOT_FOUND, "no session", self.stream, "x" * 100000, self.frame())
        calibration.DeleteSession(pb.SessionRef(session_id=session.session_id))

    def test_limits_sessions_renderers_and_connections(self):
        data = os.path.join(self.tmp.name, "data-limits")
        # One session's renderers for 320 × 240 are counted at 930 MB: room for one.
        server = Server(data, "--max-sessions", "2", "--max-renderer-bytes", "1200000000",
                        "--max-connections", "40", "--max-connections-per-ip", "30", "--handshake-timeout-s", "2")
        try:
            pb = server.pb
            results = []

            def create():
                try:
                    stubs = client.connect(server.address)
                    stubs.calibration.CreateSession(pb.CreateSessionRequest(filter=pb.FilterParameters(**SMALL)),
                                                    timeout=600)
                    results.append("ok")
                except grpc.RpcError as e:
                    results.append(e.code())

            threads = [threading.Thread(target=create) for _ in range(8)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            self.assertEqual(sorted(map(str, results)).count("ok"), 2, results)
            self.assertEqual(results.count(grpc.StatusCode.RESOURCE_EXHAUSTED), 6, results)
            listed = server.stubs.calibration.ListSessions(pb.ListSessionsRequest()).sessions
            self.assertEqual(len(listed), 2)
            # Another window needs another renderer, which does not fit beside the one in use ...
            for s in listed:
                server.stubs.calibration.DeleteSession(pb.SessionRef(session_id=s.session_id))
            first = server.stubs.calibration.CreateSession(pb.CreateSessionRequest(
                filter=pb.FilterParameters(particles=20, window=1)), timeout=600)
            self.expect(grpc.StatusCode.RESOURCE_EXHAUSTED, "--max-renderer-bytes", server.stubs.calibration.CreateSession,
                        pb.CreateSessionRequest(filter=pb.FilterParameters(particles=20, window=2)), timeout=600)
            # ... and fits once no session uses the first.
            server.stubs.calibration.DeleteSession(pb.SessionRef(session_id=first.session_id))
            second = server.stubs.calibration.CreateSession(pb.CreateSessionRequest(
                filter=pb.FilterParameters(particles=20, window=2)), timeout=600)

            # Idle and garbage connections: refused past the limits, closed when silent.
            idle = []
            for _ in range(60):
                s = socket.create_connection(("127.0.0.1", int(server.address.rsplit(":", 1)[1])))
                idle.append(s)
            server.assert_healthy()
            garbage = socket.create_connection(("127.0.0.1", int(server.address.rsplit(":", 1)[1])))
            garbage.sendall(os.urandom(4096))
            garbage.settimeout(30)
            try:
                while garbage.recv(65536):  # a GOAWAY may come first; then the server hangs up
                    pass
            except ConnectionResetError:
                pass
            garbage.close()
            for s in idle:
                s.settimeout(30)
                try:
                    while s.recv(65536):
                        pass
                except (ConnectionResetError, socket.timeout):
                    pass
                s.close()
            server.assert_healthy()
            fresh = client.connect(server.address)
            self.assertEqual(len(fresh.calibration.ListSessions(pb.ListSessionsRequest(), timeout=60).sessions), 1)
            fresh.channel.close()
            self.assertLess(server.peak_rss_mb(), RSS_BUDGET_MB)
            server.stubs.calibration.DeleteSession(pb.SessionRef(session_id=second.session_id))
            # Sessions stored beyond the limit are not all resumed on a restart.
            for _ in range(2):
                server.stubs.calibration.CreateSession(pb.CreateSessionRequest(
                    filter=pb.FilterParameters(**SMALL)), timeout=600)
        finally:
            server.stop()
        server = Server(data, "--max-sessions", "1")
        try:
            self.assertEqual(len(server.stubs.calibration.ListSessions(server.pb.ListSessionsRequest()).sessions), 1)
            self.assertIn("not resumed", server.logged())
        finally:
            server.stop()

    def test_stored_state_lock_quarantine_and_shutdown(self):
        data = os.path.join(self.tmp.name, "data-state")
        server = Server(data, "--max-map-attempts", "3")
        try:
            pb = server.pb
            second = subprocess.run([BINARY, "serve", "--listen", "127.0.0.1:0", "--data-dir", data],
                                    capture_output=True, text=True, timeout=300)
            self.assertNotEqual(second.returncode, 0)
            self.assertIn("another bodyschema server is using --data-dir", second.stderr)
            self.expect(grpc.StatusCode.FAILED_PRECONDITION, "--sets-dir", server.stubs.calibration.Replay,
                        pb.ReplayRequest(session_id="x", path="set"), timeout=60)
            right = pb.MapRef(arm="right")
            box = server.stubs.reachability.DescribeMap(right, timeout=60)
            gaze = pb.Gaze(yaw_deg=(box.lower.yaw_deg + box.upper.yaw_deg) / 2,
                           pitch_deg=(box.lower.pitch_deg + box.upper.pitch_deg) / 2,
                           vergence_deg=(box.lower.vergence_deg + box.upper.vergence_deg) / 2)
            for _ in range(3):
                server.stubs.reachability.ReportOutcome(pb.ReportOutcomeRequest(map=right, gaze=gaze, r=0.5), timeout=60)
            self.expect(grpc.StatusCode.RESOURCE_EXHAUSTED, "--max-map-attempts", server.stubs.reachability.ReportOutcome,
                        pb.ReportOutcomeRequest(map=right, gaze=gaze, r=0.5), timeout=60)
            session = server.stubs.calibration.CreateSession(pb.CreateSessionRequest(
                filter=pb.FilterParameters(**SMALL)), timeout=600)
            # SIGTERM with an idle stream open: the stream ends with UNAVAILABLE, the server exits.
            release = threading.Event()
            outcome = {}

            def idle_requests():
                release.wait(120)
                return
                yield

            def hold_stream():
                try:
                    list(server.stubs.calibration.Stream(idle_requests(), timeout=120))
                    outcome["code"] = grpc.StatusCode.OK
                except grpc.RpcError as e:
                    outcome["code"] = e.code()

            holder = threading.Thread(target=hold_stream)
            holder.start()
            time.sleep(1.0)
            elapsed = server.stop(signal.SIGTERM, timeout=30)
            release.set()
            holder.join(timeout=30)
            self.assertEqual(server.process.returncode, 0, server.logged()[-2000:])
            self.assertEqual(outcome.get("code"), grpc.StatusCode.UNAVAILABLE)
            print(f"\nshutdown with an idle stream open took {elapsed:.2f} s", file=sys.stderr)
        finally:
            if server.process.poll() is None:
                server.stop()
        # Stored state that does not load is moved aside; the server starts.
        database = sqlite3.connect(os.path.join(data, "bodyschema.sqlite"))
        database.execute("UPDATE sessions SET request = x'00ff00ff' WHERE id = ?", (session.session_id,))
        database.execute("UPDATE maps SET map = '{\"version\": 2, \"arm\": \"right\", \"lower\": [null]}'")
        (robot,) = database.execute("SELECT robot FROM maps LIMIT 1").fetchone()
        database.execute("INSERT OR REPLACE INTO learned_maps (robot, arm, revision, maps, updated_s) "
                         "VALUES (?, 'right', 1, '{\"version\": 9}', 0)", (robot,))
        database.commit()
        database.close()
        server = Server(data)
        try:
            pb = server.pb
            self.assertEqual(len(server.stubs.calibration.ListSessions(pb.ListSessionsRequest()).sessions), 0)
            self.assertEqual(server.stubs.reachability.DescribeMap(pb.MapRef(arm="right"), timeout=60).attempts, 0)
            self.assertEqual(server.stubs.reaching.DescribeMaps(pb.MapRef(arm="right"), timeout=60).forward_map_samples, 0)
            self.assertIn("quarantine", server.logged())
        finally:
            server.stop()
        database = sqlite3.connect(os.path.join(data, "bodyschema.sqlite"))
        kinds = sorted(k for (k,) in database.execute("SELECT kind FROM quarantine"))
        database.close()
        self.assertEqual(kinds, ["learned_maps", "map", "session"])


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--server", help="the bodyschema binary (default target/debug/bodyschema)")
    args, rest = parser.parse_known_args()
    if args.server:
        BINARY = args.server
    unittest.main(argv=[sys.argv[0], *rest], verbosity=2)
