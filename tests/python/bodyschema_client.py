"""A small Python client of the bodyschema gRPC service, built from the same .proto files.

    from bodyschema_client import connect
    stubs = connect("127.0.0.1:50051", token=None)
    session = stubs.calibration.CreateSession(stubs.pb.CreateSessionRequest())

The stubs are generated with grpcio-tools into tests/python/generated/ on first import.
"""

import os
import subprocess
import sys
import types

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
PROTO_ROOT = os.path.join(REPO, "proto")
GENERATED = os.path.join(HERE, "generated")
PROTOS = ["common", "robot", "calibration", "hand", "reachability", "reach", "reaching"]


def generate():
    """Runs grpcio-tools' protoc over proto/bodyschema/v1/*.proto (when any is newer)."""
    sources = [os.path.join(PROTO_ROOT, "bodyschema", "v1", f"{name}.proto") for name in PROTOS]
    stamp = os.path.join(GENERATED, ".stamp")
    if os.path.exists(stamp) and all(os.path.getmtime(s) <= os.path.getmtime(stamp) for s in sources):
        return
    os.makedirs(GENERATED, exist_ok=True)
    subprocess.run(
        [sys.executable, "-m", "grpc_tools.protoc", f"-I{PROTO_ROOT}", f"--python_out={GENERATED}",
         f"--grpc_python_out={GENERATED}", *sources],
        check=True,
    )
    for folder in ["bodyschema", os.path.join("bodyschema", "v1")]:
        open(os.path.join(GENERATED, folder, "__init__.py"), "a").close()
    open(stamp, "w").close()


generate()
sys.path.insert(0, GENERATED)

import grpc  # noqa: E402
from bodyschema.v1 import (  # noqa: E402
    calibration_pb2, calibration_pb2_grpc, common_pb2, hand_pb2, hand_pb2_grpc, reach_pb2, reach_pb2_grpc,
    reachability_pb2, reachability_pb2_grpc, reaching_pb2, reaching_pb2_grpc, robot_pb2, robot_pb2_grpc,
)


class _Token(grpc.AuthMetadataPlugin):
    def __init__(self, token):
        self.token = token

    def __call__(self, context, callback):
        callback((("authorization", f"Bearer {self.token}"),), None)


def channel(address, token=None):
    """An insecure loopback channel, with `authorization: Bearer TOKEN` on every call."""
    if token is None:
        return grpc.insecure_channel(address)
    # Call credentials need a secure channel in grpcio; loopback has a local one.
    credentials = grpc.composite_channel_credentials(
        grpc.local_channel_credentials(), grpc.metadata_call_credentials(_Token(token))
    )
    return grpc.secure_channel(address, credentials)


def connect(address, token=None):
    """Stubs of every bodyschema service on one channel, and the message modules as `pb`."""
    ch = channel(address, token)
    pb = types.SimpleNamespace()
    for module in [common_pb2, robot_pb2, calibration_pb2, hand_pb2, reachability_pb2, reach_pb2, reaching_pb2]:
        for name in dir(module):
            if not name.startswith("_"):
                setattr(pb, name, getattr(module, name))
    return types.SimpleNamespace(
        channel=ch,
        pb=pb,
        robot=robot_pb2_grpc.RobotStub(ch),
        calibration=calibration_pb2_grpc.CalibrationStub(ch),
        hand=hand_pb2_grpc.HandPoseStub(ch),
        servo=hand_pb2_grpc.ServoStub(ch),
        reachability=reachability_pb2_grpc.ReachabilityStub(ch),
        reach=reach_pb2_grpc.ReachStub(ch),
        reaching=reaching_pb2_grpc.ReachingStub(ch),
    )


def frame_message(pb, set_dir, record):
    """A Calibration frame from one line of a recorded set's frames.jsonl."""
    encoders = pb.Encoders(ports=[pb.PortReading(port=p, values_deg=v) for p, v in record["encoders"].items()])
    images = []
    for camera, file in record["images"].items():
        with open(os.path.join(set_dir, file), "rb") as f:
            images.append(pb.CameraImage(camera=camera, image=pb.Image(encoding=pb.Image.PNG, data=f.read())))
    return pb.Frame(timestamp_s=record["timestamp"], encoders=encoders, images=images)
