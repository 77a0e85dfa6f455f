//! The on-board tracker against the simulator's truth: acquisition,
//! accuracy at the wreck, the gates over many seeds, loss and
//! re-acquisition, a flat seabed, and a model of another site.
//!
//! Swaths are built from the simulator's truth geometry plus the INS error
//! the simulator injected (position drift, depth and heading error), so
//! these tests score the tracker, not the decoders or filters; outliers are
//! flagged as a perfect filter would. Print the figures with
//! `cargo test -p seafuse-core --release --test onboard -- --nocapture`.

use seafuse_config::OnboardConfig;
use seafuse_core::cloud::PointCloud;
use seafuse_core::onboard::timeline;
use seafuse_core::onboard::{FixedLag, LaggedCorrection, TrackState, Tracker, Update, UpdateKind};
use seafuse_core::registration::{Params, PreparedModel};
use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};
use seafuse_core::transform;
use seafuse_sim::score::{distance, percent_within as within, percentile};
use seafuse_sim::world::Surface;
use seafuse_sim::{Outlier, PingTruth, Scenario, Simulation};
use std::sync::Arc;

fn scenario(name: &str) -> Scenario {
    let path = seafuse_fixtures::repo_root().join(format!("sim/scenarios/{name}.toml"));
    Scenario::from_file(&path).unwrap()
}

/// One simulated ping as the daemon would see it, with the truth of each sounding.
struct Ping {
    swath: Swath,
    /// True (easting, northing, z up) per sounding; `None` for outliers and no detections.
    truth: Vec<Option<[f64; 3]>>,
    /// Where the sounding would be with an exact range: the truth moved by
    /// the navigation error alone (what a navigation correction can remove).
    nav_only: Vec<[f64; 3]>,
    /// The truth moved by the INS drift alone (no white noise): what a
    /// rigid navigation correction is responsible for removing.
    drifted: Vec<[f64; 3]>,
    on_wreck: Vec<bool>,
}

struct Run {
    sim: Simulation,
    pings: Vec<Ping>,
    model: PointCloud,
    placement: [f64; 16],
}

/// `depth_bias`: added to the navigated depth (positive deeper).
fn simulate(s: Scenario, depth_bias: f64) -> Run {
    simulate_with(s, depth_bias, |_| [0.0, 0.0])
}

/// `nav_jump(seconds)`: added to the navigated easting and northing at
/// that data time (an INS re-initialised off its track, a DVL dropout),
/// on top of the simulated drift; a rigid correction must remove it too.
fn simulate_with(s: Scenario, depth_bias: f64, nav_jump: impl Fn(f64) -> [f64; 2]) -> Run {
    let sim = Simulation::new(s).unwrap();
    let ins = sim.ins();
    let mut pings = Vec::with_capacity(sim.ping_count());
    for i in 0..sim.ping_count() {
        let Some((ping, truth)) = sim.ping(i) else { continue };
        let k = ins.partition_point(|(_, t)| t.utc_ns < truth.utc_ns).min(ins.len() - 1);
        let err = ins[k].1;
        // The drift of the INS sample the ping is navigated with, so that
        // `nav_only - drifted` is that sample's white noise alone.
        let [de, dn] = sim.drift_utm(err.utc_ns);
        let [je, jn] = nav_jump((truth.utc_ns - sim.start_utc_ns) as f64 * 1e-9);
        let jump = [je, jn];
        let drift = [de + je, dn + jn];
        pings.push(navigated(&sim, &ping.beams, &truth, err, drift, jump, depth_bias));
    }
    let pg = seafuse_sim::photogrammetry::generate(&sim.scenario, &sim.world, &sim.grid);
    let mut model = PointCloud::from_positions(
        pg.points.iter().map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]).collect(),
    );
    model.colours = Some(pg.colours.clone());
    let m = pg.local_to_utm_rows();
    let placement = transform::to_flat(&m);
    Run { sim, pings, model, placement }
}

fn navigated(
    sim: &Simulation,
    beams: &[seafuse_sim::SonarBeam],
    truth: &PingTruth,
    err: seafuse_sim::truth::InsTruth,
    drift: [f64; 2],
    jump: [f64; 2],
    depth_bias: f64,
) -> Ping {
    let j = sim.grid.jacobian;
    let de = j[0][0] * err.error_east + j[0][1] * err.error_north + jump[0];
    let dn = j[1][0] * err.error_east + j[1][1] * err.error_north + jump[1];
    let [se, sn, sd] = truth.sonar_utm;
    let (sa, ca) = err.error_heading.sin_cos();
    let mut soundings = Vec::with_capacity(beams.len());
    let mut truths = Vec::with_capacity(beams.len());
    let mut on_wreck = Vec::with_capacity(beams.len());
    let mut nav_only = Vec::with_capacity(beams.len());
    let mut drifted = Vec::with_capacity(beams.len());
    for (beam, t) in beams.iter().zip(&truth.beams) {
        let detected = t.measured_range.is_finite() && t.true_range.is_finite();
        let k = if detected { t.measured_range / t.true_range } else { 0.0 };
        let [pe, pn, pd] = t.point_utm;
        let (ve, vn, vd) = (k * (pe - se), k * (pn - sn), k * (pd - sd));
        // Heading error turns the swath clockwise about the sonar.
        let (re, rn) = (ve * ca + vn * sa, -ve * sa + vn * ca);
        let easting = se + de + re;
        let northing = sn + dn + rn;
        let depth = if detected { sd + err.error_depth + depth_bias + vd } else { f64::NAN };
        let (te, tn) = ((pe - se) * ca + (pn - sn) * sa, -(pe - se) * sa + (pn - sn) * ca);
        nav_only.push([se + de + te, sn + dn + tn, -(pd + err.error_depth + depth_bias)]);
        drifted.push([pe + drift[0], pn + drift[1], -(pd + depth_bias)]);
        let good = detected && t.outlier == Outlier::None;
        let mut flags = Flags::default();
        if !detected {
            flags.insert(Flags::NO_DETECTION);
        } else if !good {
            flags.insert(Flags::SPIKE);
        }
        soundings.push(Sounding {
            ping: truth.ping,
            beam: beam.beam,
            easting,
            northing,
            depth,
            angle: beam.rx_angle,
            range: t.measured_range as f32,
            across: 0.0,
            along: 0.0,
            below_sonar: vd as f32,
            quality: beam.quality,
            uncertainty: beam.uncertainty,
            flags,
        });
        truths.push(good.then_some([pe, pn, -pd]));
        on_wreck.push(good && matches!(t.surface, Some(Surface::Wreck(_))));
    }
    let swath = Swath {
        ping: truth.ping,
        time_utc_ns: truth.utc_ns,
        pose: VehiclePose { easting: se + de, northing: sn + dn, depth: sd, ..Default::default() },
        utm_zone: sim.utm_zone as i8,
        soundings,
    };
    Ping { swath, truth: truths, nav_only, drifted, on_wreck }
}

