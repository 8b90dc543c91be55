#!/usr/bin/env bash
# Runs the parsers' property tests (service/tests/parser_fuzz.rs: URDF, meshes, profiles,
# yarpdatadumper logs, PPM/PNG/JPEG, map JSON, filter snapshots) for a bounded time.
#
#   scripts/fuzz-parsers.sh [CASES_PER_TARGET (default 2000)] [SECONDS (default 900)]
#
# `cargo test` runs the same targets with 32 cases each (the short CI run). A failure is
# written to service/tests/parser_fuzz.proptest-regressions (commit it: it is replayed first
# on every later run) and should also become a named regression test.
set -euo pipefail
cd "$(dirname "$0")/.."
cases="${1:-2000}"
seconds="${2:-900}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
PROPTEST_CASES="$cases" timeout --signal=INT "$seconds" \
  cargo test --release -p bodyschema --test parser_fuzz -- --test-threads 2
