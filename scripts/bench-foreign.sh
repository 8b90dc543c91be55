#!/usr/bin/env bash
# The foreign-image benchmark (issue 41): sets whose pixels PyBullet's TinyRenderer drew from
# the robots' URDFs, in four image configurations (shaded, cluttered, occluded, camera; see
# scripts/foreign/render_set.py), both robots (the bundled iCub-like one and pyCub's iCub),
# both arms, the default offsets and offsets drawn within ±15°. Calibrated with the online
# estimate and scored against a truth file the calibration never sees, with PyBullet's
# kinematics. Prints one JSON line per set, then the summary (per robot and configuration:
# sets meeting median <= 0.5°, max <= 2°, hand <= 3 mm; sets published not_converged; sets
# worse than uncalibrated; the worst set; time per frame), the intervals' coverage, and the
# CPU. Not part of `make test` (about 45 min on 2 cores); a fixed-seed slice is
# (tests/tests/foreign_images.rs).
#
#   scripts/bench-foreign.sh                       # the whole matrix, 32 sets
#   scripts/bench-foreign.sh --robots icub-like --configurations cluttered --repeats 3
#   BENCH_DIR=/tmp/foreign scripts/bench-foreign.sh --help
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/install-deps.sh
bash scripts/fetch-descriptions.sh
cargo build --release -q -p bodyschema
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
exec .venv-foreign/bin/python scripts/foreign/bench.py --dir "${BENCH_DIR:-$root/target/bench-foreign}" "$@"