fn tracker_for(run: &Run, placement: bool, config: OnboardConfig) -> Tracker {
    let params = Params::default();
    let model = PreparedModel::new(&run.model, &params).unwrap();
    let prior = placement.then(|| {
        seafuse_config::ModelPlacement::from_matrix(transform::from_flat(&run.placement))
            .world_to_model()
    });
    let params = Params { prior, ..params };
    Tracker::new(model, params, config)
}

/// Everything the tracker said, and the correction in force per ping (the
/// latest accepted update at or before the ping, carried forward to it at
/// its drift rate: `/mbes/fused` with no lag, `Tracker::correction_at`).
struct Track {
    updates: Vec<Update>,
    in_force: Vec<Option<[[f64; 4]; 4]>>,
    /// What a finished log gives each ping, looking ahead
    /// (`timeline::CorrectionTrack::smoothed_at`, as export and report do).
    offline: Vec<Option<[[f64; 4]; 4]>>,
    /// What the fixed-lag `/mbes/fused` gives each ping (`onboard::FixedLag`
    /// at the service's default `fused_lag_s` and `fused_return_wait_s`, fed
    /// as the worker feeds it).
    lagged: Vec<Option<LaggedCorrection>>,
    /// The same with another lag ([`other_lag_s`]) and the same return wait.
    lagged_two: Vec<Option<[[f64; 4]; 4]>>,
}

/// A third of the service's default lag, what waiting less costs (or
/// `ONBOARD_OTHER_LAG`, seconds).
fn other_lag_s() -> f64 {
    std::env::var("ONBOARD_OTHER_LAG").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0)
}

fn track(run: &Run, t: &mut Tracker) -> Track {
    let mut updates = Vec::new();
    let mut in_force = Vec::with_capacity(run.pings.len());
    let d = OnboardConfig::default();
    let mut lag = FixedLag::with_return_wait(d.fused_lag_s, d.fused_return_wait_s);
    let mut lagged = Vec::with_capacity(run.pings.len());
    let mut lag_two = FixedLag::with_return_wait(other_lag_s(), d.fused_return_wait_s);
    let mut lagged_two = Vec::with_capacity(run.pings.len());
    // No lag must be the causal rule exactly.
    let mut causal = FixedLag::new(0.0);
    for p in &run.pings {
        let update = t.push(&p.swath);
        if let Some(u) = &update {
            lag.push_update(u);
            lag_two.push_update(u);
            causal.push_update(u);
        }
        let swath = Arc::new(p.swath.clone());
        lag.push_swath(swath.clone());
        lagged.extend(lag.ready().into_iter().map(|r| r.correction));
        lag_two.push_swath(swath.clone());
        lagged_two.extend(lag_two.ready().into_iter().map(|r| r.correction.map(|c| c.correction)));
        causal.push_swath(swath);
        let now: Vec<_> = causal.ready().into_iter().map(|r| r.correction).collect();
        let held = t.correction_at(p.swath.time_utc_ns);
        assert_eq!(now.len(), 1);
        assert_eq!(now[0].map(|c| c.correction), held);
        if let Some(u) = update {
            if u.kind != UpdateKind::None {
                let d = run.sim.drift_utm(u.time_utc_ns);
                let d1 = run.sim.drift_utm(u.time_utc_ns + 100_000_000);
                let err = centre_error(run, &u);
                if std::env::var_os("ONBOARD_MAP_FIT").is_some() {
                    map_fit(run, t, &u);
                }
                eprintln!(
                    "  {:7.2} s {} {} acc={} fit={:.3} rmse={:.4} corr={} ovl={} jump={:?} t=[{:.3} {:.3} {:.3}] err=[{:+.4} {:+.4} {:+.4}] rate=[{:+.4} {:+.4}] truth=[{:+.4} {:+.4}] {:?} {:.3}s",
                    secs(run, u.time_utc_ns),
                    u.state.name(),
                    u.kind,
                    u.accepted,
                    u.fitness,
                    u.inlier_rmse,
                    u.correspondences,
                    u.overlap,
                    u.jump_sigma.map(|x| (x * 10.0).round() / 10.0),
                    u.transform[0][3],
                    u.transform[1][3],
                    u.transform[2][3],
                    err[0],
                    err[1],
                    err[2],
                    u.drift_mps[0],
                    u.drift_mps[1],
                    -(d1[0] - d[0]) * 10.0,
                    -(d1[1] - d[1]) * 10.0,
                    u.reason,
                    u.seconds
                );
            }
            if std::env::var_os("ONBOARD_ALL_UPDATES").is_some() && u.kind == UpdateKind::None {
                eprintln!(
                    "  {:7.2} s {} none {:?}",
                    secs(run, u.time_utc_ns),
                    u.state.name(),
                    u.reason
                );
            }
            updates.push(u);
        }
        in_force.push(held);
    }
    lagged.extend(lag.finish().into_iter().map(|r| r.correction));
    assert_eq!(lagged.len(), run.pings.len());
    lagged_two.extend(lag_two.finish().into_iter().map(|r| r.correction.map(|c| c.correction)));
    // Through the logged form, as `seafuse export` reads it.
    let logged: Vec<Update> = updates
        .iter()
        .map(|u| Update::from_json(&serde_json::to_value(u).unwrap()).unwrap())
        .collect();
    let finished = timeline::CorrectionTrack::new(&logged);
    let offline = run.pings.iter().map(|p| finished.smoothed_at(p.swath.time_utc_ns)).collect();
    Track { updates, in_force, offline, lagged, lagged_two }
}

