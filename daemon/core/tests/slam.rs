//! Bathymetric SLAM against the simulator's truth, on drawn sites without
//! a model (an aircraft wreck, bare rippled seabed, a slope) at the nominal
//! and twice the nominal current drift.
//!
//! Swaths are built as in `onboard.rs`: the simulator's true geometry
//! moved by the INS error it injected, outliers flagged as a perfect filter
//! would. The measures use each sounding at its exact range, so they score
//! the navigation's error and its correction, not the sonar's range noise:
//! - pass-to-pass offset: per 2 m cell of seabed that two passes (survey
//!   lines) both cover, the distance between the passes' mean errors there;
//!   the median over cells and pairs;
//! - relative accuracy: the p95 of the soundings' error after removing the
//!   one translation that best fits the whole survey.
//!
//! - the closures' covariance: their error against the truth, squared and
//!   weighted by their information, per constrained direction (1 if the
//!   covariance is honest).
//!
//! One seed per case by default (CI's time); `SLAM_SEEDS=20` for the
//! note's figures:
//! `SLAM_SEEDS=20 cargo test --profile checked -p seafuse-core --test slam -- --nocapture`.

use nalgebra::Vector3;
use seafuse_core::slam::{Closure, SlamParams, SlamSurvey};
use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};
use seafuse_sim::score::percentile;
use seafuse_sim::sites::{SiteKind, draw};
use seafuse_sim::{Outlier, Scenario, Simulation};
use std::collections::BTreeMap;

/// The nominal scenario's current drift, m/s east, north.
const NOMINAL_DRIFT: [f64; 2] = [0.002, -0.001];

struct Ping {
    swath: Swath,
    line: Option<u32>,
    /// (exact-range navigated position, true position) of each good sounding.
    pairs: Vec<([f64; 3], [f64; 3])>,
}

fn simulate(s: Scenario) -> Vec<Ping> {
    let sim = Simulation::new(s).unwrap();
    let ins = sim.ins();
    let j = sim.grid.jacobian;
    let mut pings = Vec::with_capacity(sim.ping_count());
    for i in 0..sim.ping_count() {
        let Some((ping, truth)) = sim.ping(i) else { continue };
        let k = ins.partition_point(|(_, t)| t.utc_ns < truth.utc_ns).min(ins.len() - 1);
        let err = ins[k].1;
        let de = j[0][0] * err.error_east + j[0][1] * err.error_north;
        let dn = j[1][0] * err.error_east + j[1][1] * err.error_north;
        let [se, sn, sd] = truth.sonar_utm;
        let (sa, ca) = err.error_heading.sin_cos();
        let mut soundings = Vec::with_capacity(ping.beams.len());
        let mut pairs = Vec::new();
        for (beam, t) in ping.beams.iter().zip(&truth.beams) {
            let detected = t.measured_range.is_finite() && t.true_range.is_finite();
            let k = if detected { t.measured_range / t.true_range } else { 0.0 };
            let [pe, pn, pd] = t.point_utm;
            let turn = |ve: f64, vn: f64| (ve * ca + vn * sa, -ve * sa + vn * ca);
            let (re, rn) = turn(k * (pe - se), k * (pn - sn));
            let good = detected && t.outlier == Outlier::None;
            let mut flags = Flags::default();
            if !detected {
                flags.insert(Flags::NO_DETECTION);
            } else if !good {
                flags.insert(Flags::SPIKE);
            }
            if good {
                let (te, tn) = turn(pe - se, pn - sn);
                pairs.push(([se + de + te, sn + dn + tn, -(pd + err.error_depth)], [pe, pn, -pd]));
            }
            let depth = if detected { sd + err.error_depth + k * (pd - sd) } else { f64::NAN };
            soundings.push(Sounding {
                ping: truth.ping,
                beam: beam.beam,
                easting: se + de + re,
                northing: sn + dn + rn,
                depth,
                angle: beam.rx_angle,
                range: t.measured_range as f32,
                across: 0.0,
                along: 0.0,
                below_sonar: (k * (pd - sd)) as f32,
                quality: beam.quality,
                uncertainty: beam.uncertainty,
                flags,
            });
        }
        let mission_s = (truth.utc_ns - sim.start_utc_ns) as f64 * 1e-9;
        let line = sim.trajectory.at(mission_s).line;
        let swath = Swath {
            ping: truth.ping,
            time_utc_ns: truth.utc_ns,
            pose: VehiclePose {
                easting: se + de,
                northing: sn + dn,
                depth: sd,
                ..Default::default()
            },
            utm_zone: sim.utm_zone as i8,
            soundings,
        };
        pings.push(Ping { swath, line, pairs });
    }
    pings
}

