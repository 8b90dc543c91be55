#!/usr/bin/env bash
# The reachability benchmarks: `reach learn` (the map's NMSE after 25/50/200/500 attempts)
# and `reach wholebody` (targets brought into reach, |R_actual − R_estimated|) for each seed.
# Prints one JSON object on stdout; with RESULTS_MD=FILE it also rewrites that file's
# generated table (docs/RESULTS.md, section "bench-reach").
#
#   scripts/bench-reach.sh [SEEDS (default "1 2 3 4 5")]
set -euo pipefail
seeds=${1:-"1 2 3 4 5"}
dir=${BENCH_DIR:-target/bench-reach}
bin=${BODYSCHEMA:-target/release/bodyschema}
mkdir -p "$dir"
for seed in $seeds; do
  echo "bench-reach: seed $seed" >&2
  "$bin" reach learn --seed "$seed" --json "$dir/learn-$seed.json" >&2
  "$bin" reach wholebody --seed "$seed" --json "$dir/wholebody-$seed.json" >&2
done
out="$dir/bench-reach.json"
python3 - "$dir" $seeds > "$out" <<'PY'
import json, statistics, sys
d, seeds = sys.argv[1], sys.argv[2:]
learn = [json.load(open(f"{d}/learn-{s}.json")) for s in seeds]
body = [json.load(open(f"{d}/wholebody-{s}.json")) for s in seeds]
checkpoints = sorted(learn[0]["nmse_after"], key=int)
summary = {
    "nmse_after_mean": {c: statistics.fmean(r["nmse_after"][c] for r in learn) for c in checkpoints},
    "reached": sum(b["reached"] for b in body), "targets": sum(b["attempts"] for b in body),
    "mean_abs_r_error": statistics.fmean(b["mean_abs_r_error"] for b in body),
}
print(json.dumps({"benchmark": "reach", "machine": learn[0].get("machine"), "learn": learn, "wholebody": body,
                  "summary": summary}, indent=1))
PY
cat "$out"
if [ -n "${RESULTS_MD:-}" ]; then
  python3 "$(dirname "$0")/results_table.py" bench-reach "$out" "$RESULTS_MD"
fi
