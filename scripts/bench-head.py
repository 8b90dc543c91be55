#!/usr/bin/env python3
"""The head-calibration benchmark: sets of the bundled robot whose eye encoders and cameras
are off (eye encoder offsets of eyes_tilt, eyes_version and eyes_vergence within ±2°, each
camera rotated within ±1° about each axis, drawn from the seed), the head scanning slowly,
the arm's offsets the profile's default or drawn within ±15°; each set calibrated with
`--calibrate-head` and without, each result scored by `evaluate` against the truth.

Prints one JSON object on stdout: per run, both calibrations' arm errors, hand error, each
camera's orientation error (the eye encoders' and the mounting errors together, against the
calibrated camera) and time per frame; then a summary.

    scripts/bench-head.py [--seeds 1,2,3,4,5] [--frames 60] [--head-motion scan|track|still]
                          [--dir target/bench-head] [--bodyschema target/release/bodyschema]
"""

import argparse
import json
import os
import random
import statistics
import subprocess
import sys

ARM_TARGETS = {"median_abs_error_deg": 0.5, "max_abs_error_deg": 2.0, "hand_position_error_mm": 3.0}
CAMERA_TARGET_DEG = 0.2
EYE_VALUES = ["eyes_tilt", "eyes_version", "eyes_vergence"]


def run(command):
    subprocess.run(command, check=True, stdout=sys.stderr, stderr=sys.stderr)


def arm_joints(binary):
    info = subprocess.run([binary, "model", "info", "--json", "-"], check=True, capture_output=True, text=True)
    return json.loads(info.stdout)["arms"][0]["joints"]


def calibrate_and_score(binary, set_dir, name, head):
    result = os.path.join(set_dir, f"result-{name}.json")
    evaluation = os.path.join(set_dir, f"evaluation-{name}.json")
    run([binary, "calibrate", set_dir, "--out", result] + (["--calibrate-head"] if head else []))
    run([binary, "evaluate", set_dir, result, "--json", evaluation])
    r, e = json.load(open(result)), json.load(open(evaluation))
    cameras = e.get("camera_orientation_error_deg", {})
    meets_arm = all(e[k] <= limit for k, limit in ARM_TARGETS.items())
    return {
        "state": r["state"],
        "median_abs_error_deg": e["median_abs_error_deg"],
        "max_abs_error_deg": e["max_abs_error_deg"],
        "hand_position_error_mm": e["hand_position_error_mm"],
        "uncalibrated_hand_position_error_mm": e["uncalibrated_hand_position_error_mm"],
        "camera_orientation_error_deg": cameras,
        "uncalibrated_camera_orientation_error_deg": e.get("uncalibrated_camera_orientation_error_deg", {}),
        "head_abs_error_deg": e.get("head_abs_error_deg", {}),
        "meets_arm_targets": meets_arm,
        "cameras_within_target": all(v <= CAMERA_TARGET_DEG for v in cameras.values()),
        "seconds_per_frame": r["seconds_per_frame"],
        "adapter": r["adapter"],
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="1,2,3,4,5")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--head-motion", default="scan", choices=["scan", "track", "still"])
    parser.add_argument("--dir", default="target/bench-head")
    parser.add_argument("--bodyschema", default=os.environ.get("BODYSCHEMA", "target/release/bodyschema"))
    args = parser.parse_args()
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    os.makedirs(args.dir, exist_ok=True)
    joints = arm_joints(args.bodyschema)
    runs = []
    for seed in [int(s) for s in args.seeds.split(",") if s]:
        draw = random.Random(2000 + seed)
        eyes = ",".join(f"{v}={draw.uniform(-2, 2):.2f}" for v in EYE_VALUES)
        rotations = [f"{c}=" + ",".join(f"{draw.uniform(-1, 1):.2f}" for _ in range(3)) for c in ["left", "right"]]
        arm = ",".join(f"{j}={draw.uniform(-15, 15):.2f}" for j in joints)
        for kind in ["default", "random"]:
            set_dir = os.path.join(args.dir, f"{kind}-{seed}")
            print(f"bench-head: seed {seed}, {kind} arm offsets", file=sys.stderr)
            simulate = [args.bodyschema, "simulate", "--out", set_dir, "--frames", str(args.frames), "--seed", str(seed),
                        "--head-motion", args.head_motion, "--head-offsets", eyes]
            for rotation in rotations:
                simulate += ["--camera-rotation-deg", rotation]
            if kind == "random":
                simulate += ["--offsets", arm]
            run(simulate)
            runs.append({
                "set": set_dir,
                "seed": seed,
                "arm_offsets": kind,
                "head_truth_deg": {k: v for k, v in json.load(open(os.path.join(set_dir, "ground_truth.json")))["offsets_deg"].items() if k not in joints},
                "with_head": calibrate_and_score(args.bodyschema, set_dir, "head", True),
                "arm_only": calibrate_and_score(args.bodyschema, set_dir, "arm", False),
            })

    def summary(key):
        results = [r[key] for r in runs]
        return {
            "meet_arm_targets": sum(r["meets_arm_targets"] for r in results),
            "cameras_within_0.2deg": sum(r["cameras_within_target"] for r in results),
            "hand_mm_median": statistics.median(r["hand_position_error_mm"] for r in results),
            "hand_mm_max": max(r["hand_position_error_mm"] for r in results),
            "camera_error_deg_max": max(max(r["camera_orientation_error_deg"].values(), default=0.0) for r in results),
            "seconds_per_frame_median": statistics.median(r["seconds_per_frame"] for r in results),
        }

    report = {
        "runs": runs,
        "summary": {
            "runs": len(runs),
            "head_motion": args.head_motion,
            "frames": args.frames,
            "with_head": summary("with_head"),
            "arm_only": summary("arm_only"),
        },
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
