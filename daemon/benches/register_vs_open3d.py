#!/usr/bin/env python3
"""seafuse register vs Open3D 0.20 on the same files, side by side.

Each seeded scene (`register_scene` example: ~490k soundings, ~400k model
points, yaw anywhere in [-180, 180), offsets up to 20 m, 5 cm range noise)
is written to disk once; then `seafuse register --json` runs on it as a
process, and Open3D's recipe runs on the same two files in this process.
Both are timed from the files on disk to the answer (load, prepare, coarse,
fine) and scored against the scene's truth: rotation error and translation
error at the wreck.

Open3D's recipe is the one surveyors use ashore, tuned to this data rather
than left at defaults: centre the source on the target's bounding box, voxel
0.4 m, normals over 2 voxels, FPFH over 5 voxels, RANSAC on feature matches
(mutual filter, edge-length 0.9 and distance checkers, up to 1 M iterations
at 0.999 confidence), then point-to-plane ICP at 0.4, 0.2 and 0.1 m with a
Tukey kernel of one voxel and correspondences within 3 voxels.

Not part of CI (Open3D is large, a run takes minutes). Setup and run, from
the repository root:
  apt-get install -y libusb-1.0-0 libgomp1 && pip install open3d-cpu
  cargo build --release -p seafuse-cli --bin seafuse -p seafuse --example register_scene
  python3 daemon/benches/register_vs_open3d.py --seeds 1 2 3 --yaw-180-seed 4
(add --seeds 1 2 3 5 6 7 8 for more scenes; --open3d-runs sets Open3D's repeats, 3 by default).

--range-noise 0 runs the same scenes without range noise: what is left is each
tool's bias, which the 5 cm noise otherwise buries under the spread of the
estimate. The scene is otherwise the same: the same noise draws are taken and
scaled by the given value, so a run at half the noise shows how each error
splits into bias and spread.
"""
import argparse, json, math, os, resource, subprocess, sys, tempfile, time

import numpy as np


def errors(est, truth):
    est, t = np.asarray(est), np.asarray(truth["transform"])
    r = est[:3, :3] @ t[:3, :3].T
    rot = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(r) - 1) / 2))))
    w = np.append(np.asarray(truth["wreck_in_soundings"]), 1.0)
    trans = float(np.linalg.norm((est @ w)[:3] - (t @ w)[:3]))
    return rot, trans


