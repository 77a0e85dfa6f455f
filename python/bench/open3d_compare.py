"""seafuse.register against Open3D's tuned FPFH + RANSAC + ICP (the
survey's own pipeline, SURVEY-CONTEXT.md) on one simulated dive, from
Python, in one run. Accuracy against the simulator's truth.

Not run by the tests (Open3D is not a dependency). In a venv with
`pip install open3d numpy plyfile` and the seafuse wheel:

    seafuse-sim sim/scenarios/onboard_short.toml --seed 88 --out DIVE --files
    python python/bench/open3d_compare.py DIVE [RUNS] [RANSAC_VOXEL] [all,cropped]
"""

import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import open3d as o3d
import plyfile

import seafuse

dive = Path(sys.argv[1])
o3d_runs = int(sys.argv[2]) if len(sys.argv) > 2 else 2
# Open3D's RANSAC voxel (the survey's tuned 0.05 unless given) and which
# soundings it gets ("all,cropped", or one of them).
o3d_voxel = float(sys.argv[3]) if len(sys.argv) > 3 else 0.05
o3d_inputs = (sys.argv[4] if len(sys.argv) > 4 else "all,cropped").split(",")

run = seafuse.process(dive / "sonar.s7k")
c = run.columns
keep = c["flags"] == 0
soundings = np.column_stack([c["easting"][keep], c["northing"][keep], -c["depth"][keep]])
ply = plyfile.PlyData.read(str(dive / "photogrammetry.ply"))["vertex"]
model = np.column_stack([ply["x"], ply["y"], ply["z"]]).astype(np.float64)
summary = json.loads((dive / "summary.json").read_text())
truth = np.linalg.inv(np.array(summary["pg_local_to_utm"]))  # soundings (UTM) -> model
print(f"scene: {len(model)} model points, {len(soundings)} accepted soundings")

# Accuracy: each accepted sounding on the wreck, moved by a method's
# transform, against its true point (soundings.bin) moved by the true
# transform. The INS drift (up to 0.24 m over the dive) varies in time, so
# no rigid transform reaches zero.
truth_rec = np.dtype([("ping", "<u4"), ("beam", "<u2"), ("surface", "u1"), ("outlier", "u1"),
                      ("e", "<f8"), ("n", "<f8"), ("d", "<f8"), ("tr", "<f4"), ("mr", "<f4")])
raw = (dive / "soundings.bin").read_bytes()
assert raw[:8] == b"SFSIMTS1"
tr = np.frombuffer(raw[8:], dtype=truth_rec)
key_t = tr["ping"].astype(np.int64) * 65536 + tr["beam"]
key_s = c["ping"][keep].astype(np.int64) * 65536 + c["beam"][keep]
order = np.argsort(key_t)
at = order[np.searchsorted(key_t, key_s, sorter=order)]
assert np.array_equal(key_t[at], key_s)
true_pts = np.column_stack([tr["e"][at], tr["n"][at], -tr["d"][at]])
on_wreck = (tr["surface"][at] >= 1) & (tr["surface"][at] != 255)
print(f"{on_wreck.sum()} accepted soundings on the wreck")


def error_m(T):
    p, q = soundings[on_wreck], true_pts[on_wreck]
    a = (T[:3, :3] @ p.T).T + T[:3, 3]
    b = (truth[:3, :3] @ q.T).T + truth[:3, 3]
    d = np.linalg.norm(a - b, axis=1)
    return float(np.median(d)), float(np.sqrt(np.mean(d**2)))


def rotation_deg(T):
    R = T[:3, :3] @ truth[:3, :3].T
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def best_rigid():
    """The least-squares rigid transform of the wreck soundings onto their
    true model positions: the floor any rigid registration can reach."""
    p = soundings[on_wreck]
    q = (truth[:3, :3] @ true_pts[on_wreck].T).T + truth[:3, 3]
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    u, _, vt = np.linalg.svd((p - pc).T @ (q - qc))
    dd = np.sign(np.linalg.det(vt.T @ u.T))
    R = vt.T @ np.diag([1, 1, dd]) @ u.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, qc - R @ pc
    return T


