#!/usr/bin/env python3
"""hct against Open3D on the same clouds: ICP, voxel filter, clustering.

Run from the repository root:

    apt-get install -y libusb-1.0-0 && pip install open3d-cpu numpy
    python3 bench/open3d_compare.py

It runs hct's half (`cargo run --release -p hct-bench --example open3d_compare`), which writes
the clouds to bench/out/ and prints hct's timings, then times Open3D on the same files (one
thread, median of repeats) and prints one Markdown table. Errors: ICP axis angle and base
offset against the known truth (roll about the axis ignored); voxel and cluster counts.
"""
import json
import os
import statistics
import subprocess
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
import numpy as np  # noqa: E402

try:
    import open3d as o3d  # noqa: E402
except ImportError as e:  # pragma: no cover
    sys.exit(f"open3d is not installed ({e}): pip install open3d-cpu (needs Debian's libusb-1.0-0)")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "bench", "out")


def load(name):
    a = np.fromfile(os.path.join(OUT, name), dtype="<f8").reshape(-1, 3)
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(a)
    return pc


def median_ms(reps, f):
    times = []
    result = None
    for _ in range(reps):
        t = time.perf_counter()
        result = f()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times), result


def axis_errors(a, b):
    za, zb = a[:3, 2], b[:3, 2]
    deg = np.degrees(np.arccos(np.clip(za @ zb, -1.0, 1.0)))
    return deg, np.linalg.norm(a[:3, 3] - b[:3, 3]) * 1e3


def main():
    hct = json.loads(
        subprocess.run(
            ["cargo", "run", "--release", "-q", "-p", "hct-bench", "--example", "open3d_compare"],
            cwd=ROOT, check=True, capture_output=True, text=True,
        ).stdout.strip().splitlines()[-1]
    )
    try:
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    except AttributeError:
        pass
    truth, start = np.array(hct["truth"]), np.array(hct["start"])

    # Open3D registers the data (source) onto the model cloud (target): it estimates the
    # data-to-model transform, the inverse of hct's model-to-world pose.
    data, model = load("icp_data.bin"), load("icp_model.bin")
    crit = o3d.pipelines.registration.ICPConvergenceCriteria(
        relative_fitness=0.0, relative_rmse=0.0, max_iteration=30)
    est = o3d.pipelines.registration.TransformationEstimationPointToPoint()
    init = np.linalg.inv(start)
    ms, reg = median_ms(21, lambda: o3d.pipelines.registration.registration_icp(
        data, model, 0.05, init, est, crit))
    pose = np.linalg.inv(reg.transformation)
    deg, mm = axis_errors(pose, truth)

    frame = load("frame.bin")
    vox_ms, down = median_ms(7, lambda: frame.voxel_down_sample(0.01))
    db_ms, labels = median_ms(3, lambda: np.asarray(frame.cluster_dbscan(eps=0.03, min_points=1)))
    down_pts = np.asarray(down.points)
    dpc = o3d.geometry.PointCloud()
    dpc.points = o3d.utility.Vector3dVector(down_pts)
    ddb_ms, dlabels = median_ms(5, lambda: np.asarray(dpc.cluster_dbscan(eps=0.03, min_points=1)))

    rows = [("| operation | implementation | time (ms) | result |"), "|---|---|---|---|"]
    for r in hct["icp"]:
        rows.append(f"| ICP 2000 pts, 30 it | {r['name']} | {r['ms']:.2f} | axis {r['axis_deg']:.3f}°, offset {r['offset_mm']:.2f} mm |")
    rows.append(f"| ICP 2000 pts, 30 it | Open3D {o3d.__version__} point-to-point, model cloud {len(model.points)} pts | {ms:.2f} | axis {deg:.3f}°, offset {mm:.2f} mm |")
    rows.append(f"| voxel 1 cm, {hct['frame_points']} pts | hct `voxel_filter` | {hct['voxel_ms']:.2f} | {hct['voxels']} voxels |")
    rows.append(f"| voxel 1 cm, {hct['frame_points']} pts | Open3D `voxel_down_sample` | {vox_ms:.2f} | {len(down.points)} voxels |")
    rows.append(f"| clusters 3 cm, {hct['frame_points']} pts | hct `euclidean_clusters` | {hct['cluster_ms']:.2f} | {hct['clusters']} clusters |")
    rows.append(f"| clusters 3 cm, {hct['frame_points']} pts | Open3D `cluster_dbscan(min_points=1)` | {db_ms:.2f} | {labels.max() + 1} clusters |")
    rows.append(f"| clusters 3 cm, voxelised ({hct['down_points']} / {len(down_pts)} pts) | hct `euclidean_clusters` | {hct['down_cluster_ms']:.2f} | {hct['down_clusters']} clusters |")
    rows.append(f"| clusters 3 cm, voxelised ({hct['down_points']} / {len(down_pts)} pts) | Open3D `cluster_dbscan(min_points=1)` | {ddb_ms:.2f} | {dlabels.max() + 1} clusters |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
