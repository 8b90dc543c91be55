"""End-to-end test of the gRPC service from Python: the real `bodyschema serve` binary on a
free loopback port, a simulated set streamed through Calibration (and compared with
`bodyschema calibrate` on the same frames), Reachability, Robot, health and reflection, bad
inputs, and the bearer token.

Run by `make test`: .venv-python/bin/python tests/python/test_grpc.py [--server BIN]
"""

import argparse
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import threading
import unittest

import bodyschema_client as client
import grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

BINARY = os.environ.get("BODYSCHEMA_BIN", os.path.join(client.REPO, "target", "debug", "bodyschema"))
FILTER = dict(particles=40, seed=3, window=2)


def start_server(data_dir, *extra):
    """Starts `bodyschema serve` on port 0 and returns (process, address) once it listens."""
    process = subprocess.Popen(
        [BINARY, "serve", "--listen", "127.0.0.1:0", "--data-dir", data_dir, *extra],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )
    found = {}

    def wait_for_address():
        for line in process.stdout:
            if line.startswith("listening on "):
                found["address"] = line.split()[-1]
                return

    reader = threading.Thread(target=wait_for_address, daemon=True)
    reader.start()
    reader.join(timeout=300)
    if "address" not in found:
        process.kill()
        raise RuntimeError("the server did not start listening")
    return process, found["address"]


def self_signed_certificate():
    """A certificate and PKCS#8 key (PEM) for localhost / 127.0.0.1, valid for a day."""
    import datetime
    import ipaddress

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "localhost")])
    now = datetime.datetime.now(datetime.timezone.utc)
    certificate = (
        x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                    x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]), False)
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), True)
        .sign(key, hashes.SHA256())
    )
    return (certificate.public_bytes(serialization.Encoding.PEM),
            key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                              serialization.NoEncryption()))