/// Pass-to-pass median offset and relative-accuracy p95, metres, of the
/// soundings moved by `correction(time)`.
fn measure(pings: &[Ping], correction: impl Fn(i64) -> [f64; 3]) -> (f64, f64) {
    let mut errors = Vec::new();
    // (cell, line) → sum of errors and count.
    type Cell = ((i64, i64), u32);
    let mut cells: BTreeMap<Cell, ([f64; 3], usize)> = BTreeMap::new();
    for p in pings {
        let c = correction(p.swath.time_utc_ns);
        for (nav, truth) in &p.pairs {
            let e = [0, 1, 2].map(|k| nav[k] + c[k] - truth[k]);
            errors.push(e);
            if let Some(line) = p.line {
                let cell = ((truth[0] / 2.0).floor() as i64, (truth[1] / 2.0).floor() as i64);
                let slot = cells.entry((cell, line)).or_insert(([0.0; 3], 0));
                for (sum, v) in slot.0.iter_mut().zip(e) {
                    *sum += v;
                }
                slot.1 += 1;
            }
        }
    }
    let n = errors.len() as f64;
    let mean = [0, 1, 2].map(|k| errors.iter().map(|e| e[k]).sum::<f64>() / n);
    let mut rel: Vec<f64> = errors
        .iter()
        .map(|e| {
            ((e[0] - mean[0]).powi(2) + (e[1] - mean[1]).powi(2) + (e[2] - mean[2]).powi(2)).sqrt()
        })
        .collect();
    let mut by_cell: BTreeMap<(i64, i64), Vec<[f64; 3]>> = BTreeMap::new();
    for ((cell, _), (sum, count)) in &cells {
        // Enough soundings that the cell's mean is the pass's offset, not noise.
        if *count >= 20 {
            by_cell.entry(*cell).or_default().push(sum.map(|s| s / *count as f64));
        }
    }
    let mut offsets = Vec::new();
    for means in by_cell.values() {
        for (i, a) in means.iter().enumerate() {
            for b in &means[i + 1..] {
                offsets.push(
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt(),
                );
            }
        }
    }
    assert!(offsets.len() > 50, "too few overlapping cells: {}", offsets.len());
    (percentile(&mut offsets, 0.5), percentile(&mut rel, 0.95))
}

struct Figures {
    nav: (f64, f64),
    slam: (f64, f64),
    accepted: usize,
    /// Accepted closures that constrain any horizontal direction.
    horizontal: usize,
    /// Closures' squared error per constrained direction (see the top).
    chi2_per_direction: f64,
}

/// The navigation's mean error over the pings of `[from, to]`: what a
/// submap's correction should be.
fn true_correction(pings: &[Ping], from: i64, to: i64) -> Vector3<f64> {
    let mut sum = Vector3::zeros();
    let mut n = 0.0_f64;
    for p in pings.iter().filter(|p| (from..=to).contains(&p.swath.time_utc_ns)) {
        for (nav, truth) in &p.pairs {
            sum += Vector3::new(truth[0] - nav[0], truth[1] - nav[1], truth[2] - nav[2]);
            n += 1.0;
        }
    }
    sum / n.max(1.0)
}

