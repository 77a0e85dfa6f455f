#!/usr/bin/env python3
"""seafuse register vs Open3D 0.20 on the same files, side by side.

Open3D's recipe is the one surveyors use ashore: centre the source on the
target's bounding box, FPFH features, RANSAC on feature matches (mutual
filter, edge-length 0.9 and distance checkers), then multi-scale
point-to-plane ICP with a robust (Tukey) kernel. Both results are scored
against the scene's truth: rotation error and translation error at the wreck.

Not part of CI (Open3D is large). Setup and run:
  apt-get install -y libusb-1.0-0 libgomp1 && pip install open3d-cpu
  cargo build --release -p seafuse-cli -p seafuse --bin seafuse --example register_scene
  python3 daemon/benches/register_vs_open3d.py --seeds 1 2 3
"""
import argparse, json, math, os, subprocess, sys, tempfile, time

import numpy as np


def errors(est, truth):
    est, t = np.asarray(est), np.asarray(truth["transform"])
    r = est[:3, :3] @ t[:3, :3].T
    rot = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(r) - 1) / 2))))
    w = np.append(np.asarray(truth["wreck_in_soundings"]), 1.0)
    trans = float(np.linalg.norm((est @ w)[:3] - (t @ w)[:3]))
    return rot, trans


def run_seafuse(binary, d):
    t0 = time.perf_counter()
    out = subprocess.run([binary, "register", "--model", f"{d}/model.ply", "--soundings", f"{d}/soundings.xyz", "--json"],
                         capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        return None, wall, out.stdout + out.stderr
    return json.loads(out.stdout), wall, ""


def run_open3d(d, voxel):
    import open3d as o3d
    reg = o3d.pipelines.registration
    t_load = time.perf_counter()
    target = o3d.io.read_point_cloud(f"{d}/model.ply")
    xyz = np.loadtxt(f"{d}/soundings.xyz", comments="#")[:, :3]
    source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    t0 = time.perf_counter()
    load = t0 - t_load
    # Bounding-box centring, as done ashore.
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
    final = current @ pre
    return dict(transform=final.tolist(), fitness=icp.fitness, inlier_rmse=icp.inlier_rmse,
                seconds=t1 - t0, coarse=t_coarse - t0, load=load)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--size", default="large")
    ap.add_argument("--yaw", type=float, default=None, help="force the yaw (degrees), e.g. 180")
    ap.add_argument("--open3d-voxel", type=float, default=0.4)
    ap.add_argument("--target", default="target/release")
    args = ap.parse_args()
    seafuse = os.path.join(args.target, "seafuse")
    gen = os.path.join(args.target, "examples", "register_scene")
    rows = []
    for seed in args.seeds:
        with tempfile.TemporaryDirectory() as d:
            cmd = [gen, d, str(seed), args.size] + ([str(args.yaw)] if args.yaw is not None else [])
            info = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip()
            truth = json.load(open(f"{d}/truth.json"))
            sf, sf_wall, err = run_seafuse(seafuse, d)
            o3 = run_open3d(d, args.open3d_voxel)
            row = dict(seed=seed, scene=info)
            if sf:
                r, t = errors(sf["transform"], truth)
                row["seafuse"] = dict(wall=sf_wall, register=sf["seconds"]["total"] + sf["seconds"]["prepare_model"],
                                      rot_deg=r, trans_m=t, fitness=sf["fitness"])
            else:
                row["seafuse"] = dict(wall=sf_wall, failed=err.strip())
            r, t = errors(o3["transform"], truth)
            row["open3d"] = dict(register=o3["seconds"], coarse=o3["coarse"], load=o3["load"], rot_deg=r, trans_m=t,
                                 fitness=o3["fitness"])
            rows.append(row)
            print(json.dumps(row), flush=True)
    print("\nseed  seafuse s (wall incl. load) rot° trans m | open3d s (excl. load) rot° trans m | speed-up")
    for r in rows:
        s, o = r["seafuse"], r["open3d"]
        if "failed" in s:
            print(f"{r['seed']:4}  seafuse FAILED: {s['failed']}")
            continue
        print(f"{r['seed']:4}  {s['register']:7.2f} ({s['wall']:6.2f}) {s['rot_deg']:8.4f} {s['trans_m']:7.4f} | "
              f"{o['register']:7.2f} {o['rot_deg']:8.4f} {o['trans_m']:7.4f} | {o['register'] / s['register']:5.1f}x")


if __name__ == "__main__":
    sys.exit(main())
