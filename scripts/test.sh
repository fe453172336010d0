#!/usr/bin/env bash
# The whole test suite: formatting, lints and docs (warnings are errors), every crate's tests,
# property tests and doctests. `.ci/run` calls exactly this. Fails loudly on the first error.
set -euo pipefail
cd "$(dirname "$0")/.."

for tool in cargo rustfmt cargo-clippy; do
    command -v "$tool" >/dev/null 2>&1 || {
        echo "error: '$tool' not found: hct needs the Rust toolchain with rustfmt and clippy" >&2
        exit 1
    }
done

# OMPL (hct-ffi feature `ompl`) comes from Debian's libompl-dev; `.ci/run` installs it.
if [ ! -f /usr/include/ompl-1.5/ompl/base/Planner.h ]; then
    echo "error: OMPL 1.5 headers not found: install Debian's libompl-dev" \
         "(sudo apt-get install -y libompl-dev); hct-ffi's tests need it" >&2
    exit 1
fi

# OctoMap (the occupancy map's reference, `bench/octomap/compare.sh`) from Debian's
# liboctomap-dev; `.ci/run` installs it.
if [ ! -f /usr/include/octomap/octomap.h ]; then
    echo "error: OctoMap headers not found: install Debian's liboctomap-dev" \
         "(sudo apt-get install -y liboctomap-dev); the occupancy map is checked against it" >&2
    exit 1
fi

# The ONNX keypoint networks (hct-onnx): ONNX Runtime, BlazePose converted to ONNX, the
# HRNet-shaped model and the test photograph, fetched and checked once, cached in target/models.
if [ ! -f target/models/pose_landmark_full.onnx ] || [ ! -f target/models/hrnet_w32_shaped.onnx ] \
    || [ ! -f target/models/libonnxruntime.so.1.31.1 ] || [ ! -f target/models/astronaut.png ]; then
    echo "== scripts/setup_models.sh (first run: ONNX Runtime, BlazePose, tf2onnx; cached afterwards)"
    bash scripts/setup_models.sh
fi
export HCT_REQUIRE_MODELS=1

echo "== cargo fmt --check"
cargo fmt --all -- --check

echo "== cargo clippy --all-targets -- -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo clippy -p hct-ffi --features ompl,ruckig --all-targets --locked -- -D warnings
cargo clippy -p hct-bench --features ffi --all-targets --locked -- -D warnings

echo "== cargo doc --no-deps (warnings are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked
RUSTDOCFLAGS="-D warnings" cargo doc -p hct-ffi --features ompl,ruckig --no-deps --locked

echo "== cargo test"
log=$(mktemp)
trap 'rm -f "$log"' EXIT
cargo test --workspace --locked 2>&1 | tee "$log"
echo "== cargo test: hct-ffi with OMPL and ruckig"
cargo test -p hct-ffi --features ompl,ruckig --locked 2>&1 | tee -a "$log"
read -r passed failed < <(awk '/^test result:/ {
    for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i }
} END { print p + 0, f + 0 }' "$log")
[ "$passed" -gt 0 ] || { echo "error: cargo test ran no test" >&2; exit 1; }

echo "== benches compile"
cargo bench --workspace --locked --no-run
cargo build --release --locked -p hct-bench --features ffi --examples

echo "== examples run"
cargo run --release --locked -q -p hct-core --example keypoints -- --frames 20 >/dev/null
cargo run --release --locked -q -p hct-geom --example robots >/dev/null
cargo run --release --locked -q -p hct-sim --example snapshot -- 3 5.0 target/snapshot >/dev/null
cargo run --release --locked -q -p hct-gaze --example closed_loop >/dev/null
cargo run --release --locked -q -p hct-gaze --example user_gaze >/dev/null
cargo run --release --locked -q -p hct-plan --example user_planner >/dev/null
cargo run --release --locked -q -p hct-plan --example jaka_plan -- --seed 3 >/dev/null
cargo run --release --locked -q -p hct-user >/dev/null
cargo run --release --locked -q -p hct-control --example avoid_box >/dev/null
cargo run --release --locked -q -p hct-bench --example occupancy_bench -- --reps 1 >/dev/null
cargo run --release --locked -q -p hct-bench --example mbm -- --robot panda --per-family 1 --seconds 0.2 >/dev/null
# The bench examples parse with clap, as the CLI does: a misspelt flag or an unknown planner
# is an error before any work starts (issue 18).
# `refuses WORD COMMAND...`: the command exits 2 and its message names WORD.
refuses() {
    local token=$1 err rc
    shift
    set +e
    err=$("$@" 2>&1 >/dev/null)
    rc=$?
    set -e
    if [ "$rc" -ne 2 ] || ! grep -q -- "$token" <<<"$err"; then
        echo "error: \`$*\` was not refused (exit $rc): $err"
        exit 1
    fi
}
# Each line: the word the refusal must name, then the bench example and its arguments.
while read -r token example args; do
    refuses "$token" target/release/examples/$example $args
done <<'BAD'
--per-famly mbm --per-famly 1
--querys jaka_queries --querys 2
--strid keypart_frame --strid 2
rrt_conect planner_swap --planners rrt_conect
BAD
# The other crates' examples too: a misspelt option of the body-error sweep or the keypoint
# example is an error, not ignored.
while read -r token pkg example args; do
    refuses "$token" cargo run --release --locked -q -p "$pkg" --example "$example" -- $args
done <<'BAD'
--seeed hct-cli body_errors 1 multi-fixed --seeed 3
--frame hct-core keypoints --frame 3
BAD
cargo run --release --locked -q -p hct-ffi --features ompl,ruckig --example ompl_planners -- RRTConnect BITstar >/dev/null
cargo run --release --locked -q -p hct-onnx --example detect >/dev/null
cargo run --release --locked -q -p hct-cli --bin hct -- --duration 3 --resolution-scale 0.5 --quiet --out target/hct-report-smoke >/dev/null

echo "== occupancy map against OctoMap (the same frame, 2 cm: the occupied key sets)"
octo=$(bash bench/octomap/compare.sh)
echo "$octo"
python3 - "$octo" <<'PY'
import json, sys
# The comparison line: occupied cells of each map and how many only one of them has.
line = next(l for l in sys.argv[1].splitlines() if l.startswith('{"occupied_hct"'))
c = json.loads(line)
differ = c["only_hct"] + c["only_octomap"]
# (Measured 2026-12-24: 1 cell of 131 679, OctoMap's alone.)
if c["shared"] == 0 or differ > 1e-4 * c["occupied_octomap"]:
    sys.exit(f"error: the occupied cells differ from OctoMap's: {c}")
print(f"OctoMap agreement: {c['shared']} cells shared, {differ} differ")
PY

echo "all checks passed"
echo "tests: ${passed} passed, ${failed} failed"
