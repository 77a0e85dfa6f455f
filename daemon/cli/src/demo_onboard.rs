//! `seafuse demo` (unless `--no-onboard`): the on-board drift tracker in the replay,
//! scored against the simulator's truth from what the log holds
//! (`/mbes/swath` and `/registration/correction`, by the causal rule: a
//! sounding takes the latest accepted correction at or before its ping,
//! carried forward to the ping at the update's `drift_mps`, as `/mbes/fused`
//! does with `fused_lag_s = 0`), and as the finished log gives them to `seafuse
//! export` (the latest update within the lag carried back to the ping,
//! `CorrectionTrack::smoothed_at`),
//! and as `/mbes/fused` itself applied them (the fixed-lag product: the
//! correction each fused swath carries).
//!
//! Beside the soundings' error, the correction's own error: the truth moved
//! by the simulated INS drift alone, corrected, to the truth
//! (`|C(t)·(truth + drift(t)) − truth|`). The rest of a sounding's error
//! (range noise, the INS's white noise, timing) no rigid correction can
//! remove: `floor` is the raw sounding against the drifted truth.

use anyhow::Context;
use seafuse_config::Config;
use seafuse_core::sounding::Swath;
use seafuse_log::{Decoded, FUSED_TOPIC, LogReader, REGISTRATION_TIMING_TOPIC, REGISTRATION_TOPIC};
use seafuse_sim::score::{distance, fraction_within, percentile};
use seafuse_sim::truth::Outlier;
use seafuse_sim::{PingTruth, Simulation};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone, Serialize)]
pub struct OnboardSummary {
    pub updates: u64,
    pub accepted: u64,
    pub rejected: u64,
    pub fused_swaths: u64,
    /// Data time of the first accepted correction, seconds from the start.
    pub first_accepted_s: Option<f64>,
    /// Data time when the first pass over the wreck ends, seconds.
    pub first_pass_end_s: Option<f64>,
    /// Wreck soundings after the first acceptance, corrected, against truth.
    pub wreck_error_median_m: f64,
    pub wreck_error_p95_m: f64,
    pub wreck_within_2cm: f64,
    /// The same soundings uncorrected (navigation drift).
    pub wreck_raw_median_m: f64,
    /// The correction's own error at the wreck (live rule), from the first acceptance.
    pub wreck_own_error_median_m: f64,
    pub wreck_own_error_p95_m: f64,
    pub wreck_own_within_2cm: f64,
    /// What no rigid correction removes: raw sounding to truth + drift.
    pub wreck_floor_median_m: f64,
    pub wreck_floor_p95_m: f64,
    /// Offline (the finished log, looking ahead): soundings
    /// corrected against truth, and the correction's own error.
    pub offline_wreck_error_median_m: f64,
    pub offline_wreck_error_p95_m: f64,
    pub offline_wreck_within_2cm: f64,
    pub offline_own_error_median_m: f64,
    pub offline_own_error_p95_m: f64,
    pub offline_own_within_2cm: f64,
    /// `/mbes/fused` as logged (fixed lag, `registration.onboard.fused_lag_s`,
    /// `fused_return_wait_s` after a gap):
    /// the wreck soundings of the fused swaths under the correction each
    /// carries, and the correction's own error.
    pub fused_wreck_error_median_m: f64,
    pub fused_own_error_median_m: f64,
    pub fused_own_error_p95_m: f64,
    pub fused_own_within_2cm: f64,
    /// Host compute time per attempted update (`/registration/timing`), seconds.
    pub update_seconds_median: f64,
    pub update_seconds_max: f64,
}

/// Points the replay's configuration at the simulated model and its placement.
pub fn configure(sim: &Simulation, out: &Path, config: &mut Config) -> anyhow::Result<()> {
    let pg = seafuse_sim::photogrammetry::generate(&sim.scenario, &sim.world, &sim.grid);
    let path = out.join("model.ply");
    pg.write_ply(&path).with_context(|| format!("cannot write {}", path.display()))?;
    let m = pg.local_to_utm_rows();
    config.registration.model = Some(path);
    config.registration.placement = Some(seafuse_config::ModelPlacement::from_matrix(m));
    // One update a second keeps the demo's replay short on a small machine.
    config.registration.onboard.rate_hz = 1.0;
    Ok(())
}

