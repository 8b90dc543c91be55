#!/usr/bin/env bash
# The strategy-selection benchmark: `reach strategy` (single decisions for 125 targets, the
# sweep against the oracle, the boundary hold, occlusions, searches, the selection cycle's
# time) for each seed. Prints one JSON object on stdout: per seed the acceptance's figures,
# and a summary (worst seed for each target, mean for the rest).
#
#   scripts/bench-strategy.sh [SEEDS (default "1 2 3 4 5")]
set -euo pipefail
seeds=${1:-"1 2 3 4 5"}
dir=${BENCH_DIR:-target/bench-strategy}
bin=${BODYSCHEMA:-target/release/bodyschema}
mkdir -p "$dir"
for seed in $seeds; do
  echo "bench-strategy: seed $seed" >&2
  "$bin" reach strategy --seed "$seed" --json "$dir/strategy-$seed.json" --plots "$dir/plots-$seed" >&2
done
out="$dir/bench-strategy.json"
python3 - "$dir" $seeds > "$out" <<'PY'
import json, statistics, sys
d, seeds = sys.argv[1], sys.argv[2:]
keys = ["success_rate", "wrong_none_rate", "mean_abs_r_error", "oracle_agreement", "boundary_switches",
        "boundary_switches_without_hysteresis", "boundary_cost_gap_std", "occlusion_bridge_error_mm",
        "occlusion_mean_error_mm", "search_fixations_mean", "select_us", "select_max_us", "reachable_targets",
        "reachable_reached", "targets"]
runs = []
for s in seeds:
    r = json.load(open(f"{d}/strategy-{s}.json"))
    runs.append({"seed": int(s), "machine": r.get("machine"), **{k: r[k] for k in keys}})
worst = {"success_rate": min, "oracle_agreement": min, "wrong_none_rate": max, "mean_abs_r_error": max,
         "boundary_switches": max, "occlusion_bridge_error_mm": max, "search_fixations_mean": max, "select_us": max}
summary = {f"worst_{k}": f(r[k] for r in runs) for k, f in worst.items()}
summary["boundary_switches_without_hysteresis_mean"] = statistics.fmean(
    r["boundary_switches_without_hysteresis"] for r in runs)
summary["reachable_reached"] = f"{sum(r['reachable_reached'] for r in runs)} of {sum(r['reachable_targets'] for r in runs)}"
print(json.dumps({"benchmark": "strategy", "machine": runs[0]["machine"], "runs": runs, "summary": summary}, indent=1))
PY
cat "$out"