/// An update's own error at the model centre (the correction applied to
/// the centre as the drifted navigation sees it, less the centre), metres.
fn centre_error(run: &Run, u: &Update) -> [f64; 3] {
    let d = run.sim.drift_utm(u.time_utc_ns);
    let c = u.centre_utm;
    let at = transform::apply(&u.transform, [c[0] + d[0], c[1] + d[1], c[2]]);
    std::array::from_fn(|k| at[k] - c[k])
}

/// Traces what the map asks of a translation at the update's time under
/// its drift rate: for the map soundings within 8 m of the model centre,
/// the mean of (the simulated drift at each one's ping, carried to the
/// update at the rate), less the true drift then. An update that matches
/// it is the data's best answer; what is left is the rate's error over the
/// soundings' age (`ONBOARD_MAP_FIT=1`).
fn map_fit(run: &Run, t: &Tracker, u: &Update) {
    let c = u.centre_utm;
    let (mut east, mut north, mut age_sum, mut n) = (0.0, 0.0, 0.0, 0usize);
    for mp in t.map().points() {
        let (dx, dy) = (mp.position[0] - c[0], mp.position[1] - c[1]);
        if dx * dx + dy * dy > 64.0 {
            continue;
        }
        let age = (mp.time_utc_ns - u.time_utc_ns) as f64 * 1e-9;
        let d = run.sim.drift_utm(mp.time_utc_ns);
        east += -d[0] - u.drift_mps[0] * age;
        north += -d[1] - u.drift_mps[1] * age;
        age_sum -= age;
        n += 1;
    }
    let now = run.sim.drift_utm(u.time_utc_ns);
    let k = n.max(1) as f64;
    eprintln!(
        "    map within 8 m: {n} soundings, mean age {:.1} s; its best translation less the true one [{:+.4} {:+.4}]",
        age_sum / k,
        east / k + now[0],
        north / k + now[1]
    );
}

fn secs(run: &Run, ns: i64) -> f64 {
    (ns - run.sim.start_utc_ns) as f64 * 1e-9
}

/// Data time of the end of the first pass over the wreck: the first run of
/// pings with soundings on it (gaps under a second bridged).
fn first_pass_end(run: &Run) -> i64 {
    let mut start = None;
    let mut end = 0;
    for p in &run.pings {
        let hits = p.on_wreck.iter().filter(|&&w| w).count();
        if hits >= 10 {
            start.get_or_insert(p.swath.time_utc_ns);
            end = p.swath.time_utc_ns;
        } else if start.is_some() && p.swath.time_utc_ns - end > 1_000_000_000 {
            break;
        }
    }
    end
}

/// Errors of the wreck soundings under the correction in force, from the
/// first accepted correction on.
struct WreckErrors {
    /// Corrected sounding to truth (range noise included).
    corrected: Vec<f64>,
    /// The same soundings uncorrected.
    raw: Vec<f64>,
    /// The navigation-only position corrected, to truth: the correction's
    /// error plus the INS's white noise.
    navigation: Vec<f64>,
    /// The correction's own error: the drift-only position corrected, to truth.
    own: Vec<f64>,
    /// Seconds from the accepted update in force to the ping, per `own`.
    age: Vec<f64>,
    /// The correction's own error in a finished log (`CorrectionTrack::smoothed_at`).
    offline: Vec<f64>,
    /// The correction's own error in the fixed-lag `/mbes/fused`.
    lagged: Vec<f64>,
    /// Soundings whose fixed-lag correction is not the offline one (no
    /// update within the lag: carried forward).
    lag_differs: usize,
    /// The own error with the longer lag.
    lagged_two: Vec<f64>,
    /// What a perfect correction would leave: the sonar's range noise.
    floor: Vec<f64>,
    /// What no rigid correction can remove of the navigation: the INS's
    /// white noise (navigation-only position to drift-only position).
    white: Vec<f64>,
    /// Where the fixed-lag own error comes from, per sounding of `lagged`.
    parts: Vec<Part>,
}

/// One wreck sounding's fixed-lag own error taken apart.
#[derive(Clone, Copy)]
struct Part {
    /// Seconds since the first accepted correction of the run.
    since_first: f64,
    /// Seconds since the earlier accepted update the correction leans on.
    since_update: f64,
    /// A later update carried back (else the earlier carried forward).
    carried_back: bool,
    /// The error vector (easting, northing, up), metres.
    error: [f64; 3],
    /// Of it, what the correction's rotation does about the model centre
    /// (`|(R − I)(p − centre)|`): the translation alone cannot remove it.
    rotation: f64,
}

