#!/usr/bin/env bash
# The calibration acceptance benchmark: for each seed, simulate a set, calibrate it and
# evaluate it against its ground truth, with the default offsets and with random offsets
# within ±15°. Prints one JSON object (per-run figures and their summary) on stdout: the
# result's final estimate (the online one unless CALIBRATE_FLAGS has --offline) and, under
# "online", the last estimate the session published, each scored by `evaluate`, and the
# wall time of each calibration (seconds_total), and whether the validation gate put the
# estimate in force ("state": converged; not_converged keeps the prior, scored as such).
#
#   scripts/bench-calibration.sh [--urdf FILE] [--profile FILE] [--arm NAME]
#                                [SEEDS (default "1 2 3 4 5")] [FRAMES (default 60)]
#
# Without --urdf the bundled robot is used; --profile defaults to the one beside the URDF,
# --arm to the profile's first arm.
#
# Work files go to ${BENCH_DIR:-target/bench-calibration}. Extra calibrate flags can be
# passed in CALIBRATE_FLAGS (for example "--particles 400"). With RESULTS_MD=FILE the run
# also rewrites that file's generated table (docs/RESULTS.md, section "bench-calibration").
set -euo pipefail
urdf=()
profile=()
arm_flag=()
while [ $# -gt 0 ]; do
  case "$1" in
    --urdf) urdf=("$2"); shift 2 ;;
    --profile) profile=(--profile "$2"); shift 2 ;;
    --arm) arm_flag=(--arm "$2"); shift 2 ;;
    *) break ;;
  esac
done
robot=("${urdf[@]}" "${profile[@]}")
seeds=${1:-"1 2 3 4 5"}
frames=${2:-60}
dir=${BENCH_DIR:-target/bench-calibration}
bin=${BODYSCHEMA:-target/release/bodyschema}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
mkdir -p "$dir"
# The arm's joints, for the random offsets.
mapfile -t joints < <("$bin" model info "${robot[@]}" --json - 2>/dev/null | python3 -c "
import json, sys
info = json.load(sys.stdin); arm = sys.argv[1]
arms = [a for a in info['arms'] if not arm or a['name'] == arm]
print('\n'.join(arms[0]['joints']))" "${arm_flag[1]:-}")
[ ${#joints[@]} -gt 0 ] || { echo "bench-calibration: the profile has no such arm" >&2; exit 1; }
runs=()
for seed in $seeds; do
  # Random offsets within ±15°, reproducible from the seed.
  random=$(python3 -c "import random,sys; r=random.Random(1000+int(sys.argv[1])); print(','.join(f'{j}={r.uniform(-15,15):.2f}' for j in sys.argv[2:]))" "$seed" "${joints[@]}")
  for kind in default random; do
    set_dir="$dir/$kind-$seed"
    offsets=()
    [ "$kind" = random ] && offsets=(--offsets "$random")
    echo "bench-calibration: seed $seed, $kind offsets" >&2
    "$bin" simulate "${robot[@]}" "${arm_flag[@]}" --out "$set_dir" --frames "$frames" --seed "$seed" "${offsets[@]}" >&2
    # shellcheck disable=SC2086
    "$bin" calibrate "$set_dir" "${robot[@]}" --out "$set_dir/result.json" --seed "$seed" ${CALIBRATE_FLAGS:-} >&2
    "$bin" evaluate "$set_dir" "$set_dir/result.json" "${robot[@]}" --json "$set_dir/evaluation.json" \
      --csv "$set_dir/error_vs_frames.csv" --plot "$set_dir/error_vs_frames.png" >&2
    "$bin" evaluate "$set_dir" "$set_dir/result.json" "${robot[@]}" --estimate online \
      --json "$set_dir/evaluation-online.json" >&2
    runs+=("$set_dir")
  done
done
out="$dir/bench-calibration.json"
python3 - "${runs[@]}" > "$out" <<'PY'
import json, os, statistics, sys
runs = []
for d in sys.argv[1:]:
    e = json.load(open(f"{d}/evaluation.json")); r = json.load(open(f"{d}/result.json"))
    o = json.load(open(f"{d}/evaluation-online.json"))
    runs.append({"set": d, "estimate": r["estimate"], "state": r.get("state"), "reason": r.get("reason"),
                 "seconds_total": r["seconds_total"],
                 "median_abs_error_deg": e["median_abs_error_deg"], "max_abs_error_deg": e["max_abs_error_deg"],
                 "hand_position_error_mm": e["hand_position_error_mm"],
                 "online": {k: o[k] for k in ["median_abs_error_deg", "max_abs_error_deg", "hand_position_error_mm", "abs_error_deg"]},
                 "uncalibrated_hand_position_error_mm": e["uncalibrated_hand_position_error_mm"],
                 "fingertip_reprojection_px": e["fingertip_reprojection_px"], "abs_error_deg": e["abs_error_deg"],
                 "seconds_per_frame": r["seconds_per_frame"], "particles": r["settings"]["particles"], "adapter": r["adapter"],
                 "search_adopted": (r.get("search") or {}).get("adopted"),
                 "search_seconds": (r.get("search") or {}).get("seconds"),
                 "refine_seconds": (r.get("refine") or {}).get("seconds")})
def summary(key, of=lambda r: r):
    v = [of(r)[key] for r in runs]
    return {"median": statistics.median(v), "max": max(v), "mean": statistics.fmean(v)}
def meets(r):
    return r["median_abs_error_deg"] <= 0.5 and r["max_abs_error_deg"] <= 2.0 and r["hand_position_error_mm"] <= 3.0
keys = ["median_abs_error_deg", "max_abs_error_deg", "hand_position_error_mm"]
met = [meets(r) for r in runs]
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "unknown CPU")
print(json.dumps({"benchmark": "calibration", "machine": f"{cpu}, {os.cpu_count()} cores", "runs": runs,
                  "summary": {k: summary(k) for k in keys + ["seconds_per_frame", "seconds_total"]},
                  "online_summary": {k: summary(k, lambda r: r["online"]) for k in keys},
                  "converged": sum(r["state"] == "converged" for r in runs),
                  "targets_met": sum(met), "online_targets_met": sum(meets(r["online"]) for r in runs), "of": len(met)}, indent=1))
PY
cat "$out"
if [ -n "${RESULTS_MD:-}" ]; then
  python3 "$(dirname "$0")/results_table.py" bench-calibration "$out" "$RESULTS_MD"
fi
