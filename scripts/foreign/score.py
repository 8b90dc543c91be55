#!/usr/bin/env python3
"""Scores a bodyschema calibration of a foreign set against the truth render_set.py wrote.

Independent of bodyschema's code: the hand's error is measured with PyBullet's forward
kinematics of the URDF, the same that placed the arm in the images. Prints one JSON object:
the per-joint errors of the estimate in force (`offsets_deg` of result.json), their median
and maximum, the mean over the frames of the hand's position error with the estimate and
with no calibration, whether each true error falls inside the reported 95 % interval, the
published state, and whether the set meets the targets (median <= 0.5 deg, max <= 2 deg,
hand <= 3 mm) or, when the prior was kept, whether that was said.
"""

import argparse
import json
import math
import statistics
import sys
import tomllib

import numpy as np
import pybullet as pb

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from render_set import Robot  # noqa: E402

TARGETS = {"median_deg": 0.5, "max_deg": 2.0, "hand_mm": 3.0}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("set", help="the foreign set (its manifest and encoders)")
    parser.add_argument("truth", help="render_set.py's truth file")
    parser.add_argument("result", help="bodyschema calibrate's result.json")
    parser.add_argument("--urdf", required=True)
    parser.add_argument("--profile", required=True)
    parser.add_argument("--package-path", default="")
    parser.add_argument("--name", default="", help="the set's name in the JSON")
    args = parser.parse_args()

    with open(args.profile, "rb") as f:
        profile = tomllib.load(f)
    with open(args.truth) as f:
        truth = json.load(f)
    with open(args.result) as f:
        result = json.load(f)
    with open(f"{args.set}/frames.jsonl") as f:
        frames = [json.loads(line) for line in f if line.strip()]
    arm = next(a for a in profile["arms"] if a["name"] == truth["arm"])

    estimate = result["offsets_deg"]
    true_offsets = truth["offsets_deg"]
    errors = {j: abs(estimate.get(j, 0.0) - true_offsets[j]) for j in true_offsets}
    std = result.get("published", {}).get("std_deg") or result.get("std_deg") or {}
    inside = {j: errors[j] <= 1.96 * std[j] for j in errors if j in std}

    pb.connect(pb.DIRECT)
    robot = Robot(args.urdf, [p for p in args.package_path.split(":") if p], profile)
    hand_mm, raw_mm = [], []
    for frame, true_frame in zip(frames, truth["frames"]):
        measured = robot.joint_values_deg(frame["encoders"])

        def hand_at(offsets):
            joints = dict(measured)
            for name, offset in offsets.items():
                joints[name] = joints.get(name, 0.0) + offset
            robot.set_joints_deg(joints)
            return robot.link_pose(arm["hand"])[:3, 3]

        real = np.array(true_frame["hand_position_m"])
        hand_mm.append(1000 * float(np.linalg.norm(hand_at(estimate) - real)))
        raw_mm.append(1000 * float(np.linalg.norm(hand_at({}) - real)))
    pb.disconnect()

    median = statistics.median(errors.values())
    worst = max(errors.values())
    hand = statistics.mean(hand_mm)
    raw = statistics.mean(raw_mm)
    state = result.get("state", "converged")
    meets = median <= TARGETS["median_deg"] and worst <= TARGETS["max_deg"] and hand <= TARGETS["hand_mm"]
    report = {
        "set": args.name or args.set,
        "configuration": truth["configuration"],
        "arm": truth["arm"],
        "state": state,
        "reason": result.get("reason"),
        "median_deg": round(median, 3),
        "max_deg": round(worst, 3),
        "hand_mm": round(hand, 2),
        "hand_uncalibrated_mm": round(raw, 2),
        "meets_targets": meets,
        # What the robot would use: the estimate in force (the prior when not converged).
        "worse_than_uncalibrated": hand > raw,
        "ok": meets or (state == "not_converged" and hand <= raw),
        "inside_95": sum(inside.values()),
        "intervals": len(inside),
        "confidence": result.get("confidence"),
        "seconds_per_frame": result.get("seconds_per_frame"),
        "errors_deg": {j: round(e, 3) for j, e in errors.items()},
    }
    print(json.dumps(report))


if __name__ == "__main__":
    main()