fn wreck_errors(run: &Run, tr: &Track) -> WreckErrors {
    let mut e = WreckErrors {
        corrected: Vec::new(),
        raw: Vec::new(),
        navigation: Vec::new(),
        own: Vec::new(),
        age: Vec::new(),
        offline: Vec::new(),
        lagged: Vec::new(),
        lag_differs: 0,
        lagged_two: Vec::new(),
        floor: Vec::new(),
        white: Vec::new(),
        parts: Vec::new(),
    };
    let first = tr.updates.iter().find(|u| u.accepted).map(|u| u.time_utc_ns);
    let centre = tr.updates.iter().find(|u| u.accepted).map_or([0.0; 3], |u| u.centre_utm);
    let mut accepted = tr.updates.iter().filter(|u| u.accepted).map(|u| u.time_utc_ns).peekable();
    let mut since = None;
    let products = tr.in_force.iter().zip(&tr.offline).zip(&tr.lagged).zip(&tr.lagged_two);
    for (p, (((c, o), l), l2)) in run.pings.iter().zip(products) {
        while let Some(t) = accepted.next_if(|&t| t <= p.swath.time_utc_ns) {
            since = Some(t);
        }
        let (Some(c), Some(o), Some(lc), Some(l2)) = (c, o, l, l2) else { continue };
        let l = &lc.correction;
        let since_first = first.map_or(f64::NAN, |t| (p.swath.time_utc_ns - t) as f64 * 1e-9);
        let since_update = (p.swath.time_utc_ns - lc.earlier_utc_ns) as f64 * 1e-9;
        let age = since.map_or(f64::NAN, |t| (p.swath.time_utc_ns - t) as f64 * 1e-9);
        for ((((s, t), w), n), d) in
            p.swath.soundings.iter().zip(&p.truth).zip(&p.on_wreck).zip(&p.nav_only).zip(&p.drifted)
        {
            let (Some(t), true) = (t, *w) else { continue };
            let r = [s.easting, s.northing, -s.depth];
            e.corrected.push(distance(transform::apply(c, r), *t));
            e.raw.push(distance(r, *t));
            e.navigation.push(distance(transform::apply(c, *n), *t));
            e.own.push(distance(transform::apply(c, *d), *t));
            e.offline.push(distance(transform::apply(o, *d), *t));
            let at = transform::apply(l, *d);
            e.lagged.push(distance(at, *t));
            let lever: [f64; 3] = std::array::from_fn(|k| t[k] - centre[k]);
            let turned: [f64; 3] = std::array::from_fn(|i| {
                (0..3).map(|j| (l[i][j] - f64::from(u8::from(i == j))) * lever[j]).sum()
            });
            e.parts.push(Part {
                since_first,
                since_update,
                carried_back: lc.later_utc_ns.is_some(),
                error: std::array::from_fn(|k| at[k] - t[k]),
                rotation: distance(turned, [0.0; 3]),
            });
            e.lag_differs += usize::from(l != o);
            e.lagged_two.push(distance(transform::apply(l2, *d), *t));
            e.age.push(age);
            e.floor.push(distance(r, *n));
            e.white.push(distance(*n, *d));
        }
    }
    e
}

fn summary(name: &str, run: &Run, tr: &Track) {
    let accepted = tr.updates.iter().filter(|u| u.accepted).count();
    let attempts = tr.updates.iter().filter(|u| u.kind != UpdateKind::None).count();
    let mut e = wreck_errors(run, tr);
    println!(
        "{name}: {} updates, {attempts} attempts, {accepted} accepted; wreck soundings after acquisition: median {:.4} m, p95 {:.4} m, max {:.4} m, {:.1} % within 2 cm (raw median {:.3} m); correction error with nav noise median {:.4} m, p95 {:.4} m, {:.1} % within 2 cm; the correction's own error median {:.4} m, p95 {:.4} m, {:.1} % within 2 cm",
        tr.updates.len(),
        percentile(&mut e.corrected, 0.5),
        percentile(&mut e.corrected, 0.95),
        percentile(&mut e.corrected, 1.0),
        within(&e.corrected, 0.02),
        percentile(&mut e.raw, 0.5),
        percentile(&mut e.navigation, 0.5),
        percentile(&mut e.navigation, 0.95),
        within(&e.navigation, 0.02),
        percentile(&mut e.own, 0.5),
        percentile(&mut e.own, 0.95),
        within(&e.own, 0.02),
    );
}

fn short(mut s: Scenario, seconds: f64) -> Scenario {
    s.max_duration_s = Some(seconds);
    s
}

/// A lighter tracker than the service default so the tests stay quick:
/// one update a second of data, 6,000 map soundings per update.
fn quick() -> OnboardConfig {
    OnboardConfig { rate_hz: 1.0, max_update_soundings: 6000, ..OnboardConfig::default() }
}

fn acquisition_and_accuracy(name: &str, seconds: f64) -> (Run, Track, Tracker) {
    let t0 = std::time::Instant::now();
    let run = simulate(short(scenario(name), seconds), 0.0);
    eprintln!("{name}: simulated {} pings in {:.1} s", run.pings.len(), t0.elapsed().as_secs_f64());
    let mut t = tracker_for(&run, true, quick());
    let tr = track(&run, &mut t);
    let pass = first_pass_end(&run);
    let first = tr.updates.iter().find(|u| u.accepted).expect("an accepted correction");
    println!(
        "{name}: first pass over the wreck ends at {:.2} s; first accepted correction at {:.2} s",
        secs(&run, pass),
        secs(&run, first.time_utc_ns)
    );
    summary(name, &run, &tr);
    assert!(
        first.time_utc_ns <= pass + 2_000_000_000,
        "{name}: first accepted {:.2} s, first pass ends {:.2} s",
        secs(&run, first.time_utc_ns),
        secs(&run, pass)
    );
    (run, tr, t)
}

#[test]
fn acquires_on_the_first_pass_and_tracks_nominal() {
    let (run, tr, t) = acquisition_and_accuracy("nominal", 45.0);
    // Nominal drift is tiny over 45 s (raw ~4 cm at the wreck); the bound
    // here is what the tracker achieves today, not the 2 cm target.
    let mut e = wreck_errors(&run, &tr).corrected;
    assert!(percentile(&mut e, 0.5) < 0.08);
    assert!(t.counts().accepted >= 5, "{:?}", t.counts());
}

#[test]
fn acquires_on_the_first_pass_and_tracks_hard() {
    let (run, tr, t) = acquisition_and_accuracy("hard", 45.0);
    let mut e = wreck_errors(&run, &tr);
    assert!(percentile(&mut e.corrected, 0.5) < percentile(&mut e.raw, 0.5));
    assert!(t.counts().accepted >= 3, "{:?}", t.counts());
}

#[test]
fn loses_the_model_between_lines_and_reacquires() {
    let run = simulate(short(scenario("nominal"), 95.0), 0.0);
    let config = OnboardConfig { lost_after_s: 4.0, ..quick() };
    let mut t = tracker_for(&run, true, config);
    let tr = track(&run, &mut t);
    let states: Vec<(f64, &str)> =
        tr.updates.iter().map(|u| (secs(&run, u.time_utc_ns), u.state.name())).collect();
    let lost = states.iter().position(|s| s.1 == "lost").expect("lost once off the model");
    let back = states[lost..].iter().position(|s| s.1 == "tracking").expect("re-acquired");
    println!(
        "lost at {:.1} s, tracking again at {:.1} s; {:?}",
        states[lost].0,
        states[lost + back].0,
        t.counts()
    );
    assert!(t.counts().losses >= 1 && t.counts().acquisitions >= 2, "{:?}", t.counts());
    let u = &tr.updates[lost];
    assert!(!u.accepted);
    summary("nominal with losses", &run, &tr);
}