pub fn score(
    sim: &Simulation,
    processed: &[std::path::PathBuf],
    swaths: &[Swath],
    truth: &BTreeMap<u32, PingTruth>,
) -> anyhow::Result<OnboardSummary> {
    let (mut updates, mut accepted, mut fused_swaths) = (0u64, Vec::new(), 0u64);
    let mut logged = Vec::new();
    // The correction `/mbes/fused` applied, by ping.
    let mut fused: BTreeMap<u32, [[f64; 4]; 4]> = BTreeMap::new();
    let mut seconds = Vec::new();
    let mut messages = Vec::new();
    for f in processed {
        messages.push(LogReader::open(f)?.with_topics([
            REGISTRATION_TOPIC,
            FUSED_TOPIC,
            REGISTRATION_TIMING_TOPIC,
        ]));
    }
    for m in messages.into_iter().flatten() {
        let m = m?;
        let timing = m.topic() == REGISTRATION_TIMING_TOPIC;
        let is_fused = m.topic() == FUSED_TOPIC;
        let Decoded::Json(v) = m.decode()? else { continue };
        if is_fused {
            fused_swaths += 1;
            let h = &v["seafuse_fused"];
            let c: Option<[f64; 16]> = h["correction"]
                .as_array()
                .and_then(|c| c.iter().map(serde_json::Value::as_f64).collect::<Option<Vec<_>>>())
                .and_then(|c| c.try_into().ok());
            let ping = h["ping"].as_u64().and_then(|p| u32::try_from(p).ok());
            let (Some(c), Some(ping)) = (c, ping) else {
                anyhow::bail!(
                    "{FUSED_TOPIC}: seafuse_fused.ping or .correction (16 numbers) missing"
                );
            };
            fused.insert(ping, seafuse_core::transform::from_flat(&c));
            continue;
        }
        if timing {
            seconds.extend(v["seconds"].as_f64());
            continue;
        }
        if v["kind"].as_str() == Some("none") {
            continue;
        }
        updates += 1;
        let c = seafuse_core::onboard::Update::from_json(&v)
            .map_err(|e| anyhow::anyhow!("{REGISTRATION_TOPIC}: {e}"))?;
        if c.accepted {
            accepted.push(c.clone());
        }
        // All of them: the rejected and not-attempted ones mark a loss.
        logged.push(c);
    }
    accepted.sort_by_key(|c| c.time_utc_ns);
    let since = |ns: i64| (ns - sim.start_utc_ns) as f64 * 1e-9;
    // Live (causal): the latest accepted update carried forward to the ping
    // at its drift rate; offline: the latest update within the lag after it,
    // carried back.
    let track = seafuse_core::onboard::timeline::CorrectionTrack::new(&logged);
    let (mut errors, mut raw) = (Vec::new(), Vec::new());
    let (mut own, mut floor) = (Vec::new(), Vec::new());
    let (mut offline, mut offline_own) = (Vec::new(), Vec::new());
    let (mut fused_errors, mut fused_own) = (Vec::new(), Vec::new());
    let mut pass: Option<(i64, i64)> = None;
    let mut pass_done = false;
    for s in swaths {
        let Some(t) = truth.get(&s.ping) else { continue };
        let on_wreck = |beam: u16| {
            t.beam(beam).filter(|b| {
                b.outlier == Outlier::None
                    && matches!(b.surface, Some(seafuse_sim::world::Surface::Wreck(_)))
            })
        };
        let hits = s.accepted().filter(|x| on_wreck(x.beam).is_some()).count();
        if !pass_done {
            if hits >= 10 {
                let p = pass.get_or_insert((s.time_utc_ns, s.time_utc_ns));
                p.1 = s.time_utc_ns;
            } else if pass.is_some_and(|p| s.time_utc_ns - p.1 > 1_000_000_000) {
                pass_done = true;
            }
        }
        let Some(c) = &track.at(s.time_utc_ns) else { continue };
        let o = track.smoothed_at(s.time_utc_ns).unwrap_or(*c);
        let f = fused.get(&s.ping);
        let [de, dn] = sim.drift_utm(t.utc_ns);
        let apply = seafuse_core::registration::transform_point;
        for x in s.accepted() {
            let Some(b) = on_wreck(x.beam) else { continue };
            let r = [x.easting, x.northing, -x.depth];
            let want = [b.point_utm[0], b.point_utm[1], -b.point_utm[2]];
            let drifted = [want[0] + de, want[1] + dn, want[2]];
            errors.push(distance(apply(c, r), want));
            raw.push(distance(r, want));
            own.push(distance(apply(c, drifted), want));
            floor.push(distance(r, drifted));
            offline.push(distance(apply(&o, r), want));
            offline_own.push(distance(apply(&o, drifted), want));
            if let Some(f) = f {
                fused_errors.push(distance(apply(f, r), want));
                fused_own.push(distance(apply(f, drifted), want));
            }
        }
    }
    let within = |v: &[f64]| fraction_within(v, 0.02);
    Ok(OnboardSummary {
        updates,
        accepted: accepted.len() as u64,
        rejected: updates - accepted.len() as u64,
        fused_swaths,
        first_accepted_s: accepted.first().map(|a| since(a.time_utc_ns)),
        first_pass_end_s: pass.map(|p| since(p.1)),
        wreck_error_median_m: percentile(&mut errors, 0.5),
        wreck_error_p95_m: percentile(&mut errors, 0.95),
        wreck_within_2cm: within(&errors),
        wreck_raw_median_m: percentile(&mut raw, 0.5),
        wreck_own_error_median_m: percentile(&mut own, 0.5),
        wreck_own_error_p95_m: percentile(&mut own, 0.95),
        wreck_own_within_2cm: within(&own),
        wreck_floor_median_m: percentile(&mut floor, 0.5),
        wreck_floor_p95_m: percentile(&mut floor, 0.95),
        offline_wreck_error_median_m: percentile(&mut offline, 0.5),
        offline_wreck_error_p95_m: percentile(&mut offline, 0.95),
        offline_wreck_within_2cm: within(&offline),
        offline_own_error_median_m: percentile(&mut offline_own, 0.5),
        offline_own_error_p95_m: percentile(&mut offline_own, 0.95),
        offline_own_within_2cm: within(&offline_own),
        fused_wreck_error_median_m: percentile(&mut fused_errors, 0.5),
        fused_own_error_median_m: percentile(&mut fused_own, 0.5),
        fused_own_error_p95_m: percentile(&mut fused_own, 0.95),
        fused_own_within_2cm: within(&fused_own),
        update_seconds_median: percentile(&mut seconds, 0.5),
        update_seconds_max: seconds.iter().copied().fold(f64::NAN, f64::max),
    })
}