# Soundings cropped to the model's footprint plus 2 m (the truth places
# it): the crop the surveyors made by hand before registering.
lo, hi = model.min(axis=0), model.max(axis=0)
box = np.array([[x, y, 0.0, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])
box_utm = (np.linalg.inv(truth) @ box.T).T
inside = np.all((soundings[:, :2] >= box_utm[:, :2].min(0) - 2) & (soundings[:, :2] <= box_utm[:, :2].max(0) + 2), axis=1)
cropped = soundings[inside]
print(f"cropped to the model's footprint + 2 m: {len(cropped)} soundings")

rows = [("best rigid transform (truth, floor)", 0, 0.0, float("nan"), float("nan"), 0, best_rigid())]
for i in range(3):
    t = time.perf_counter()
    r = seafuse.register(dive / "photogrammetry.ply", soundings)
    dt = time.perf_counter() - t
    rows.append(("seafuse.register (PLY model, array soundings)", i, dt, r.fitness, r.inlier_rmse, r.correspondences, r.transform))
for i in range(2):
    t = time.perf_counter()
    r = seafuse.register(model, soundings)
    dt = time.perf_counter() - t
    rows.append(("seafuse.register (both arrays)", i, dt, r.fitness, r.inlier_rmse, r.correspondences, r.transform))
t = time.perf_counter()
r = seafuse.register(dive / "photogrammetry.ply", cropped)
dt = time.perf_counter() - t
rows.append(("seafuse.register (cropped soundings)", 0, dt, r.fitness, r.inlier_rmse, r.correspondences, r.transform))


def pcd(points):
    p = o3d.geometry.PointCloud()
    p.points = o3d.utility.Vector3dVector(points)
    return p


def open3d_pipeline(soundings, seed, voxel):
    """The survey's tuned pipeline: source moved to the target's bounding
    box centre; FPFH (voxel 0.05, normals 2 x voxel, features 13 x voxel);
    RANSAC on mutual feature matches (3 points, edge length 0.9, distance
    1.5 x voxel, up to 8,000,000 iterations); point-to-plane ICP (voxel
    0.2, threshold 3 x voxel, normals 1 x voxel, 5000 iterations)."""
    o3d.utility.random.seed(seed)
    src_c = soundings.mean(axis=0)
    src_pts = soundings - src_c
    tgt = pcd(model)
    centre = tgt.get_axis_aligned_bounding_box().get_center()
    shift = centre - pcd(src_pts).get_axis_aligned_bounding_box().get_center()
    src = pcd(src_pts + shift)

    def prep(p, v, rn, rf):
        d = p.voxel_down_sample(v)
        d.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=rn, max_nn=30))
        f = None
        if rf:
            f = o3d.pipelines.registration.compute_fpfh_feature(
                d, o3d.geometry.KDTreeSearchParamHybrid(radius=rf, max_nn=100))
        return d, f

    s_d, s_f = prep(src, voxel, 2 * voxel, 13 * voxel)
    t_d, t_f = prep(tgt, voxel, 2 * voxel, 13 * voxel)
    dist = 1.5 * voxel
    reg = o3d.pipelines.registration
    ransac = reg.registration_ransac_based_on_feature_matching(
        s_d, t_d, s_f, t_f, True, dist,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(dist)],
        reg.RANSACConvergenceCriteria(8_000_000, 0.999))
    icp_voxel = 0.2
    s_i, _ = prep(src, icp_voxel, icp_voxel, None)
    t_i, _ = prep(tgt, icp_voxel, icp_voxel, None)
    icp = reg.registration_icp(
        s_i, t_i, 3 * icp_voxel, ransac.transformation,
        reg.TransformationEstimationPointToPlane(), reg.ICPConvergenceCriteria(max_iteration=5000))
    # Back to the soundings' own coordinates: T = icp . shift . (-centroid).
    pre = np.eye(4)
    pre[:3, 3] = shift - src_c
    return icp, icp.transformation @ pre, len(s_d.points), len(t_d.points)


for label, src in (("all", soundings), ("cropped", cropped)):
    if label not in o3d_inputs:
        continue
    for i in range(o3d_runs):
        t = time.perf_counter()
        icp, T, ns, nt = open3d_pipeline(src, i, o3d_voxel)
        dt = time.perf_counter() - t
        rows.append((f"Open3D v{o3d_voxel}, {label} (seed {i}; {ns}/{nt} pts)", i, dt, icp.fitness, icp.inlier_rmse, len(icp.correspondence_set), T))
        print(rows[-1][0], f"{dt:.1f} s", flush=True)

print(f"{'method':<58} {'s':>7} {'fitness':>8} {'inl.rmse':>9} {'corr':>8} {'err med':>8} {'err rms':>8} {'rot deg':>8}")
for name, i, dt, fit, rmse, corr, T in rows:
    med, rms = error_m(np.asarray(T))
    print(f"{name:<58} {dt:>7.2f} {fit:>8.4f} {rmse:>9.4f} {corr:>8} {med:>8.4f} {rms:>8.4f} {rotation_deg(np.asarray(T)):>8.3f}")
print("seafuse runs identical:", all(np.array_equal(rows[1][6], r[6]) for r in rows[1:4]))