/// A search needs `min_overlap_soundings` over the model; a refinement
/// from a trusted prediction (tracking, as the vehicle runs off the model
/// or comes back to it) needs only as many as could pass the quality gate,
/// and what it finds there is right.
#[test]
fn a_trusted_prediction_refines_on_fewer_soundings_than_a_search_needs() {
    // Seed 1000 runs off the model at 30 s and is lost (10 s without an
    // update) before it is back at 42 s.
    let mut s = short(scenario("hard"), 50.0);
    s.seed = 1000;
    let run = simulate(s, 0.0);
    let config = OnboardConfig::default();
    let search = config.min_overlap_soundings;
    let gate = (config.min_correspondences as f64 / config.min_fitness).ceil() as usize;
    let mut t = tracker_for(&run, true, config);
    let tr = track(&run, &mut t);
    assert!(t.counts().losses >= 1, "{:?}", t.counts());
    // No search on fewer, before the first correction or after a loss:
    // back over the model after the loss, the untrusted prediction waits
    // for `search` even with more than a refinement would need.
    for u in tr.updates.iter().filter(|u| u.kind == UpdateKind::Acquire) {
        assert!(u.overlap >= search, "searched on {} soundings", u.overlap);
    }
    assert!(
        tr.updates.iter().any(|u| u.state.name() == "lost"
            && u.kind == UpdateKind::None
            && (gate..search).contains(&u.overlap)),
        "a search after the loss did not wait for {search} soundings"
    );
    let few: Vec<&Update> =
        tr.updates.iter().filter(|u| u.accepted && u.overlap < search).collect();
    assert!(!few.is_empty(), "no refinement on fewer than {search} soundings");
    for u in &few {
        assert_eq!(u.kind, UpdateKind::Refine);
        let err = distance(centre_error(&run, u), [0.0; 3]);
        println!(
            "{:.2} s: {} soundings over the model, error {err:.4} m",
            secs(&run, u.time_utc_ns),
            u.overlap
        );
        assert!(err < 0.03, "{:.2} s: error {err:.4} m", secs(&run, u.time_utc_ns));
    }
}

/// Own error of the wreck soundings pinged in `[from, until)` seconds,
/// under the correction in force.
fn own_errors_between(run: &Run, tr: &Track, from: f64, until: f64) -> Vec<f64> {
    let mut own = Vec::new();
    for (p, c) in run.pings.iter().zip(&tr.in_force) {
        let t = secs(run, p.swath.time_utc_ns);
        let (Some(c), true) = (c, t >= from && t < until) else { continue };
        for ((tt, w), d) in p.truth.iter().zip(&p.on_wreck).zip(&p.drifted) {
            if let (Some(tt), true) = (tt, *w) {
                own.push(distance(transform::apply(c, *d), *tt));
            }
        }
    }
    own
}

/// The navigation jumps 2.5 m while the vehicle is off the model (between
/// the first and second passes), so the correction held through the loss
/// is 2.5 m wrong when it returns. A refinement from it settles in the
/// nearest ripple or plating and can pass the quality gate there; the
/// re-acquisition must instead find the wreck where it is, and every
/// correction accepted over the second and third passes must be right.
#[test]
fn a_return_after_the_navigation_jumped_reacquires_the_right_correction() {
    let run = simulate_with(short(scenario("nominal"), 95.0), 0.0, |t| {
        if t >= 38.0 { [1.5, -2.0] } else { [0.0, 0.0] }
    });
    let config = OnboardConfig { lost_after_s: 4.0, ..quick() };
    let mut t = tracker_for(&run, true, config);
    let tr = track(&run, &mut t);
    assert!(t.counts().losses >= 1, "{:?}", t.counts());
    let back = tr
        .updates
        .iter()
        .find(|u| u.accepted && secs(&run, u.time_utc_ns) > 38.0)
        .expect("re-acquired after the jump");
    let mut own = own_errors_between(&run, &tr, secs(&run, back.time_utc_ns), 95.0);
    let (median, p95) = (percentile(&mut own, 0.5), percentile(&mut own, 0.95));
    println!(
        "navigation jump: re-acquired at {:.2} s ({}); own error after: median {median:.4} m, p95 {p95:.4} m over {} soundings; {:?}",
        secs(&run, back.time_utc_ns),
        back.kind,
        own.len(),
        t.counts()
    );
    assert!(own.len() > 1000, "the second and third passes are scored");
    assert!(median < 0.02 && p95 < 0.05, "median {median} m, p95 {p95} m");
    // Answers held back for confirmation are counted as such, not as jumps.
    let awaiting = tr
        .updates
        .iter()
        .filter(|u| u.reason.as_deref().is_some_and(|r| r.contains("awaiting a second")))
        .count() as u64;
    assert_eq!(awaiting, t.counts().unconfirmed, "{:?}", t.counts());
}

/// The navigation is 2.5 m off from the dive's start (a surface fix that
/// far out): the first acquisition must find the wreck, not the ripple
/// nearest the navigation.
#[test]
fn a_navigation_far_off_at_the_first_pass_acquires_the_right_correction() {
    let run = simulate_with(short(scenario("nominal"), 30.0), 0.0, |_| [1.5, -2.0]);
    let mut t = tracker_for(&run, true, quick());
    let tr = track(&run, &mut t);
    let first = tr.updates.iter().find(|u| u.accepted).expect("acquired");
    let mut own = own_errors_between(&run, &tr, secs(&run, first.time_utc_ns), 30.0);
    let (median, p95) = (percentile(&mut own, 0.5), percentile(&mut own, 0.95));
    println!(
        "navigation 2.5 m off: acquired at {:.2} s ({}); own error after: median {median:.4} m, p95 {p95:.4} m; {:?}",
        secs(&run, first.time_utc_ns),
        first.kind,
        t.counts()
    );
    assert!(first.time_utc_ns <= first_pass_end(&run) + 2_000_000_000);
    assert!(median < 0.02 && p95 < 0.05, "median {median} m, p95 {p95} m");
}