fn run(kind: SiteKind, seed: u64, drift_factor: f64) -> Figures {
    let mut s = draw(kind, seed);
    s.ins.current_bias_mps = NOMINAL_DRIFT.map(|d| d * drift_factor);
    let pings = simulate(s);
    // `SLAM_SLOPE_NORMAL_DEG=2` for the figures with closures on slopes of 2°
    // and more holding their normal (see `SlamParams::slope_normal_deg`).
    let slope_normal_deg = std::env::var("SLAM_SLOPE_NORMAL_DEG").ok().and_then(|v| v.parse().ok());
    let mut slam = SlamSurvey::new(SlamParams { slope_normal_deg, ..Default::default() });
    let mut closures: Vec<Closure> = Vec::new();
    for p in &pings {
        if let Some(u) = slam.push(&p.swath) {
            closures.extend(u.accepted);
        }
    }
    if let Some(u) = slam.finish() {
        closures.extend(u.accepted);
    }
    let counts = slam.counts();
    let (mut chi2, mut directions) = (0.0, 0);
    let mut horizontal = 0;
    let submaps = slam.submaps();
    for c in &closures {
        let (Some(a), Some(b)) = (submaps.get(c.old as usize), submaps.get(c.new as usize)) else {
            continue;
        };
        let truth = true_correction(&pings, b.start_ns, b.end_ns)
            - true_correction(&pings, a.start_ns, a.end_ns);
        let e = c.shift - truth;
        chi2 += (e.transpose() * c.information * e)[0];
        directions += c.constrained;
        let h = c.information.fixed_view::<2, 3>(0, 0);
        if h.iter().any(|v| *v != 0.0) {
            horizontal += 1;
        }
    }
    let nav = measure(&pings, |_| [0.0; 3]);
    let corrected =
        measure(&pings, |t| slam.correction_at(t).map(|c| [c.x, c.y, c.z]).unwrap_or([0.0; 3]));
    let f = Figures {
        nav,
        slam: corrected,
        accepted: counts.closures_accepted,
        horizontal,
        chi2_per_direction: chi2 / directions.max(1) as f64,
    };
    eprintln!(
        "{kind:?} seed {seed} drift ×{drift_factor}: pass-to-pass {:.2} → {:.2} cm, relative p95 {:.2} → {:.2} cm; {} submaps, closures {} accepted ({} horizontal) {} rejected ({} degenerate), χ² per direction {:.2}, last solve {} iterations",
        f.nav.0 * 100.0,
        f.slam.0 * 100.0,
        f.nav.1 * 100.0,
        f.slam.1 * 100.0,
        counts.submaps,
        f.accepted,
        f.horizontal,
        counts.closures_rejected,
        counts.closures_degenerate,
        f.chi2_per_direction,
        counts.last_solve.iterations,
    );
    f
}

