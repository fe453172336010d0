#!/usr/bin/env bash
# Occupancy-map insertion, hct against OctoMap (Debian liboctomap-dev, OctoMap 1.9.7) on the
# same 640x480 frame of the simulated cell, at 2 cm (or $1 metres). Needs g++ and
# liboctomap-dev (apt-get install liboctomap-dev). Prints both JSON lines, the agreement of
# the occupied cells and the speed ratios.
set -euo pipefail
cd "$(dirname "$0")/../.."
res="${1:-0.02}"
[ -f /usr/include/octomap/octomap.h ] || { echo "liboctomap-dev is not installed (apt-get install liboctomap-dev)" >&2; exit 2; }
mkdir -p bench/out
g++ -O2 -std=c++17 -o bench/out/octomap_insert bench/octomap/octomap_insert.cpp -loctomap -loctomath
cargo build --release -q -p hct-bench --example occupancy_bench
hct=$(./target/release/examples/occupancy_bench --resolution "$res" | head -1)
echo "hct:     $hct"
om=$(./bench/out/octomap_insert bench/out/occupancy_cloud.bin "$res" bench/out/octomap_occupied.bin 5)
echo "octomap: $om"
./target/release/examples/occupancy_bench --resolution "$res" --reps 1 --compare bench/out/octomap_occupied.bin | tail -1
python3 - "$hct" "$om" <<'PY'
import json, sys
h, o = json.loads(sys.argv[1]), json.loads(sys.argv[2])
print(f"| insertion of {h['points']} points at {h['resolution']} m | hct ms | OctoMap ms | ratio |")
print("|---|---|---|---|")
print(f"| with free-space rays | {h['rays_ms']:.1f} | {o['rays_ms']:.1f} | {o['rays_ms']/h['rays_ms']:.1f}x |")
print(f"| end points only | {h['no_rays_ms']:.1f} | {o['no_rays_ms']:.1f} | {o['no_rays_ms']/h['no_rays_ms']:.1f}x |")
print(f"| with free-space rays, hct on 2 threads | {h['rays_2_threads_ms']:.1f} | {o['rays_ms']:.1f} (1 thread) | {o['rays_ms']/h['rays_2_threads_ms']:.1f}x |")
PY