def stop_server(process):
    process.terminate()
    try:
        process.wait(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
    process.stdout.close()


class GrpcTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.set_dir = os.path.join(cls.tmp.name, "sets", "set")
        subprocess.run([BINARY, "simulate", "--out", cls.set_dir, "--frames", "6", "--seed", "1"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with open(os.path.join(cls.set_dir, "frames.jsonl")) as f:
            cls.records = [json.loads(line) for line in f if line.strip()]
        cls.server, cls.address = start_server(os.path.join(cls.tmp.name, "data"), "--sets-dir",
                                               os.path.join(cls.tmp.name, "sets"))
        cls.stubs = client.connect(cls.address)

    @classmethod
    def tearDownClass(cls):
        stop_server(cls.server)
        cls.tmp.cleanup()

    def new_session(self):
        pb = self.stubs.pb
        return self.stubs.calibration.CreateSession(pb.CreateSessionRequest(filter=pb.FilterParameters(**FILTER)))

    def test_a_streamed_set_gives_the_estimate_the_cli_gives(self):
        pb = self.stubs.pb
        session = self.new_session()
        self.assertEqual(list(session.cameras), ["left", "right"])
        self.assertEqual(session.filter.particles, 40)
        self.assertEqual(session.filter.truncate_px, 10.0, "defaults are filled in")
        self.assertEqual((session.filter.canny_low, session.filter.canny_high), (30.0, 90.0))
        requests = (pb.StreamRequest(session_id=session.session_id, frame=client.frame_message(pb, self.set_dir, r))
                    for r in self.records)
        estimates = list(self.stubs.calibration.Stream(requests))
        self.assertEqual(len(estimates), len(self.records))
        self.assertEqual([e.frames for e in estimates], list(range(1, len(self.records) + 1)))
        last = estimates[-1]
        self.assertEqual(len(last.offsets), 7)
        self.assertEqual(self.stubs.calibration.GetEstimate(pb.SessionRef(session_id=session.session_id)), last)
        self.check_hand_pose_and_servo(session.session_id, client.frame_message(pb, self.set_dir, self.records[-1]))

        result = os.path.join(self.tmp.name, "result.json")
        subprocess.run([BINARY, "calibrate", self.set_dir, "--out", result, "--particles", "40", "--seed", "3",
                        "--window", "2"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with open(result) as f:
            cli = json.load(f)
        self.assertEqual(last.frames_used, cli["frames_used"])
        # The session publishes what the CLI's session published last, bit for bit (both come
        # from one calib::estimation::PublishedEstimate): the refined estimate once the online
        # refinement has run (6 used frames), the filter's before; the filter's also as
        # filter_offsets.
        published = cli["published"]
        kind = pb.ESTIMATE_KIND_REFINED if published["kind"] == "online" else pb.ESTIMATE_KIND_FILTER
        self.assertEqual(last.kind, kind, published["kind"])
        self.assertEqual(cli["estimate"], published["kind"])
        self.assertEqual([o.joint for o in last.offsets], cli["joints"])
        for offset in last.offsets:
            self.assertEqual(offset.offset_deg, published["offsets_deg"][offset.joint], offset.joint)
            self.assertEqual(offset.offset_deg, cli["offsets_deg"][offset.joint], offset.joint)
            self.assertEqual(offset.std_deg, published["std_deg"][offset.joint], offset.joint)
        for offset in last.filter_offsets:
            self.assertEqual(offset.offset_deg, cli["filter_offsets_deg"][offset.joint], offset.joint)
            self.assertEqual(offset.std_deg, cli["std_deg"][offset.joint], offset.joint)
        self.assertEqual(last.chamfer_px, published["chamfer_px"])
        self.assertEqual(last.confidence, published["confidence"])
        self.assertEqual(last.refine_generations, published["refine_generations"])
        self.assertEqual(last.std_source, published["std_source"])
        state = pb.CALIBRATION_STATE_CONVERGED if published["state"] == "converged" else pb.CALIBRATION_STATE_NOT_CONVERGED
        self.assertEqual((last.state, last.reason), (state, published["reason"] or ""))
        self.assertEqual(cli["state"], published["state"])
        for offset in last.candidate_offsets:
            self.assertEqual(offset.offset_deg, published["candidate_offsets_deg"][offset.joint], offset.joint)
            self.assertEqual(offset.offset_deg, cli["online_offsets_deg"][offset.joint], offset.joint)

        # The server reads the same set from its own disk (under --sets-dir): the same estimate again.
        replayed = self.new_session()
        answers = list(self.stubs.calibration.Replay(pb.ReplayRequest(session_id=replayed.session_id,
                                                                      path="set")))
        self.assertEqual(len(answers), len(self.records))
        self.assertEqual(list(answers[-1].candidate_offsets), list(last.candidate_offsets))
        self.expect(grpc.StatusCode.NOT_FOUND, "path", self.stubs.calibration.Replay,
                    pb.ReplayRequest(session_id=replayed.session_id, path="no/such/set"))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "path", self.stubs.calibration.Replay,
                    pb.ReplayRequest(session_id=replayed.session_id, path=self.set_dir))
        self.stubs.calibration.DeleteSession(pb.SessionRef(session_id=replayed.session_id))

        listed = self.stubs.calibration.ListSessions(pb.ListSessionsRequest()).sessions
        self.assertIn(session.session_id, [s.session_id for s in listed])
        reset = self.stubs.calibration.Reset(pb.SessionRef(session_id=session.session_id))
        self.assertEqual(reset.session_id, session.session_id)
        self.assertEqual(self.stubs.calibration.GetEstimate(pb.SessionRef(session_id=session.session_id)).frames, 0)
        self.stubs.calibration.DeleteSession(pb.SessionRef(session_id=session.session_id))
        with self.assertRaises(grpc.RpcError) as error:
            self.stubs.calibration.GetEstimate(pb.SessionRef(session_id=session.session_id))
        self.assertEqual(error.exception.code(), grpc.StatusCode.NOT_FOUND)

    def check_hand_pose_and_servo(self, session_id, frame):
        pb = self.stubs.pb
        raw_only = self.stubs.hand.Get(pb.HandPoseRequest(encoders=frame.encoders))
        self.assertEqual(raw_only.raw, raw_only.calibrated, "no session: no offsets")
        self.assertEqual(len(raw_only.offsets), 0)
        hand = self.stubs.hand.Get(pb.HandPoseRequest(session_id=session_id, encoders=frame.encoders))
        self.assertEqual(hand.camera, "left")
        self.assertEqual(hand.raw, raw_only.raw)
        self.assertEqual(len(hand.offsets), 7)
        estimate = self.stubs.calibration.GetEstimate(pb.SessionRef(session_id=session_id))
        # Six frames are too few to validate the estimate against the prior: the prior (zero
        # offsets) stays in force, for HandPose and Servo too, and the estimate says why.
        self.assertEqual(estimate.state, pb.CALIBRATION_STATE_NOT_CONVERGED)
        self.assertIn("too few frames", estimate.reason)
        self.assertTrue(all(o.offset_deg == 0.0 for o in estimate.offsets))
        self.assertTrue(any(o.offset_deg != 0.0 for o in estimate.candidate_offsets))
        self.assertTrue(all(o.offset_deg == 0.0 for o in hand.offsets))
        self.assertEqual(hand.raw, hand.calibrated, "the prior stays in force")
        self.assertEqual(len(hand.fingertips), 6, "three fingertips in each of two cameras")
        self.assertGreater(hand.calibrated.z_m, 0.1, "the hand is in front of the eye")

        step = self.stubs.servo.Step(pb.ServoStepRequest(session_id=session_id, encoders=frame.encoders,
                                                         desired=hand.calibrated))
        self.assertEqual(step.status, pb.ServoStepResponse.CONVERGED)
        self.assertLess(step.translation_error_m, 1e-9)
        desired = pb.Pose(); desired.CopyFrom(hand.calibrated); desired.z_m -= 0.05
        step = self.stubs.servo.Step(pb.ServoStepRequest(session_id=session_id, encoders=frame.encoders, desired=desired))
        self.assertIn(step.status, [pb.ServoStepResponse.MOVING, pb.ServoStepResponse.AT_LIMITS])
        self.assertAlmostEqual(step.translation_error_m, 0.05, places=6)
        self.assertEqual(len(step.joint_velocities_deg_s), 7)
        self.assertGreater(max(abs(v) for v in step.joint_velocities_deg_s.values()), 0.1)
        desired.qw = math.nan
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "desired.qw", self.stubs.servo.Step,
                    pb.ServoStepRequest(session_id=session_id, encoders=frame.encoders, desired=desired))

    def expect(self, code, text, call, *args):
        with self.assertRaises(grpc.RpcError) as error:
            result = call(*args)
            list(result) if hasattr(result, "__iter__") and not hasattr(result, "DESCRIPTOR") else result
        self.assertEqual(error.exception.code(), code, error.exception.details())
        self.assertIn(text, error.exception.details())

    def test_a_session_that_calibrates_the_head_publishes_what_the_cli_finds(self):
        pb = self.stubs.pb
        session = self.stubs.calibration.CreateSession(
            pb.CreateSessionRequest(filter=pb.FilterParameters(**FILTER), calibrate_head=True))
        cameras = [f"{c}_camera_{a}" for c in ["left", "right"] for a in ["rx", "ry", "rz"]]
        self.assertEqual(list(session.joints)[7:], cameras, "the head's parameters follow the arm's joints")
        requests = (pb.StreamRequest(session_id=session.session_id, frame=client.frame_message(pb, self.set_dir, r))
                    for r in self.records)
        last = list(self.stubs.calibration.Stream(requests))[-1]
        self.stubs.calibration.DeleteSession(pb.SessionRef(session_id=session.session_id))
        result = os.path.join(self.tmp.name, "result-head.json")
        subprocess.run([BINARY, "calibrate", self.set_dir, "--out", result, "--particles", "40", "--seed", "3",
                        "--window", "2", "--calibrate-head"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with open(result) as f:
            cli = json.load(f)
        self.assertEqual([o.joint for o in last.offsets], cli["joints"])
        self.assertEqual(list(session.joints), cli["joints"])
        for offset in last.offsets:
            self.assertEqual(offset.offset_deg, cli["published"]["offsets_deg"][offset.joint], offset.joint)
            self.assertEqual(offset.std_deg, cli["published"]["std_deg"][offset.joint], offset.joint)
        # The head's prior is ±5°: no camera is turned further, whatever six frames say.
        for offset in last.candidate_offsets:
            if offset.joint in cameras:
                self.assertLessEqual(abs(offset.offset_deg), 5.0, offset.joint)

    def test_bad_inputs_are_answered_with_the_field_they_concern(self):
        pb, calibration = self.stubs.pb, self.stubs.calibration
        session = self.new_session()
        frame = client.frame_message(pb, self.set_dir, self.records[0])

        def stream(f, session_id=session.session_id):
            return calibration.Stream(iter([pb.StreamRequest(session_id=session_id, frame=f)]))

        self.expect(grpc.StatusCode.NOT_FOUND, "no session 'nope'", stream, frame, "nope")
        bad = pb.Frame(); bad.CopyFrom(frame); bad.encoders.joints_deg["r_elbow"] = math.nan
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "frame.encoders.joints_deg[r_elbow]", stream, bad)
        bad = pb.Frame(); bad.CopyFrom(frame); bad.encoders.joints_deg["no_such_joint"] = 1.0
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "no_such_joint", stream, bad)
        bad = pb.Frame(); bad.CopyFrom(frame); del bad.images[1]
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "no image for camera 'right'", stream, bad)
        bad = pb.Frame(); bad.CopyFrom(frame); bad.images[0].image.data = b"not a png"
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "frame.images[0].image", stream, bad)
        bad = pb.Frame(); bad.CopyFrom(frame)
        bad.images[0].image.CopyFrom(pb.Image(encoding=pb.Image.RAW8, width=16, height=8, data=bytes(128)))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "the camera is 320×240", stream, bad)
        bad = pb.Frame(); bad.CopyFrom(frame); bad.images[0].camera = "middle"
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "'middle' is not a camera", stream, bad)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "filter.particles",
                    calibration.CreateSession, pb.CreateSessionRequest(filter=pb.FilterParameters(particles=10**6)))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "filter.canny_low",
                    calibration.CreateSession, pb.CreateSessionRequest(filter=pb.FilterParameters(canny_low=100)))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "joints",
                    calibration.CreateSession, pb.CreateSessionRequest(joints=["r_elbow", "wrong"]))
        self.expect(grpc.StatusCode.NOT_FOUND, "no robot 'r2d2'",
                    calibration.CreateSession, pb.CreateSessionRequest(robot="r2d2"))
        gaze = pb.Gaze(yaw_deg=math.nan)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "gaze[0].yaw_deg",
                    self.stubs.reachability.Query, pb.QueryRequest(gaze=[gaze]))
        # The session survived every refused frame and still takes a good one.
        estimates = list(stream(frame))
        self.assertEqual(estimates[0].frames, 1)
        calibration.DeleteSession(pb.SessionRef(session_id=session.session_id))

    def test_the_reachability_map_learns_from_reported_outcomes(self):
        pb, reach = self.stubs.pb, self.stubs.reachability
        right = pb.MapRef(arm="right")
        info = reach.DescribeMap(right)
        lower, upper = info.lower, info.upper
        self.assertLess(lower.yaw_deg, upper.yaw_deg)

        def truth(yaw, pitch, vergence):
            # Reachable (R > 0.5) when close (large vergence), best straight ahead.
            return max(0.0, min(1.0, 0.2 + 0.05 * (vergence - 6.0) - 0.004 * abs(yaw + 10.0)))

        grid = [(lower.yaw_deg + (upper.yaw_deg - lower.yaw_deg) * i / 9,
                 lower.pitch_deg + (upper.pitch_deg - lower.pitch_deg) * j / 4,
                 lower.vergence_deg + (upper.vergence_deg - lower.vergence_deg) * k / 7)
                for i in range(10) for j in range(5) for k in range(8)]
        for g in grid * 2:
            answer = reach.ReportOutcome(pb.ReportOutcomeRequest(
                map=right, gaze=pb.Gaze(yaw_deg=g[0], pitch_deg=g[1], vergence_deg=g[2]), r=truth(*g),
                reached=truth(*g) > 0.5))
        self.assertEqual(answer.map.attempts, 2 * len(grid))
        probe = [(-10.0, -15.0, 17.0), (5.0, -10.0, 9.0)]
        results = reach.Query(pb.QueryRequest(map=right, gaze=[
            pb.Gaze(yaw_deg=y, pitch_deg=p, vergence_deg=v) for y, p, v in probe])).results
        for (y, p, v), result in zip(probe, results):
            self.assertAlmostEqual(result.r, truth(y, p, v), delta=0.1)
            self.assertTrue(result.inside)
        self.assertGreater(results[0].gradient_per_deg.vergence_deg, 0.0, "closer is better")
        suggestion = reach.Suggest(pb.SuggestRequest(map=right, gaze=pb.Gaze(yaw_deg=5.0, pitch_deg=-10.0,
                                                                             vergence_deg=9.0)))
        self.assertGreater(suggestion.gaze_velocity_deg_s.vergence_deg, 0.0)
        self.assertTrue(any(abs(v) > 0 for v in [suggestion.torso_yaw_deg_s, suggestion.torso_pitch_deg_s]))
        # κ = 0 climbs R itself, as the paper does; a negative κ is refused.
        on_r = reach.Suggest(pb.SuggestRequest(map=right, gaze=pb.Gaze(yaw_deg=5.0, pitch_deg=-10.0, vergence_deg=9.0),
                                               confidence_weight=0.0))
        self.assertGreater(on_r.gaze_velocity_deg_s.vergence_deg, 0.0)
        self.assertAlmostEqual(on_r.r, suggestion.r)
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "confidence_weight", reach.Suggest,
                    pb.SuggestRequest(map=right, gaze=pb.Gaze(yaw_deg=5.0), confidence_weight=-1.0))
        png = reach.ExportSlice(pb.ExportSliceRequest(map=right, pitch_deg=-10.0)).png
        self.assertEqual(png[:8], b"\x89PNG\r\n\x1a\n")
        blob = reach.SaveMap(right)
        self.assertEqual(json.loads(blob.json)["arm"], "right")
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "not the left arm",
                    reach.LoadMap, pb.MapBlob(map=pb.MapRef(arm="left"), json=blob.json))
        self.assertEqual(reach.LoadMap(blob).attempts, 2 * len(grid))
        self.expect(grpc.StatusCode.NOT_FOUND, "map.arm", reach.DescribeMap, pb.MapRef(arm="middle"))

    def test_reach_select_remembers_the_target_chooses_an_arm_and_steps_towards_it(self):
        pb, reach = self.stubs.pb, self.stubs.reach

        def seen(t, x=-0.30, y=0.12, z=0.27):
            return pb.Observation(time_s=t, x_m=x, y_m=y, z_m=z, axis_x=1.0, sigma1_m=0.015, sigma2_m=0.013,
                                  accurate=True)

        # A target in front of the right shoulder, seen for a second at 12.5 frames/s: the
        # decider tracks it and reaches with the right arm (alone or with the torso).
        for k in range(13):
            answer = reach.Select(pb.SelectRequest(decider="python", time_s=0.08 * k, observations=[seen(0.08 * k)]))
        self.assertEqual(answer.behaviour, "track")
        self.assertIn(answer.strategy, ["right", "right+torso"])
        self.assertEqual(sorted(c.name for c in answer.costs), ["left", "left+torso", "right", "right+torso"])
        self.assertAlmostEqual(answer.target.x_m, -0.30, delta=0.01)
        self.assertFalse(answer.target.memorised)
        self.assertTrue(answer.target.HasField("gaze"), "in gaze coordinates too")
        self.assertGreater(answer.target.gaze.vergence_deg, 0.0)
        # Hidden for half a second: remembered, still chosen for.
        answer = reach.Select(pb.SelectRequest(decider="python", time_s=1.5))
        self.assertTrue(answer.target.memorised)
        self.assertIn(answer.strategy, ["right", "right+torso"])
        # A decider that has seen nothing searches and reaches for nothing.
        empty = reach.Select(pb.SelectRequest(decider="nothing", time_s=0.0))
        self.assertEqual((empty.strategy, empty.behaviour), ("none", "search"))
        self.assertTrue(empty.HasField("search_fixation"))
        # Bad requests name their field and leave the decider as it was.
        bad = seen(2.0)
        bad.x_m = float("nan")
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "observations[0].x_m", reach.Select,
                    pb.SelectRequest(decider="python", time_s=2.0, observations=[bad]))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "time_s", reach.Select,
                    pb.SelectRequest(decider="python", time_s=0.5))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "decider", reach.Select, pb.SelectRequest(time_s=0.0))
        # Step: a control loop on a stream; once an arm is chosen its joints get velocities.
        requests = [pb.SelectRequest(time_s=0.08 * k, observations=[seen(0.08 * k)]) for k in range(13)]
        answers = list(reach.Step(iter(requests)))
        self.assertEqual(len(answers), 13)
        last = answers[-1]
        self.assertIn(last.decision.strategy, ["right", "right+torso"])
        self.assertTrue(last.arm_velocity_deg_s, "the chosen arm moves")
        self.assertEqual(len(last.torso_velocity_deg_s), 3)

    def test_learned_reaching_learns_from_reports_and_blends_its_command(self):
        pb, reaching = self.stubs.pb, self.stubs.reaching
        right = pb.MapRef(arm="right")
        info = reaching.DescribeMaps(right)
        self.assertEqual((len(info.joints), info.som_units, info.forward_map_samples), (4, 400, 0))
        rest, lower, upper = list(info.rest_deg), list(info.lower_deg), list(info.upper_deg)
        target = pb.Gaze(yaw_deg=-10.0, pitch_deg=-15.0, vergence_deg=12.0)
        self.expect(grpc.StatusCode.FAILED_PRECONDITION, "report", reaching.OpenLoopPosture,
                    pb.OpenLoopPostureRequest(map=right, target=target))

        def gaze_of(q):
            """A smooth stand-in for the gaze code that fixates the hand at arm posture q (degrees)."""
            d = [q[k] - rest[k] for k in range(4)]
            return pb.Gaze(yaw_deg=-10.0 + 0.5 * d[0] - 0.2 * d[2] + 3.0 * math.sin(math.radians(2.0 * d[1])),
                           pitch_deg=-15.0 + 0.4 * d[1] + 0.1 * d[3], vergence_deg=12.0 + 0.08 * d[3] - 0.03 * d[0])

        rng = random.Random(4)
        draw = lambda: [rng.uniform(lower[k], upper[k]) for k in range(4)]  # noqa: E731
        for _ in range(800):
            q = draw()
            answer = reaching.ReportObservation(pb.ReportObservationRequest(
                map=right, arm_deg=q, gaze=gaze_of(q), hand_offset_px=pb.StereoPixels(u_right=0.4, u_left=-0.3)))
        self.assertTrue(answer.forward_map_learnt)
        self.assertGreater(answer.som_rate, 0.0)
        self.assertEqual(answer.maps.forward_map_samples, 800)
        # A hand far from the centres teaches the SOM only; an unseen one nothing.
        far = reaching.ReportObservation(pb.ReportObservationRequest(
            map=right, arm_deg=q, gaze=gaze_of(q), hand_offset_px=pb.StereoPixels(u_right=40.0, u_left=30.0)))
        self.assertFalse(far.forward_map_learnt)
        unseen = reaching.ReportObservation(pb.ReportObservationRequest(map=right, arm_deg=q, gaze=gaze_of(q)))
        self.assertEqual((unseen.forward_map_learnt, unseen.som_rate), (False, 0.0))
        # The open loop: postures whose gaze code is the held-out target's.
        errors = []
        for _ in range(10):
            goal = gaze_of(draw())
            posture = reaching.OpenLoopPosture(pb.OpenLoopPostureRequest(map=right, target=goal))
            self.assertEqual(posture.source, pb.OPEN_LOOP_SOURCE_FORWARD_MAP)
            reached = gaze_of(list(posture.arm_deg))
            errors.append(math.dist([reached.yaw_deg, reached.pitch_deg, reached.vergence_deg],
                                    [goal.yaw_deg, goal.pitch_deg, goal.vergence_deg]))
        self.assertLess(sorted(errors)[5], 1.5, f"open-loop gaze errors {errors} (degrees)")
        som = reaching.OpenLoopPosture(pb.OpenLoopPostureRequest(map=right, target=target,
                                                                 source=pb.OPEN_LOOP_SOURCE_SOM, arm_deg=rest))
        self.assertEqual(som.source, pb.OPEN_LOOP_SOURCE_SOM)
        # J (px per degree) the same over the box: perturbations teach J⁺.
        jacobian = [[4.0, -1.0, 0.5, 1.0], [3.8, 0.4, -0.8, 0.1], [0.0, 3.0, 1.0, -1.5]]
        times = lambda dq: [sum(jacobian[i][k] * dq[k] for k in range(4)) for i in range(3)]  # noqa: E731
        for _ in range(20):
            perturbations = []
            for _ in range(10):
                dq = [rng.uniform(-3.0, 3.0) for _ in range(4)]
                du = times(dq)
                perturbations.append(pb.Perturbation(delta_arm_deg=dq, delta_px=pb.StereoPixels(
                    u_right=du[0], u_left=du[1], v_left=du[2])))
            learnt = reaching.ReportPerturbations(pb.ReportPerturbationsRequest(
                map=right, arm_deg=draw(), perturbations=perturbations))
        self.assertEqual(learnt.maps.jacobian_postures, 20)
        self.assertEqual(len(learnt.jacobian_singular_values_px_per_deg), 3)
        error = pb.StereoPixels(u_right=10.0, u_left=8.0, v_left=-3.0)

        def step(seen_for, hand=error):
            return reaching.BlendedStep(pb.BlendedStepRequest(map=right, arm_deg=rest, target=target,
                                                              hand_error_px=hand, hand_seen_for_s=seen_for))

        full, half = step(2.0), step(0.25)
        hidden = reaching.BlendedStep(pb.BlendedStepRequest(map=right, arm_deg=rest, target=target))
        self.assertEqual((full.confidence, half.confidence, hidden.confidence), (1.0, 0.5, 0.0))
        # J·q̇_closed = −k·u: the closed loop drives the image error to zero (k = 5 /s).
        for got, want in zip(times(list(full.closed_deg_s)), [-50.0, -40.0, 15.0]):
            self.assertAlmostEqual(got, want, delta=1.0)
        for k in range(4):
            opened = 4.0 * (hidden.open.arm_deg[k] - rest[k])
            self.assertAlmostEqual(hidden.velocity_deg_s[k], max(-1.5 * 180 / math.pi, min(1.5 * 180 / math.pi, opened)),
                                   places=6)
            self.assertAlmostEqual(half.velocity_deg_s[k], max(-85.95, min(85.95, 0.5 * full.closed_deg_s[k] + 0.5 * opened)),
                                   delta=0.01)
        # Bad requests name their field; the maps go on.
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "arm_deg", reaching.BlendedStep,
                    pb.BlendedStepRequest(map=right, arm_deg=rest[:3], target=target))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "hand_offset_px.u_left", reaching.ReportObservation,
                    pb.ReportObservationRequest(map=right, arm_deg=rest, gaze=target,
                                                hand_offset_px=pb.StereoPixels(u_left=float("nan"))))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "do not span", reaching.ReportPerturbations,
                    pb.ReportPerturbationsRequest(map=right, arm_deg=rest, perturbations=[pb.Perturbation(
                        delta_arm_deg=[1.0, 0.0, 0.0, 0.0], delta_px=pb.StereoPixels(u_right=1.0))]))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "source", reaching.OpenLoopPosture,
                    pb.OpenLoopPostureRequest(map=right, target=target, source=7))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "hand_seen_for_s", step, -1.0)
        blob = reaching.SaveMaps(right)
        self.assertEqual(json.loads(blob.json)["arm"], "right")
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "not the left arm", reaching.LoadMaps,
                    pb.LearnedMapsBlob(map=pb.MapRef(arm="left"), json=blob.json))
        self.expect(grpc.StatusCode.INVALID_ARGUMENT, "json", reaching.LoadMaps,
                    pb.LearnedMapsBlob(map=right, json=blob.json.replace(b'"version":1', b'"version":9')))
        loaded = reaching.LoadMaps(blob)
        self.assertEqual((loaded.forward_map_samples, loaded.jacobian_postures), (800, 20))

    def test_robot_health_and_reflection(self):
        pb = self.stubs.pb
        description = self.stubs.robot.Describe(pb.DescribeRequest())
        self.assertEqual(description.name, "icub-like")
        self.assertIn("r_elbow", [j.name for j in description.joints])
        self.assertEqual([c.name for c in description.cameras], ["left", "right"])
        render = self.stubs.robot.Render(pb.RenderRequest(camera="left"))
        self.assertEqual((render.width, render.height), (320, 240))
        self.assertEqual(render.png[:4], b"\x89PNG")

        health = health_pb2_grpc.HealthStub(self.stubs.channel)
        for service in ["", "bodyschema.v1.Calibration", "bodyschema.v1.Reachability"]:
            status = health.Check(health_pb2.HealthCheckRequest(service=service)).status
            self.assertEqual(status, health_pb2.HealthCheckResponse.SERVING, service)

        reflection = reflection_pb2_grpc.ServerReflectionStub(self.stubs.channel)
        answers = reflection.ServerReflectionInfo(iter([reflection_pb2.ServerReflectionRequest(list_services="")]))
        services = {s.name for answer in answers for s in answer.list_services_response.service}
        for name in ["bodyschema.v1.Calibration", "bodyschema.v1.Reachability", "bodyschema.v1.Reach",
                     "bodyschema.v1.Reaching", "bodyschema.v1.Robot", "bodyschema.v1.HandPose", "bodyschema.v1.Servo",
                     "grpc.health.v1.Health"]:
            self.assertIn(name, services)
        # grpc.reflection.v1, what grpcurl asks first: its messages are v1alpha's on the wire.
        v1 = self.stubs.channel.stream_stream(
            "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
            request_serializer=reflection_pb2.ServerReflectionRequest.SerializeToString,
            response_deserializer=reflection_pb2.ServerReflectionResponse.FromString,
        )
        answers = list(v1(iter([reflection_pb2.ServerReflectionRequest(list_services=""),
                                reflection_pb2.ServerReflectionRequest(
                                    file_containing_symbol="bodyschema.v1.Calibration")])))
        self.assertIn("bodyschema.v1.Calibration", {s.name for s in answers[0].list_services_response.service})
        from google.protobuf import descriptor_pb2
        files = [descriptor_pb2.FileDescriptorProto.FromString(b)
                 for b in answers[1].file_descriptor_response.file_descriptor_proto]
        self.assertIn("bodyschema/v1/calibration.proto", [f.name for f in files])

    def test_a_restart_resumes_sessions_history_and_maps(self):
        pb = self.stubs.pb
        data = os.path.join(self.tmp.name, "data-restart")
        process, address = start_server(data)
        try:
            stubs = client.connect(address)
            session = stubs.calibration.CreateSession(pb.CreateSessionRequest(filter=pb.FilterParameters(**FILTER)))
            ref = pb.SessionRef(session_id=session.session_id)
            frames = [pb.StreamRequest(session_id=session.session_id, frame=client.frame_message(pb, self.set_dir, r))
                      for r in self.records]
            estimates = list(stubs.calibration.Stream(iter(frames[:3])))
            right = pb.MapRef(arm="right")
            for k in range(5):
                stubs.reachability.ReportOutcome(pb.ReportOutcomeRequest(
                    map=right, gaze=pb.Gaze(yaw_deg=-10.0 + k, pitch_deg=-15.0, vergence_deg=12.0), r=0.8,
                    reached=True))
            r_before = stubs.reachability.Query(pb.QueryRequest(map=right, gaze=[
                pb.Gaze(yaw_deg=-8.0, pitch_deg=-15.0, vergence_deg=12.0)])).results[0].r
            history = stubs.calibration.History(pb.HistoryRequest()).entries
            # Perturbations are stored at once; observations at most every 5 s, and at a stop.
            rest = list(stubs.reaching.DescribeMaps(right).rest_deg)
            perturbations = [pb.Perturbation(delta_arm_deg=[2.0 if j == k else 0.5 for j in range(4)],
                                             delta_px=pb.StereoPixels(u_right=k + 1.0, u_left=2.0 - k, v_left=k * k))
                             for k in range(5)]
            stubs.reaching.ReportPerturbations(pb.ReportPerturbationsRequest(
                map=right, arm_deg=rest, perturbations=perturbations))
            stubs.channel.close()
            for how in ["SIGKILL", "SIGTERM"]:
                if how == "SIGKILL":
                    process.kill()
                    process.wait()
                    process.stdout.close()
                else:
                    stop_server(process)
                process, address = start_server(data)
                stubs = client.connect(address)
                self.assertEqual(stubs.calibration.GetEstimate(ref), estimates[-1], how)
                self.assertEqual(list(stubs.calibration.History(pb.HistoryRequest()).entries), list(history), how)
                self.assertEqual(stubs.reachability.DescribeMap(right).attempts, 5, how)
                r_after = stubs.reachability.Query(pb.QueryRequest(map=right, gaze=[
                    pb.Gaze(yaw_deg=-8.0, pitch_deg=-15.0, vergence_deg=12.0)])).results[0].r
                self.assertEqual(r_after, r_before, how)
                self.assertEqual(stubs.reaching.DescribeMaps(right).jacobian_postures, 1, how)
                stubs.channel.close()
            stubs = client.connect(address)
            for k in range(3):
                stubs.reaching.ReportObservation(pb.ReportObservationRequest(
                    map=right, arm_deg=rest, gaze=pb.Gaze(yaw_deg=-10.0 + k, pitch_deg=-15.0, vergence_deg=12.0),
                    hand_offset_px=pb.StereoPixels()))
            learnt = stubs.reaching.SaveMaps(right).json
            stubs.channel.close()
            stop_server(process)
            process, address = start_server(data)
            stubs = client.connect(address)
            self.assertEqual(stubs.reaching.DescribeMaps(right).forward_map_samples, 3)
            self.assertEqual(stubs.reaching.SaveMaps(right).json, learnt, "stored when the server stopped")
            stubs.channel.close()
            # The resumed session goes on taking frames.
            stubs = client.connect(address)
            more = list(stubs.calibration.Stream(iter(frames[3:4])))
            self.assertEqual(more[0].frames, 4)
            entries = stubs.calibration.History(pb.HistoryRequest()).entries
            self.assertEqual(len(entries), len(history) + 1)
            self.assertLessEqual(entries[0].published_s, entries[-1].published_s)
            self.assertEqual(len(stubs.calibration.History(pb.HistoryRequest(from_s=entries[-1].published_s)).entries), 1)
        finally:
            stop_server(process)

    def test_sixteen_clients_streaming_at_once_all_get_their_answers(self):
        pb = self.stubs.pb
        frames = [client.frame_message(pb, self.set_dir, r) for r in self.records[:2]]
        results, errors = {}, []

        def run(k):
            try:
                stubs = client.connect(self.address)
                seed = 10 + k % 4
                session = stubs.calibration.CreateSession(pb.CreateSessionRequest(
                    filter=pb.FilterParameters(particles=20, seed=seed, window=1)))
                answers = list(stubs.calibration.Stream(
                    pb.StreamRequest(session_id=session.session_id, frame=f) for f in frames))
                results[k] = (seed, answers)
                stubs.calibration.DeleteSession(pb.SessionRef(session_id=session.session_id))
                stubs.channel.close()
            except Exception as e:  # noqa: BLE001 - reported below with the client's number
                errors.append((k, e))

        threads = [threading.Thread(target=run, args=(k,)) for k in range(16)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=1200)
        self.assertEqual(errors, [])
        self.assertEqual(len(results), 16)
        by_seed = {}
        for seed, answers in results.values():
            self.assertEqual([a.frames for a in answers], [1, 2])
            offsets = [(o.joint, o.offset_deg) for o in answers[-1].candidate_offsets]
            by_seed.setdefault(seed, []).append(offsets)
        # The same seed and frames give the same estimate however the sessions interleave.
        for seed, runs in by_seed.items():
            self.assertEqual(len(runs), 4)
            for other in runs[1:]:
                self.assertEqual(other, runs[0], f"seed {seed}")
        self.assertNotEqual(by_seed[10][0], by_seed[11][0])

    def test_tls_is_required_off_loopback_and_served_with_a_certificate(self):
        refused = subprocess.run([BINARY, "serve", "--listen", "0.0.0.0:0", "--data-dir",
                                  os.path.join(self.tmp.name, "data-open")],
                                 capture_output=True, text=True, timeout=600)
        self.assertNotEqual(refused.returncode, 0)
        self.assertIn("--insecure", refused.stderr)
        cert, key = self_signed_certificate()
        cert_file, key_file = os.path.join(self.tmp.name, "cert.pem"), os.path.join(self.tmp.name, "key.pem")
        with open(cert_file, "wb") as f:
            f.write(cert)
        with open(key_file, "wb") as f:
            f.write(key)
        process, address = start_server(os.path.join(self.tmp.name, "data-tls"), "--tls-cert", cert_file,
                                        "--tls-key", key_file)
        try:
            pb = self.stubs.pb
            credentials = grpc.ssl_channel_credentials(root_certificates=cert)
            secure = grpc.secure_channel(address, credentials, options=[("grpc.ssl_target_name_override", "localhost")])
            robot = client.robot_pb2_grpc.RobotStub(secure)
            self.assertEqual(robot.Describe(pb.DescribeRequest(), timeout=60).name, "icub-like")
            plain = client.robot_pb2_grpc.RobotStub(grpc.insecure_channel(address))
            with self.assertRaises(grpc.RpcError):
                plain.Describe(pb.DescribeRequest(), timeout=10)
            secure.close()
        finally:
            stop_server(process)

    def test_a_token_is_required_when_configured(self):
        token_file = os.path.join(self.tmp.name, "token")
        with open(token_file, "w") as f:
            f.write("s3cret\n")
        process, address = start_server(os.path.join(self.tmp.name, "data-token"), "--token-file", token_file)
        try:
            pb = self.stubs.pb
            for stubs in [client.connect(address), client.connect(address, token="wrong")]:
                self.expect(grpc.StatusCode.UNAUTHENTICATED, "Bearer", stubs.robot.Describe, pb.DescribeRequest())
                self.expect(grpc.StatusCode.UNAUTHENTICATED, "Bearer", stubs.calibration.CreateSession,
                            pb.CreateSessionRequest())
            good = client.connect(address, token="s3cret")
            self.assertEqual(good.robot.Describe(pb.DescribeRequest()).name, "icub-like")
            self.assertEqual(len(good.calibration.ListSessions(pb.ListSessionsRequest()).sessions), 0,
                             "refused calls created nothing")
        finally:
            stop_server(process)


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--server", help="the bodyschema binary (default target/debug/bodyschema)")
    args, rest = parser.parse_known_args()
    if args.server:
        BINARY = args.server
    unittest.main(argv=[sys.argv[0], *rest], verbosity=2)