fn seeds() -> u64 {
    std::env::var("SLAM_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(1)
}

fn median(runs: &[Figures], f: impl Fn(&Figures) -> f64) -> f64 {
    let mut v: Vec<f64> = runs.iter().map(f).collect();
    percentile(&mut v, 0.5)
}

/// Runs every seed at the nominal and twice the nominal drift, prints the
/// medians per drift, checks what holds on every site, and returns the
/// runs per drift.
fn evaluate(kind: SiteKind) -> Vec<Vec<Figures>> {
    let mut all = Vec::new();
    for factor in [1.0, 2.0] {
        let runs: Vec<Figures> = (0..seeds()).map(|seed| run(kind, seed, factor)).collect();
        eprintln!(
            "{kind:?} drift ×{factor}, {} seeds, medians: pass-to-pass {:.2} → {:.2} cm, relative p95 {:.2} → {:.2} cm, χ² per direction {:.2}",
            runs.len(),
            median(&runs, |f| f.nav.0) * 100.0,
            median(&runs, |f| f.slam.0) * 100.0,
            median(&runs, |f| f.nav.1) * 100.0,
            median(&runs, |f| f.slam.1) * 100.0,
            median(&runs, |f| f.chi2_per_direction),
        );
        all.push(runs);
    }
    for f in all.iter().flatten() {
        assert!(f.accepted > 0, "a survey with no closure accepted");
        // The covariance holds to within a factor of a few on sites nobody
        // tuned it to: a gross misfit is a constraint the graph trusts
        // far more than it should.
        assert!(f.chi2_per_direction < 6.0, "χ² per direction {}", f.chi2_per_direction);
        // Where the seabed constrains nothing the graph leaves the
        // navigation as it was, and where it constrains one direction the
        // graph corrects that one: never worse than navigation alone.
        assert!(f.slam.0 <= 1.02 * f.nav.0 + 1e-3, "pass-to-pass {:?} vs {:?}", f.slam, f.nav);
        assert!(f.slam.1 <= 1.02 * f.nav.1 + 1e-3, "relative {:?} vs {:?}", f.slam, f.nav);
    }
    all
}

#[test]
fn slam_makes_an_aircraft_site_consistent() {
    for runs in evaluate(SiteKind::Aircraft) {
        // The wreck constrains every direction on most sites; on a few
        // (a small wreck, drift beyond the basin test) no closure does.
        let horizontal = runs.iter().filter(|f| f.horizontal > 0).count();
        assert!(2 * horizontal >= runs.len(), "{horizontal} of {}", runs.len());
        // The targets, on the median site: passes within 2 cm of
        // each other, relative accuracy p95 within 5 cm, and several times
        // better than the navigation's.
        let (p2p, rel) = (median(&runs, |f| f.slam.0), median(&runs, |f| f.slam.1));
        assert!(p2p < 0.02, "median pass-to-pass {p2p}");
        assert!(rel < 0.05, "median relative p95 {rel}");
        assert!(p2p < 0.2 * median(&runs, |f| f.nav.0));
        assert!(rel < 0.3 * median(&runs, |f| f.nav.1));
    }
}

/// On a bare seabed each closure constrains what the seabed does: across
/// sand ripples, and the depth (down a slope too, with the depth, under
/// `SlamParams::slope_normal_deg`). The graph corrects the drift along the
/// site's one such direction; along the crests or the contour the
/// navigation's drift stays, which is why the figures are not met
/// there. What holds: on rippled seabed most sites find such closures
/// (`ripples`), and over enough seeds for a median to mean something the
/// median site is better than navigation alone.
fn bare(kind: SiteKind, ripples: bool) {
    for runs in evaluate(kind) {
        let horizontal = runs.iter().filter(|f| f.horizontal > 0).count();
        assert!(!ripples || 2 * horizontal >= runs.len(), "{horizontal} of {}", runs.len());
        if runs.len() >= 10 {
            let (p2p, rel) = (median(&runs, |f| f.slam.0), median(&runs, |f| f.slam.1));
            assert!(p2p < median(&runs, |f| f.nav.0), "{kind:?}: median pass-to-pass {p2p}");
            assert!(rel < median(&runs, |f| f.nav.1), "{kind:?}: median relative p95 {rel}");
        }
    }
}

#[test]
fn slam_corrects_a_rippled_seabed_across_its_crests() {
    bare(SiteKind::Rippled, true);
}

#[test]
fn slam_leaves_a_slope_no_worse() {
    bare(SiteKind::Slope, false);
}

#[test]
fn slam_is_bit_identical_run_to_run() {
    let mut s = draw(SiteKind::Aircraft, 5);
    s.max_duration_s = Some(150.0);
    let pings = simulate(s);
    let corrections = || {
        let mut slam = SlamSurvey::new(SlamParams::default());
        let mut out = Vec::new();
        for p in &pings {
            if slam.push(&p.swath).is_some() {
                out.push(slam.correction_at(p.swath.time_utc_ns).map(|c| [c.x, c.y, c.z]));
            }
        }
        (out, slam.counts())
    };
    let (a, ca) = corrections();
    let (b, cb) = corrections();
    assert!(ca.closures_accepted > 0);
    assert_eq!(ca, cb);
    assert_eq!(
        a.iter().map(|c| c.map(|v| v.map(f64::to_bits))).collect::<Vec<_>>(),
        b.iter().map(|c| c.map(|v| v.map(f64::to_bits))).collect::<Vec<_>>()
    );
}
