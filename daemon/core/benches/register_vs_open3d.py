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
  cargo build --release -p seafuse-cli --bin seafuse -p seafuse-core --example register_scene
  python3 daemon/core/benches/register_vs_open3d.py --seeds 1 2 3 --yaw-180-seed 4
(add --seeds 1 2 3 5 6 7 8 for more scenes; --open3d-runs sets Open3D's repeats, 3 by default).

--range-noise 0 runs the same scenes without range noise: what is left is each
tool's bias, which the 5 cm noise otherwise buries under the spread of the
estimate. The scene is otherwise the same: the same noise draws are taken and
scaled by the given value, so a run at half the noise shows how each error
splits into bias and spread.

Each scene has one range-noise draw tied to its seed, so "better on this
scene" is largely which tool that draw happens to favour. --noise-seed N
keeps the scene (wreck, survey, truth transform) and takes another draw;
--noise-draws K runs both tools on K draws per scene (noise seeds N .. N+K-1,
N = 1 unless given) and prints, per scene, each tool's mean and RMS rotation
and translation error over the draws, how many draws each tool wins, the
times and the speed-up against Open3D's fastest run. Open3D runs once per
draw there unless --open3d-runs is given (its run-to-run spread is part of
its error). K = 1 without --noise-seed is the single-draw table above.
  python3 daemon/core/benches/register_vs_open3d.py --noise-draws 3 --seeds 1 2 3 5 6 7 8 --yaw-180-seed 4
Each draw is also printed as one JSON line; --from-log FILE... prints the
table from such lines of several runs (say noise seeds 1-3 and, with
--noise-seed 4, 4-6) without running anything.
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


def signed_errors(est, truth):
    """The error's sign per axis, model frame: rotation vector (degrees) and
    displacement at the wreck (mm). A bias shows in these means over scenes
    and draws; the norms above hide it."""
    est, t = np.asarray(est), np.asarray(truth["transform"])
    r = est[:3, :3] @ t[:3, :3].T
    angle = math.acos(max(-1.0, min(1.0, (np.trace(r) - 1) / 2)))
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    s = np.linalg.norm(axis)
    rv = axis / s * math.degrees(angle) if s > 0 else np.zeros(3)
    w = np.append(np.asarray(truth["wreck_in_soundings"]), 1.0)
    d = ((est @ w)[:3] - (t @ w)[:3]) * 1e3
    return [float(x) for x in rv] + [float(x) for x in d]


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


# An answer this far off is a failed registration, not an inaccurate one: it is
# counted apart so that one failure does not stand in for a tool's spread.
FAILED_ROT_DEG, FAILED_TRANS_M = 1.0, 0.1


def write_scene(gen, d, seed, size, yaw, range_noise, noise_seed):
    cmd = [gen, d, str(seed), size, str(yaw) if yaw is not None else "-",
           str(range_noise) if range_noise is not None else "-"]
    if noise_seed is not None:
        cmd.append(str(noise_seed))
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.load(open(f"{d}/truth.json"))


def stats(errs):
    ok = [e for e in errs if e[0] <= FAILED_ROT_DEG and e[1] <= FAILED_TRANS_M]
    if not ok:
        return dict(n=0, failed=len(errs))
    rot, trans = np.array([e[0] for e in ok]), np.array([e[1] for e in ok])
    return dict(n=len(ok), failed=len(errs) - len(ok), rot_mean=float(rot.mean()),
                rot_rms=float(np.sqrt((rot ** 2).mean())), trans_mean=float(trans.mean()),
                trans_rms=float(np.sqrt((trans ** 2).mean())))


def noise_draws(args, seafuse, gen, runs):
    """Both tools over K range-noise draws of each scene."""
    o3d_runs = args.open3d_runs if args.open3d_runs is not None else 1
    base = args.noise_seed if args.noise_seed is not None else 1
    records = []
    for seed, yaw in runs:
        for k in range(args.noise_draws):
            with tempfile.TemporaryDirectory() as d:
                truth = write_scene(gen, d, seed, args.size, yaw, args.range_noise, base + k)
                model, soundings = f"{d}/model.ply", f"{d}/soundings.{args.format}"
                out, wall, cpu, err = run_seafuse(seafuse, model, soundings)
                s = dict(total=wall, cpu=cpu, failed=err.strip()) if out is None else \
                    dict(total=wall, cpu=cpu, err=errors(out["transform"], truth),
                                signed=signed_errors(out["transform"], truth))
                draw = []
                for _ in range(max(1, o3d_runs)):
                    o = run_open3d(model, soundings, args.open3d_voxel)
                    draw.append(dict(total=o["total"], cpu=o["cpu"], err=errors(o["transform"], truth),
                                     signed=signed_errors(o["transform"], truth)))
                rec = dict(seed=seed, yaw_deg=truth["yaw_deg"], noise_seed=base + k, seafuse=s, open3d=draw)
                records.append(rec)
                print(json.dumps(rec), flush=True)
    summarise(records)


def summarise(records):
    """The per-scene table from per-draw records (this run's, or JSON lines
    logged by earlier runs: --from-log merges runs over other noise seeds)."""
    scenes = {}
    for rec in records:
        scenes.setdefault((rec["seed"], round(rec["yaw_deg"], 6)), []).append(rec)
    rows = []
    for (seed, yaw), recs in scenes.items():
        sf = [r["seafuse"] for r in recs]
        o3 = [o for r in recs for o in r["open3d"]]
        wins = [0, 0, 0]
        for r in recs:
            if "err" in r["seafuse"]:
                # Paired on the draw: seafuse against each Open3D run on it.
                for o in r["open3d"]:
                    wins[0] += r["seafuse"]["err"][0] <= o["err"][0]
                    wins[1] += r["seafuse"]["err"][1] <= o["err"][1]
                wins[2] += len(r["open3d"])
        sfe = [x["err"] for x in sf if "err" in x]
        rows.append(dict(seed=seed, yaw_deg=yaw, draws=sorted(r["noise_seed"] for r in recs),
                         seafuse=stats(sfe), sf_missing=len(sf) - len(sfe),
                         open3d=stats([x["err"] for x in o3]), o3_runs=len(o3), wins=wins,
                         sf_time=float(np.mean([x["total"] for x in sf])), sf_cpu=float(np.mean([x["cpu"] for x in sf])),
                         o3_fastest=min(x["total"] for x in o3), o3_time=float(np.mean([x["total"] for x in o3])),
                         o3_cpu=float(np.mean([x["cpu"] for x in o3]))))
    draws = sorted({n for r in rows for n in r["draws"]})
    print(f"\n{len(draws)} range-noise draws per scene (noise seeds {draws}). Rotation in degrees, translation "
          f"in mm at the wreck; mean / RMS over the draws (Open3D: over all its runs). Runs off by more than "
          f"{FAILED_ROT_DEG}° or {FAILED_TRANS_M * 1000:.0f} mm count as failed and are left out of mean and RMS. "
          "Wins: Open3D runs whose error is at or above seafuse's on the same draw. "
          "Speed-up: seafuse's mean time against Open3D's fastest run.")
    print("| seed | yaw ° | draws | seafuse rot mean / RMS | Open3D rot mean / RMS | seafuse trans mean / RMS "
          "| Open3D trans mean / RMS | seafuse wins rot / trans | failed seafuse / Open3D | seafuse s "
          "| Open3D s fastest / mean | speed-up | CPU s seafuse / Open3D |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        s, o, w = r["seafuse"], r["open3d"], r["wins"]
        rot = lambda x: f"{x['rot_mean']:.4f} / {x['rot_rms']:.4f}" if x["n"] else "-"
        tr = lambda x: f"{x['trans_mean'] * 1000:.2f} / {x['trans_rms'] * 1000:.2f}" if x["n"] else "-"
        print(f"| {r['seed']} | {r['yaw_deg']:.1f} | {len(r['draws'])} | {rot(s)} | {rot(o)} | {tr(s)} | {tr(o)} "
              f"| {w[0]}/{w[2]} / {w[1]}/{w[2]} | {s['failed'] + r['sf_missing']} / {o['failed']} "
              f"| {r['sf_time']:.2f} | {r['o3_fastest']:.2f} / {r['o3_time']:.2f} "
              f"| {r['o3_fastest'] / r['sf_time']:.1f}× | {r['sf_cpu']:.2f} / {r['o3_cpu']:.2f} |")
    better = lambda key: [r["seed"] for r in rows if r["seafuse"]["n"] and r["open3d"]["n"]
                          and r["seafuse"][key] <= r["open3d"][key]]
    for key in ("rot_mean", "rot_rms", "trans_mean", "trans_rms"):
        print(f"seafuse at or below Open3D on {key}: {len(better(key))} of {len(rows)} scenes {better(key)}")
    paired_table(scenes)
    signed_table(scenes)


def paired_table(scenes):
    """seafuse's error less Open3D's on the same draw, mean ± standard error,
    per scene and pooled, with both tools' pooled RMS: whether a scene one
    tool wins is beyond the draw-to-draw noise."""
    pairs = {}
    for (seed, _), recs in scenes.items():
        pairs[seed] = [(r["seafuse"]["err"], o["err"]) for r in recs if "err" in r["seafuse"]
                       for o in r["open3d"]]
    pooled = [p for v in pairs.values() for p in v]
    if len(pooled) < 2:
        return
    def diff(v, k, scale):
        d = np.array([(a[k] - b[k]) * scale for a, b in v])
        se = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
        return f"{d.mean():+.4f} ± {se:.4f}"
    print("\nPaired on the draw: seafuse's error less Open3D's, mean ± standard error "
          "(negative: seafuse better); rotation in degrees, translation in mm at the wreck.")
    print("| seed | pairs | rotation | translation |")
    print("|---|---|---|---|")
    for seed, v in list(pairs.items()) + [("all", pooled)]:
        if v:
            print(f"| {seed} | {len(v)} | {diff(v, 0, 1.0)} | {diff(v, 1, 1000.0)} |")
    rms = lambda k, i, scale: np.sqrt(np.mean([(p[i][k] * scale) ** 2 for p in pooled]))
    print(f"pooled RMS, seafuse / Open3D: rotation {rms(0, 0, 1.0):.4f} / {rms(0, 1, 1.0):.4f}°, "
          f"translation {rms(1, 0, 1000.0):.2f} / {rms(1, 1, 1000.0):.2f} mm")


def signed_table(scenes):
    """Signed mean error per axis and scene, and over all scenes: a bias the
    two tools share is the scene's (its truth, or its model against its
    soundings), one they do not is the estimator's."""
    ok = lambda x: "signed" in x and x["err"][0] <= FAILED_ROT_DEG and x["err"][1] <= FAILED_TRANS_M
    rows = []
    for (seed, yaw), recs in scenes.items():
        sf = [r["seafuse"]["signed"] for r in recs if ok(r["seafuse"])]
        o3 = [o["signed"] for r in recs for o in r["open3d"] if ok(o)]
        rows.append((seed, yaw, sf, o3))
    if not any(r[2] or r[3] for r in rows):
        return
    print("\nSigned mean error, model frame: rotation vector roll / pitch / yaw (degrees), "
          "displacement at the wreck x / y / z (mm).")
    print("| seed | yaw ° | seafuse r / p / y | seafuse x / y / z | Open3D r / p / y | Open3D x / y / z |")
    print("|---|---|---|---|---|---|")
    fmt = lambda v, a, b, f: " / ".join(f"{x:+{f}}" for x in np.mean(v, axis=0)[a:b]) if v else "-"
    for seed, yaw, sf, o3 in rows + [("all", float("nan"), [v for r in rows for v in r[2]],
                                      [v for r in rows for v in r[3]])]:
        print(f"| {seed} | {yaw:.1f} | {fmt(sf, 0, 3, '.5f')} | {fmt(sf, 3, 6, '.3f')} "
              f"| {fmt(o3, 0, 3, '.5f')} | {fmt(o3, 3, 6, '.3f')} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--yaw-180-seed", type=int, nargs="*", default=[],
                    help="extra seeds run with the yaw forced to 180 degrees")
    ap.add_argument("--size", default="large")
    ap.add_argument("--format", choices=["ply", "xyz"], default="ply",
                    help="soundings file both tools read (the model is always PLY)")
    ap.add_argument("--open3d-voxel", type=float, default=0.4)
    ap.add_argument("--open3d-runs", type=int, default=None,
                    help="Open3D is not deterministic (its RANSAC draws on threads): "
                         "run it this many times and compare against its best "
                         "(default 3; 1 per draw with --noise-draws)")
    ap.add_argument("--range-noise", type=float, default=None,
                    help="range noise at nadir, metres (default: the scene's own, 5 cm for large)")
    ap.add_argument("--noise-seed", type=int, default=None,
                    help="range-noise draw of its own (default: the scene seed's own draw)")
    ap.add_argument("--noise-draws", type=int, default=1,
                    help="K > 1: both tools on K noise draws per scene, mean and RMS errors")
    ap.add_argument("--from-log", nargs="+", default=None,
                    help="print the --noise-draws table from the per-draw JSON lines of earlier runs "
                         "(e.g. two runs over noise seeds 1-3 and 4-6), running nothing")
    ap.add_argument("--target", default="target/release")
    args = ap.parse_args()
    if args.from_log:
        records = []
        for path in args.from_log:
            for line in open(path):
                if line.startswith("{") and '"noise_seed"' in line:
                    records.append(json.loads(line))
        return summarise(records)
    seafuse = os.path.join(args.target, "seafuse")
    gen = os.path.join(args.target, "examples", "register_scene")
    runs = [(s, None) for s in args.seeds] + [(s, 180.0) for s in args.yaw_180_seed]
    if args.noise_draws > 1:
        return noise_draws(args, seafuse, gen, runs)
    open3d_runs = args.open3d_runs if args.open3d_runs is not None else 3
    rows = []
    for seed, yaw in runs:
        with tempfile.TemporaryDirectory() as d:
            truth = write_scene(gen, d, seed, args.size, yaw, args.range_noise, args.noise_seed)
            model, soundings = f"{d}/model.ply", f"{d}/soundings.{args.format}"
            sf, sf_wall, sf_cpu, err = run_seafuse(seafuse, model, soundings)
            o3s = [run_open3d(model, soundings, args.open3d_voxel) for _ in range(max(1, open3d_runs))]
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