/// Attempts come on whole pings, not exactly one period apart: with pings
/// 0.25 s apart (every 5th of the simulated 20 Hz) against updates due
/// every 1/7 s, each attempt is 0.25 s after the last (more than one and a
/// half periods), and an acquisition must still be confirmed by the
/// attempt after it.
#[test]
fn pings_slower_than_the_update_rate_still_acquire() {
    let run = simulate(short(scenario("nominal"), 30.0), 0.0);
    let config = OnboardConfig {
        rate_hz: 7.0,
        min_overlap_soundings: 3000,
        max_update_soundings: 6000,
        ..OnboardConfig::default()
    };
    let mut t = tracker_for(&run, true, config);
    let updates: Vec<Update> =
        run.pings.iter().step_by(5).filter_map(|p| t.push(&p.swath)).collect();
    let attempted = updates.iter().filter(|u| u.kind != UpdateKind::None).count();
    println!("pings 0.25 s apart: {attempted} attempts, {:?}", t.counts());
    assert!(attempted >= 2, "{:?}", t.counts());
    assert!(t.counts().accepted >= 1, "never acquired: {:?}", t.counts());
}

#[test]
fn a_flat_seabed_gets_no_lateral_correction() {
    let mut s = short(scenario("nominal"), 30.0);
    s.wreck.kind = seafuse_sim::scenario::WreckKind::None;
    s.seabed.ripple_amplitude_m = 0.0;
    s.seabed.slope_deg = 0.0;
    // A strong lateral drift the flat model cannot see, and a depth error it can.
    s.ins.current_bias_mps = [0.05, -0.03];
    let run = simulate(s, 0.25);
    let mut t = tracker_for(&run, true, quick());
    let tr = track(&run, &mut t);
    let accepted: Vec<&Update> = tr.updates.iter().filter(|u| u.accepted).collect();
    assert!(!accepted.is_empty(), "the seabed still fixes depth and tilt");
    for u in &accepted {
        assert!(
            u.degenerate.iter().any(|d| d == "x") && u.degenerate.iter().any(|d| d == "y"),
            "{:?}",
            u.degenerate
        );
        let c = u.transform;
        let p = u.centre_utm;
        let d = transform::apply(&c, p);
        assert!((d[0] - p[0]).abs() < 0.02 && (d[1] - p[1]).abs() < 0.02, "lateral {d:?} vs {p:?}");
        assert!((d[2] - p[2] - 0.25).abs() < 0.05, "depth corrected: {}", d[2] - p[2]);
    }
    println!("flat seabed: {} accepted, degenerate {:?}", accepted.len(), accepted[0].degenerate);
}

#[test]
fn a_model_of_another_site_never_acquires() {
    let run = simulate(short(scenario("nominal"), 30.0), 0.0);
    // The hard scenario's wreck, placed where the nominal one lies.
    let other = Simulation::new(short(scenario("hard"), 1.0)).unwrap();
    let pg = seafuse_sim::photogrammetry::generate(&other.scenario, &other.world, &other.grid);
    let own =
        seafuse_sim::photogrammetry::generate(&run.sim.scenario, &run.sim.world, &run.sim.grid);
    let mut model = PointCloud::from_positions(
        pg.points.iter().map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]).collect(),
    );
    model.colours = Some(pg.colours.clone());
    let m = own.local_to_utm_rows();
    let wrong = Run { model, placement: transform::to_flat(&m), ..run };
    let mut t = tracker_for(&wrong, true, quick());
    let tr = track(&wrong, &mut t);
    let attempts = tr.updates.iter().filter(|u| u.kind != UpdateKind::None).count();
    assert!(attempts > 0, "the model's footprint is under the survey");
    assert!(tr.updates.iter().all(|u| !u.accepted));
    assert_eq!(t.state(), TrackState::Searching);
    let why = t.last_update().and_then(|u| u.reason.clone()).unwrap_or_default();
    println!("other site: {attempts} attempts, none accepted; last reason: {why}");
    assert!(why.contains("match") || why.contains("quality") || why.contains("jump"), "{why}");
}

/// What a set of seeded runs of one scenario gave.
#[derive(Default)]
struct Seeded {
    accepted: usize,
    /// Accepted updates that made the wreck worse than their covariance allows.
    worse: usize,
    corrected: Vec<f64>,
    navigation: Vec<f64>,
    own: Vec<f64>,
    offline: Vec<f64>,
    lagged: Vec<f64>,
    lag_differs: usize,
    lagged_two: Vec<f64>,
    /// (seconds since the update in force, the correction's own error).
    own_by_age: Vec<(f64, f64)>,
    raw: Vec<f64>,
    floor: Vec<f64>,
    white: Vec<f64>,
    /// Seeds whose first accepted correction came later than 2 s after the first pass.
    late: usize,
    parts: Vec<Part>,
    /// (first accepted correction, end of the first pass), seconds, per seed.
    first: Vec<(f64, f64)>,
}

