#!/usr/bin/env bash
# The learned-reaching benchmark: `reach learn-arm` (the James protocol: forward map, learned
# Jacobian, reaches) and `reach occlusion` (online SOM, occlusions, blending) for each seed.
# Prints one JSON object on stdout: per seed the acceptance's figures, and the worst seed for
# each target.
#
#   scripts/bench-learned-reaching.sh [SEEDS (default "1 2 3 4 5")]
set -euo pipefail
seeds=${1:-"1 2 3 4 5"}
dir=${BENCH_DIR:-target/bench-learned-reaching}
bin=${BODYSCHEMA:-target/release/bodyschema}
mkdir -p "$dir"
for seed in $seeds; do
  echo "bench-learned-reaching: seed $seed" >&2
  "$bin" reach learn-arm --seed "$seed" --json "$dir/learn-arm-$seed.json" --plots "$dir/plots-$seed" >&2
  "$bin" reach occlusion --seed "$seed" --json "$dir/occlusion-$seed.json" --plots "$dir/plots-$seed" >&2
done
out="$dir/bench-learned-reaching.json"
python3 - "$dir" $seeds > "$out" <<'PY'
import json, sys
d, seeds = sys.argv[1], sys.argv[2:]
arm_keys = ["forward_map_mse_deg2", "forward_map_mse_sum_deg2", "jacobian_mse", "jacobian_nmse", "jacobian_mse_noise_free",
            "reached_fraction", "open_loop_median_error_mm", "final_median_error_mm", "path_ratio_median",
            "uncalibrated_median_error_mm", "calibrated_median_error_mm", "train_samples"]
occ_keys = ["som_coverage", "hand_occluded_median_error_mm", "hand_and_eye_occluded_median_error_mm",
            "hand_and_eye_occluded_som_median_error_mm", "all_visible_median_error_mm", "blend_peak_accel_ratio"]
runs = []
for s in seeds:
    a = json.load(open(f"{d}/learn-arm-{s}.json"))
    o = json.load(open(f"{d}/occlusion-{s}.json"))
    runs.append({"seed": int(s), **{k: a[k] for k in arm_keys}, **{k: o[k] for k in occ_keys}})
worst = {
    "worst_forward_map_mse_deg2": max(r["forward_map_mse_deg2"] for r in runs),
    "worst_jacobian_mse": max(r["jacobian_mse"] for r in runs),
    "worst_reached_fraction": min(r["reached_fraction"] for r in runs),
    "worst_open_loop_median_error_mm": max(r["open_loop_median_error_mm"] for r in runs),
    "worst_path_ratio_median": max(r["path_ratio_median"] for r in runs),
    "worst_som_coverage": min(r["som_coverage"] for r in runs),
    "worst_hand_occluded_lwpr_mm": max(r["hand_occluded_median_error_mm"]["lwpr"] for r in runs),
    "worst_hand_occluded_som_mm": max(r["hand_occluded_median_error_mm"]["som"] for r in runs),
    "worst_hand_and_eye_occluded_mm": max(r["hand_and_eye_occluded_median_error_mm"] for r in runs),
    "worst_blend_peak_accel_ratio": max(r["blend_peak_accel_ratio"] for r in runs),
}
machine = json.load(open(f"{d}/learn-arm-{seeds[0]}.json")).get("machine")
print(json.dumps({"benchmark": "learned-reaching", "machine": machine, "runs": runs, "summary": worst}, indent=1))
PY
cat "$out"