pub fn print(o: &OnboardSummary) {
    let s = |x: Option<f64>| x.map_or("never".to_string(), |v| format!("{v:.2} s"));
    println!(
        "  on-board tracking  {} updates, {} accepted, {} rejected; first accepted {} (first pass over the wreck ends {}); wreck soundings corrected: median {:.4} m, p95 {:.4} m, {:.1} % within 2 cm (uncorrected median {:.3} m); {} fused swaths; update compute median {:.3} s, max {:.3} s",
        o.updates,
        o.accepted,
        o.rejected,
        s(o.first_accepted_s),
        s(o.first_pass_end_s),
        o.wreck_error_median_m,
        o.wreck_error_p95_m,
        100.0 * o.wreck_within_2cm,
        o.wreck_raw_median_m,
        o.fused_swaths,
        o.update_seconds_median,
        o.update_seconds_max
    );
    println!(
        "  on-board accuracy  the correction's own error at the wreck: median {:.4} m, p95 {:.4} m, {:.1} % within 2 cm (what no rigid correction removes: median {:.4} m, p95 {:.4} m); finished log (the latest update within the lag, carried back): soundings median {:.4} m, p95 {:.4} m, {:.1} % within 2 cm; own error median {:.4} m, p95 {:.4} m, {:.1} % within 2 cm; /mbes/fused (fixed lag): soundings median {:.4} m; own error median {:.4} m, p95 {:.4} m, {:.1} % within 2 cm",
        o.wreck_own_error_median_m,
        o.wreck_own_error_p95_m,
        100.0 * o.wreck_own_within_2cm,
        o.wreck_floor_median_m,
        o.wreck_floor_p95_m,
        o.offline_wreck_error_median_m,
        o.offline_wreck_error_p95_m,
        100.0 * o.offline_wreck_within_2cm,
        o.offline_own_error_median_m,
        o.offline_own_error_p95_m,
        100.0 * o.offline_own_within_2cm,
        o.fused_wreck_error_median_m,
        o.fused_own_error_median_m,
        o.fused_own_error_p95_m,
        100.0 * o.fused_own_within_2cm,
    );
}