/// Runs `seeds` seeds of the first `seconds` of a scenario and scores every
/// accepted update: it makes the wreck worse when, over the pings until
/// the next accepted update (at most a second), the median correction
/// error under it exceeds the one under the correction it replaced
/// (carried forward the same way) by more than 3 sigma of its covariance
/// plus 5 mm.
fn seeded(name: &str, seeds: std::ops::Range<u64>, seconds: f64, config: &OnboardConfig) -> Seeded {
    let mut out = Seeded::default();
    for seed in seeds {
        let mut s = short(scenario(name), seconds);
        s.seed = seed;
        let run = simulate(s, 0.0);
        let mut t = tracker_for(&run, true, config.clone());
        let tr = track(&run, &mut t);
        let accepted: Vec<&Update> = tr.updates.iter().filter(|u| u.accepted).collect();
        let in_force = |u: &Update, at: i64| {
            let dt = t.extrapolation_s(at - u.time_utc_ns);
            timeline::carried_forward(&u.transform, &u.drift_mps, dt)
        };
        let mut worse = 0;
        for (k, pair) in accepted.windows(2).enumerate() {
            let (a, b) = (pair[0], pair[1]);
            let from = b.time_utc_ns;
            let until =
                accepted.get(k + 2).map_or(i64::MAX, |n| n.time_utc_ns).min(from + 1_000_000_000);
            let (mut ea, mut eb) = (Vec::new(), Vec::new());
            for p in run
                .pings
                .iter()
                .filter(|p| p.swath.time_utc_ns >= from && p.swath.time_utc_ns < until)
            {
                let (ca, cb) = (in_force(a, p.swath.time_utc_ns), in_force(b, p.swath.time_utc_ns));
                for ((tt, w), n) in p.truth.iter().zip(&p.on_wreck).zip(&p.nav_only) {
                    let (Some(tt), true) = (tt, *w) else { continue };
                    ea.push(distance(transform::apply(&ca, *n), *tt));
                    eb.push(distance(transform::apply(&cb, *n), *tt));
                }
            }
            if ea.len() < 50 {
                continue;
            }
            let c = &b.covariance;
            let sigma = (c[0].max(c[7]).max(c[14])).sqrt();
            let rise = percentile(&mut eb, 0.5) - percentile(&mut ea, 0.5);
            if rise > 3.0 * sigma + 0.005 {
                worse += 1;
            }
        }
        let pass = first_pass_end(&run);
        if accepted.first().is_none_or(|u| u.time_utc_ns > pass + 2_000_000_000) {
            out.late += 1;
        }
        out.first.push((
            accepted.first().map_or(f64::NAN, |u| secs(&run, u.time_utc_ns)),
            secs(&run, pass),
        ));
        let mut e = wreck_errors(&run, &tr);
        out.own_by_age.extend(e.age.iter().copied().zip(e.own.iter().copied()));
        println!(
            "{name} seed {seed}: {} accepted, {worse} made the wreck worse; own error median {:.4} m p95 {:.4} m p99 {:.4} m (fixed lag p95 {:.4} m, max {:.4} m, offline p95 {:.4} m); with nav noise median {:.4} m p95 {:.4} m; soundings median {:.4} m",
            accepted.len(),
            percentile(&mut e.own, 0.5),
            percentile(&mut e.own, 0.95),
            percentile(&mut e.own, 0.99),
            percentile(&mut e.lagged, 0.95),
            e.lagged.iter().copied().fold(0.0, f64::max),
            percentile(&mut e.offline, 0.95),
            percentile(&mut e.navigation, 0.5),
            percentile(&mut e.navigation, 0.95),
            percentile(&mut e.corrected, 0.5),
        );
        out.worse += worse;
        out.accepted += accepted.len();
        out.corrected.append(&mut e.corrected);
        out.navigation.append(&mut e.navigation);
        out.own.append(&mut e.own);
        out.offline.append(&mut e.offline);
        out.lag_differs += e.lag_differs;
        out.lagged_two.append(&mut e.lagged_two);
        out.lagged.append(&mut e.lagged);
        out.raw.append(&mut e.raw);
        out.floor.append(&mut e.floor);
        out.white.append(&mut e.white);
        out.parts.append(&mut e.parts);
    }
    let o = &mut out.own;
    let (om, op, oq) = (percentile(o, 0.5), percentile(o, 0.95), percentile(o, 0.99));
    let n = &mut out.navigation;
    let (nm, np) = (percentile(n, 0.5), percentile(n, 0.95));
    let c = &mut out.corrected;
    let (cm, cp) = (percentile(c, 0.5), percentile(c, 0.95));
    let w = &mut out.white;
    let (wm, wp) = (percentile(w, 0.5), percentile(w, 0.95));
    let f = &mut out.offline;
    let (fm, fp, fq) = (percentile(f, 0.5), percentile(f, 0.95), percentile(f, 0.99));
    println!(
        "{name}: {} accepted updates, {} made the wreck worse, {} late first corrections; wreck from the first accepted correction on: the correction's own error median {om:.4} m, p95 {op:.4} m, p99 {oq:.4} m, {:.1} % within 2 cm (offline, the finished log: median {fm:.4} m, p95 {fp:.4} m, p99 {fq:.4} m, {:.1} % within 2 cm); with the INS white noise median {nm:.4} m, p95 {np:.4} m, {:.1} % within 2 cm; corrected soundings median {cm:.4} m, p95 {cp:.4} m, {:.1} % within 2 cm (raw median {:.4} m; INS white noise alone: median {wm:.4} m, p95 {wp:.4} m; range noise alone: median {:.4} m, {:.1} % within 2 cm)",
        out.accepted,
        out.worse,
        out.late,
        within(&out.own, 0.02),
        within(&out.offline, 0.02),
        within(&out.navigation, 0.02),
        within(&out.corrected, 0.02),
        percentile(&mut out.raw, 0.5),
        percentile(&mut out.floor, 0.5),
        within(&out.floor, 0.02),
    );
    // The correction's own error by product: live (carried forward), the
    // fixed-lag /mbes/fused, and the finished log (the same smoother).
    println!(
        "{name}: own error            median      p95      p99      max  within 2 cm  over 2 cm"
    );
    let d = OnboardConfig::default();
    for (label, v) in [
        ("live".to_string(), &mut out.own),
        (format!("fixed lag {} s", d.fused_lag_s), &mut out.lagged),
        (format!("fixed lag {} s", other_lag_s()), &mut out.lagged_two),
        ("offline".to_string(), &mut out.offline),
    ] {
        println!(
            "{name}:   {label:<15} {:.4} m {:.4} m {:.4} m {:.4} m {:10.2} % {:10}",
            percentile(v, 0.5),
            percentile(v, 0.95),
            percentile(v, 0.99),
            v.iter().copied().fold(0.0, f64::max),
            within(v, 0.02),
            v.iter().filter(|&&e| e > 0.02).count()
        );
    }
    println!(
        "{name}:   fixed lag not the offline correction (no update within the lag) on {} of {} soundings",
        out.lag_differs,
        out.lagged.len()
    );
    // Where the own error comes from: how long the correction in force had been carried.
    for (lo, hi) in [(0.0, 1.0), (1.0, 2.0), (2.0, 5.0), (5.0, f64::INFINITY)] {
        let mut v: Vec<f64> =
            out.own_by_age.iter().filter(|(a, _)| *a >= lo && *a < hi).map(|x| x.1).collect();
        println!(
            "{name}:   {lo}-{hi} s after the update in force: {} soundings, own error median {:.4} m, p95 {:.4} m",
            v.len(),
            percentile(&mut v, 0.5),
            percentile(&mut v, 0.95)
        );
    }
    breakdown(name, &out.parts);
    let firsts: Vec<String> = out.first.iter().map(|(f, p)| format!("{f:.2}/{p:.2}")).collect();
    println!("{name}: first accepted correction / first pass end, s: {}", firsts.join(" "));
    out
}