def cpu_seconds(who):
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def run_seafuse(binary, model, soundings):
    c0 = cpu_seconds(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([binary, "register", "--model", model, "--soundings", soundings, "--json"],
                         capture_output=True, text=True)
    wall = time.perf_counter() - t0
    cpu = cpu_seconds(resource.RUSAGE_CHILDREN) - c0
    if out.returncode != 0:
        return None, wall, cpu, out.stdout + out.stderr
    return json.loads(out.stdout), wall, cpu, ""


def run_open3d(model, soundings, voxel):
    import open3d as o3d
    reg = o3d.pipelines.registration
    c0 = cpu_seconds(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    target = o3d.io.read_point_cloud(model)
    source = o3d.io.read_point_cloud(soundings)
    t_load = time.perf_counter()
    # Bounding-box centring, as done ashore (and it keeps UTM out of float32 work).
    shift = target.get_axis_aligned_bounding_box().get_center() - source.get_axis_aligned_bounding_box().get_center()
    pre = np.eye(4)
    pre[:3, 3] = shift
    source.transform(pre)

    def prep(pc, v):
        down = pc.voxel_down_sample(v)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * v, max_nn=30))
        return down

    src, tgt = prep(source, voxel), prep(target, voxel)
    fpfh = lambda pc: reg.compute_fpfh_feature(pc, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    fs, ft = fpfh(src), fpfh(tgt)
    dist = 1.5 * voxel
    ransac = reg.registration_ransac_based_on_feature_matching(
        src, tgt, fs, ft, True, dist,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(dist)],
        reg.RANSACConvergenceCriteria(1_000_000, 0.999))
    t_coarse = time.perf_counter()
    current = ransac.transformation
    for v in (voxel, voxel / 2, voxel / 4):
        s, t = prep(source, v), prep(target, v)
        icp = reg.registration_icp(s, t, 3 * v, current,
                                   reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=v)),
                                   reg.ICPConvergenceCriteria(max_iteration=50))
        current = icp.transformation
    t1 = time.perf_counter()
    cpu = cpu_seconds(resource.RUSAGE_SELF) - c0
    final = current @ pre
    return dict(transform=final.tolist(), fitness=icp.fitness, inlier_rmse=icp.inlier_rmse,
                total=t1 - t0, cpu=cpu, load=t_load - t0, coarse=t_coarse - t_load, fine=t1 - t_coarse)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--yaw-180-seed", type=int, nargs="*", default=[],
                    help="extra seeds run with the yaw forced to 180 degrees")
    ap.add_argument("--size", default="large")
    ap.add_argument("--format", choices=["ply", "xyz"], default="ply",
                    help="soundings file both tools read (the model is always PLY)")
    ap.add_argument("--open3d-voxel", type=float, default=0.4)
    ap.add_argument("--open3d-runs", type=int, default=3,
                    help="Open3D is not deterministic (its RANSAC draws on threads): "
                         "run it this many times and compare against its best")
    ap.add_argument("--range-noise", type=float, default=None,
                    help="range noise at nadir, metres (default: the scene's own, 5 cm for large)")
    ap.add_argument("--target", default="target/release")
    args = ap.parse_args()
    seafuse = os.path.join(args.target, "seafuse")
    gen = os.path.join(args.target, "examples", "register_scene")
    runs = [(s, None) for s in args.seeds] + [(s, 180.0) for s in args.yaw_180_seed]
    rows = []
    for seed, yaw in runs:
        with tempfile.TemporaryDirectory() as d:
            cmd = [gen, d, str(seed), args.size, str(yaw) if yaw is not None else "-"]
            if args.range_noise is not None:
                cmd.append(str(args.range_noise))
            subprocess.run(cmd, check=True, capture_output=True, text=True)
            truth = json.load(open(f"{d}/truth.json"))
            model, soundings = f"{d}/model.ply", f"{d}/soundings.{args.format}"
            sf, sf_wall, sf_cpu, err = run_seafuse(seafuse, model, soundings)
            o3s = [run_open3d(model, soundings, args.open3d_voxel) for _ in range(max(1, args.open3d_runs))]
            row = dict(seed=seed, yaw_deg=truth["yaw_deg"], offset_m=float(np.linalg.norm(truth["offset"][:2])),
                       model_points=truth["model_points"], soundings=truth["soundings"])
            if sf:
                r, t = errors(sf["transform"], truth)
                row["seafuse"] = dict(total=sf_wall, cpu=sf_cpu, stages=sf["seconds"], rot_deg=r, trans_m=t,
                                      fitness=sf["fitness"])
            else:
                row["seafuse"] = dict(total=sf_wall, failed=err.strip())
            runs = []
            for o3 in o3s:
                r, t = errors(o3["transform"], truth)
                runs.append(dict(total=o3["total"], cpu=o3["cpu"], load=o3["load"], coarse=o3["coarse"], fine=o3["fine"],
                                 rot_deg=r, trans_m=t, fitness=o3["fitness"]))
            # Against Open3D's best: its fastest time, and its best rotation
            # and best translation (possibly from different runs).
            row["open3d"] = dict(total=min(x["total"] for x in runs), cpu=min(x["cpu"] for x in runs), rot_deg=min(x["rot_deg"] for x in runs),
                                 trans_m=min(x["trans_m"] for x in runs), runs=runs)
            rows.append(row)
            print(json.dumps(row), flush=True)
    print("\nTimes from files on disk to the answer (seafuse: the whole `seafuse register` process;"
          " Open3D: its fastest run, its best rotation and best translation over the runs).")
    print("| seed | yaw ° | offset m | model pts | soundings | seafuse s | rot ° | trans m "
          "| Open3D s | rot ° | trans m | speed-up | CPU s seafuse / Open3D |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        s, o = r["seafuse"], r["open3d"]
        head = f"| {r['seed']} | {r['yaw_deg']:.1f} | {r['offset_m']:.1f} | {r['model_points']} | {r['soundings']} "
        if "failed" in s:
            print(head + f"| FAILED: {s['failed']} | | | {o['total']:.2f} | {o['rot_deg']:.4f} | {o['trans_m']:.4f} | |")
            continue
        print(head + f"| {s['total']:.2f} | {s['rot_deg']:.4f} | {s['trans_m']:.4f} "
              f"| {o['total']:.2f} | {o['rot_deg']:.4f} | {o['trans_m']:.4f} | {o['total'] / s['total']:.1f}× "
              f"| {s['cpu']:.2f} / {o['cpu']:.2f} |")


if __name__ == "__main__":
    sys.exit(main())