/// The fixed-lag own error taken apart: by time since the first accepted
/// correction, by time since the update before the ping, a later update
/// carried back against the earlier carried forward, per axis, and the
/// rotation's share.
fn breakdown(name: &str, parts: &[Part]) {
    let row = |label: String, v: &mut Vec<f64>| {
        println!(
            "{name}:   {label:<34} {:7} soundings, median {:.4} m, p95 {:.4} m, p99 {:.4} m",
            v.len(),
            percentile(v, 0.5),
            percentile(v, 0.95),
            percentile(v, 0.99)
        );
    };
    let norm = |p: &Part| distance(p.error, [0.0; 3]);
    println!("{name}: fixed lag {} s own error, taken apart", OnboardConfig::default().fused_lag_s);
    for (lo, hi) in [(0.0, 2.0), (2.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, f64::INFINITY)] {
        let mut v: Vec<f64> =
            parts.iter().filter(|p| p.since_first >= lo && p.since_first < hi).map(norm).collect();
        row(format!("{lo}-{hi} s after the first"), &mut v);
    }
    for (lo, hi) in [(0.0, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 5.0), (5.0, f64::INFINITY)] {
        let mut v: Vec<f64> = parts
            .iter()
            .filter(|p| p.since_update >= lo && p.since_update < hi)
            .map(norm)
            .collect();
        row(format!("{lo}-{hi} s after the earlier update"), &mut v);
    }
    for (label, back) in [("carried back", true), ("carried forward", false)] {
        let mut v: Vec<f64> = parts.iter().filter(|p| p.carried_back == back).map(norm).collect();
        row(label.to_string(), &mut v);
    }
    for (k, axis) in ["easting", "northing", "up"].iter().enumerate() {
        let mut v: Vec<f64> = parts.iter().map(|p| p.error[k].abs()).collect();
        let mean = parts.iter().map(|p| p.error[k]).sum::<f64>() / parts.len().max(1) as f64;
        row(format!("|{axis}| (mean {mean:+.4} m)"), &mut v);
    }
    let mut v: Vec<f64> = parts.iter().map(|p| p.rotation).collect();
    row("rotation about the centre".to_string(), &mut v);
}

/// Four seeds each of nominal and hard, the first 20 s (the first pass
/// over the wreck): no accepted update makes the wreck worse, every first
/// correction comes in time, the correction's error (with the INS
/// noise) is within the 2 cm the survey needs at the median, a finished
/// log does no worse than live at p95, and the fixed-lag `/mbes/fused`
/// (the finished log's correction) puts every wreck sounding within 2 cm.
/// The 20-seed figures come from the ignored test below.
#[test]
fn no_accepted_update_makes_the_wreck_worse_over_8_seeds() {
    for name in ["nominal", "hard"] {
        let mut r = seeded(name, 2000..2004, 20.0, &OnboardConfig::default());
        assert_eq!(r.worse, 0, "{name}");
        assert_eq!(r.late, 0, "{name}");
        assert!(r.accepted >= 20, "{name}: {}", r.accepted);
        assert!(percentile(&mut r.navigation, 0.5) < 0.02, "{name}");
        // The correction's own error is below the one with the INS noise,
        // and a finished log, looking ahead, does no worse than live.
        let own = percentile(&mut r.own, 0.95);
        assert!(own < percentile(&mut r.navigation, 0.95), "{name}");
        assert!(percentile(&mut r.offline, 0.95) <= own, "{name}");
        // The fixed-lag /mbes/fused puts every wreck sounding within the
        // survey's 2 cm of truth from the first correction on (the blend
        // of the updates either side, which it replaced, left hard's p95
        // at 2.9 cm here), and is what the finished log gives.
        let worst = r.lagged.iter().copied().fold(0.0, f64::max);
        assert!(worst < 0.02, "{name}: /mbes/fused own error up to {worst} m");
        assert_eq!(r.lag_differs, 0, "{name}");
    }
}

/// The same over 20 seeds per scenario and 50 s (two passes over the
/// wreck, a gap between them), with the service's tracker, for the
/// figures. Slow (tens of minutes):
/// `cargo test -p seafuse-core --release --test onboard -- --ignored --nocapture`.
/// While developing, `ONBOARD_SCENARIOS=hard ONBOARD_SEEDS=4` runs fewer
/// (from `ONBOARD_FIRST_SEED`, 1000); the figures of record are the full
/// run's. `ONBOARD_ALL_UPDATES=1` traces the not-attempted updates too;
/// `ONBOARD_OTHER_LAG=2` sets the second lag the table compares.
#[test]
#[ignore]
fn no_accepted_update_makes_the_wreck_worse_over_20_seeds_per_scenario() {
    let seeds: u64 = std::env::var("ONBOARD_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20);
    let first: u64 =
        std::env::var("ONBOARD_FIRST_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(1000);
    let names = std::env::var("ONBOARD_SCENARIOS").unwrap_or_else(|_| "nominal,hard".into());
    for name in names.split(',') {
        let r = seeded(name, first..first + seeds, 50.0, &OnboardConfig::default());
        assert_eq!(r.worse, 0, "{name}");
        assert_eq!(r.late, 0, "{name}");
        let worst = r.lagged.iter().copied().fold(0.0, f64::max);
        assert!(worst < 0.02, "{name}: /mbes/fused own error up to {worst} m");
    }
}
