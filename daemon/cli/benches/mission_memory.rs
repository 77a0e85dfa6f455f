//! Memory over a long mission with the on-board registration running: the
//! real pipeline (`Processor`: decoding, clock, georeferencing, filters),
//! the real registration worker (tracker + fusion, on its own thread) and
//! the real log writer (every raw chunk, swath, correction and fused swath
//! encoded, into storage that discards the bytes, so no 5 GB file is
//! written) on simulated data generated on the fly, as fast as the machine
//! goes. Every `--sample-min` simulated minutes it prints the process's
//! resident memory (`/proc/self/status` VmRSS) beside the tracker's map
//! size and heap bytes: a flat series is the evidence that nothing grows
//! with mission length.
//!
//! `cargo bench -p seafuse-cli --bench mission_memory` runs 120 simulated
//! minutes of the nominal survey flown as repeated crosshatch passes over
//! the wreck (lines 0.5 m apart, the closest the simulator flies, so lines cross the wreck for about the first and last half hour of each direction), thinned to
//! `--ping-hz 5` (of the MB2250's 30; all 512 beams) and `--rate-hz 0.5`
//! registration updates per second of data (of 2), so it finishes in
//! minutes on two shared cores. `-- --minutes M --ping-hz H --rate-hz R
//! --sample-min N` change them; `-- --updates` also prints every attempted
//! update (state, kind, accepted, fitness, RMSE, jump, own error, reason)
//! to stderr. Each row also scores the accepted updates against the
//! simulator's truth: the correction's own error at the model centre (the
//! wreck), `|C(t)·(truth + drift(t)) − truth|`, so a re-acquisition can be
//! told from an accepted wrong answer (`wrong` counts those over 2 cm).
//! The worker waits for every swath (replay
//! policy), so it sees all of them: the worst case for its memory.

use seafuse_core::pipeline::{Input, Output, Processor};
use seafuse_drivers::rx::RxTime;
use seafuse_log::{LogSettings, LogWriter, NewFile, Storage};
use seafuse_service::worker::{Worker, WorkerOutput, WorkerStatus};
use seafuse_sim::wire::Wire;
use seafuse_sim::{Sample, Scenario, Simulation};
use std::io::{self, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

const NOMINAL: &str = include_str!("../../../sim/scenarios/nominal.toml");

/// Log files that count their bytes and keep none.
struct Discard(Arc<AtomicU64>);

struct Counting(Arc<AtomicU64>);

impl Write for Counting {
    fn write(&mut self, b: &[u8]) -> io::Result<usize> {
        self.0.fetch_add(b.len() as u64, Ordering::Relaxed);
        Ok(b.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Storage for Discard {
    fn create(&mut self, name: &str) -> io::Result<NewFile> {
        Ok(NewFile {
            path: name.into(),
            writer: Box::new(Counting(self.0.clone())),
            sync: Box::new(|_| Ok(())),
        })
    }
    fn free_bytes(&self) -> Option<u64> {
        Some(u64::MAX / 2)
    }
}

fn rss_kib() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:")?.trim().strip_suffix("kB")?.trim().parse().ok())
        .unwrap_or(0)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1));
    let minutes: f64 = arg("--minutes").and_then(|v| v.parse().ok()).unwrap_or(120.0);
    let ping_hz: f64 = arg("--ping-hz").and_then(|v| v.parse().ok()).unwrap_or(5.0);
    let rate_hz: f64 = arg("--rate-hz").and_then(|v| v.parse().ok()).unwrap_or(0.5);
    let sample_min: f64 = arg("--sample-min").and_then(|v| v.parse().ok()).unwrap_or(10.0);
    let print_updates = args.iter().any(|a| a == "--updates");

    let mission = |lines: u32| {
        let text = NOMINAL
            .replace("ping_period_s = 0.05", &format!("ping_period_s = {}", 1.0 / ping_hz))
            .replace("line_spacing_m = 4.0", "line_spacing_m = 0.5")
            .replace("lines_per_direction = 4", &format!("lines_per_direction = {lines}"));
        Simulation::new(Scenario::from_toml(&text, "mission_memory.toml").unwrap()).unwrap()
    };
    // Lines each way until the mission lasts long enough (a line with its
    // run-in, run-out and turn takes about half a minute).
    let mut lines = ((minutes * 60.0 / 40.0 / 2.0).ceil() as u32).max(1);
    let mut sim = mission(lines);
    while sim.duration() < minutes * 60.0 {
        lines += ((minutes * 60.0 - sim.duration()) / 30.0 / 2.0).ceil().max(1.0) as u32;
        sim = mission(lines);
    }
    let dir = tempfile::tempdir().unwrap();
    let mut config = seafuse_cli::demo::config_for(&sim);
    seafuse_cli::demo_onboard::configure(&sim, dir.path(), &mut config).unwrap();
    config.registration.onboard.rate_hz = rate_hz;
    let end_ns = sim.start_utc_ns + (minutes * 60e9) as i64;
    println!(
        "mission_memory: {minutes} simulated min ({:.0} min of mission available), {ping_hz} pings/s x {} beams, registration every {:.1} s of data",
        sim.duration() / 60.0,
        sim.scenario.sonar.beams,
        1.0 / rate_hz
    );

    let written = Arc::new(AtomicU64::new(0));
    let settings = LogSettings::from_config(&config.log, &config.vehicle.name);
    let mut log = LogWriter::with_storage(settings, Box::new(Discard(written.clone())));
    let mut processor = Processor::new(&config, Vec::new()).unwrap();
    // The service reads the model on a thread of its own and hands it over.
    let (model_tx, model) = std::sync::mpsc::sync_channel(1);
    let path = config.registration.model.clone().expect("registration configured");
    let cloud = seafuse_core::cloud::read_cloud(&path).map(Arc::new).map_err(|e| e.to_string());
    model_tx.send(cloud).unwrap();
    let worker = Worker::spawn(&config.registration, model, true).expect("registration configured");
    let mut wire = Wire::new();
    let mut outputs = Vec::new();
    let mut n = Counts { print_updates, start_ns: sim.start_utc_ns, ..Default::default() };
    let drift = |t: i64| sim.drift_utm(t);
    let started = Instant::now();
    let mut next_sample_ns = sim.start_utc_ns;
    println!(
        "  sim min | wall s | RSS MiB | map soundings | map voxels | map heap MiB | pings | swaths | updates (accepted) | fused swaths | log MB written | tracker state | own error cm: median max (wrong > 2 cm) of the updates accepted since the last row"
    );
    let row = |t_ns: i64, s: &WorkerStatus, n: &mut Counts| {
        let own = std::mem::take(&mut n.own_since_row);
        let wrong = own.iter().filter(|&&e| e > 0.02).count();
        let mut sorted = own.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted.get(sorted.len() / 2).map_or(f64::NAN, |e| e * 100.0);
        let max = sorted.last().map_or(f64::NAN, |e| e * 100.0);
        println!(
            "  {:>7.0} | {:>6.0} | {:>7.1} | {:>13} | {:>10} | {:>12.2} | {:>6} | {:>6} | {:>7} ({:>7}) | {:>12} | {:>14.0} | {:<9} | {median:.2} {max:.2} ({wrong} of {})",
            (t_ns - sim.start_utc_ns) as f64 / 60e9,
            started.elapsed().as_secs_f64(),
            rss_kib() as f64 / 1024.0,
            s.map_soundings,
            s.map_voxels,
            s.map_bytes as f64 / (1024.0 * 1024.0),
            n.pings,
            n.swaths,
            n.updates,
            n.accepted,
            n.fused,
            written.load(Ordering::Relaxed) as f64 / 1e6,
            s.state,
            own.len()
        );
    };
    let mut last_ns = sim.start_utc_ns;
    for sample in sim.samples() {
        let (name, rx, bytes) = match &sample {
            Sample::Pps(e) => {
                let edge = seafuse_sim::wire::pps_edge(e);
                let name = seafuse_sim::record::sensor_name(seafuse_sim::SensorId::Pps);
                (name, edge.received, edge.to_record().to_vec())
            }
            _ => {
                let Some(c) = wire.encode(&sample) else { continue };
                let rx = RxTime { mono_ns: c.host_mono_ns, utc_ns: c.host_ns };
                (seafuse_sim::record::sensor_name(c.sensor), rx, c.bytes)
            }
        };
        if rx.utc_ns > end_ns {
            break;
        }
        last_ns = rx.utc_ns;
        n.pings += u64::from(matches!(&sample, Sample::Sonar(..)));
        log.write_raw_rx(name, rx.utc_ns, Some(rx.mono_ns), &bytes).unwrap();
        let i = match processor.input_index(name) {
            Some(i) => i,
            None => processor.add_input(Input::sniff(name, &bytes)),
        };
        processor.push(i, rx, &bytes, &mut outputs);
        for o in outputs.drain(..) {
            if let Output::Swath(s) = o {
                n.swaths += 1;
                n.vehicle = [s.pose.easting, s.pose.northing];
                let s = Arc::new(s);
                worker.offer(&s);
                log.write_swath(&s).unwrap();
            }
        }
        worker.drain(|o| n.log(o, &mut log, &drift));
        log.tick();
        if rx.utc_ns >= next_sample_ns {
            row(rx.utc_ns, &worker.status(), &mut n);
            next_sample_ns += (sample_min * 60e9) as i64;
        }
    }
    let status = worker.status();
    worker.finish(|o| n.log(o, &mut log, &drift));
    row(last_ns, &status, &mut n);
    let wrong = n.own_all.iter().filter(|&&e| e > 0.02).count();
    n.own_all.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        let k = ((n.own_all.len() as f64 - 1.0) * q).round().max(0.0) as usize;
        n.own_all.get(k).map_or(f64::NAN, |e| e * 100.0)
    };
    println!(
        "accepted {} of {} updates; own error at the wreck, cm: median {:.2}, p95 {:.2}, max {:.2}; {wrong} accepted over 2 cm",
        n.accepted,
        n.updates,
        pct(0.5),
        pct(0.95),
        pct(1.0)
    );
    log.finish().unwrap();
}

#[derive(Default)]
struct Counts {
    /// `--updates`: one stderr line per attempted update (why the tracker
    /// accepted or refused it), to trace a loss over the long mission.
    print_updates: bool,
    start_ns: i64,
    pings: u64,
    swaths: u64,
    updates: u64,
    accepted: u64,
    fused: u64,
    /// Own error (metres) of each accepted update since the last row, and of all.
    own_since_row: Vec<f64>,
    own_all: Vec<f64>,
    /// Navigated position of the latest swath (easting, northing).
    vehicle: [f64; 2],
}

impl Counts {
    fn log(&mut self, o: WorkerOutput, log: &mut LogWriter, drift: &dyn Fn(i64) -> [f64; 2]) {
        match o {
            WorkerOutput::Update(u) => {
                self.updates += 1;
                self.accepted += u64::from(u.accepted);
                // The candidate's own error too, accepted or not.
                let own = own_error(&u, drift);
                // What the correction does at the wreck, beside what it should undo.
                let shift = {
                    let w = u.centre_utm;
                    let p = seafuse_core::transform::apply(&u.transform, w);
                    [p[0] - w[0], p[1] - w[1]]
                };
                let d = drift(u.time_utc_ns);
                if u.accepted {
                    self.own_since_row.push(own);
                    self.own_all.push(own);
                }
                if self.print_updates && u.kind != seafuse_core::onboard::UpdateKind::None {
                    eprintln!(
                        "update {:.1} min {} {} accepted={} fitness={:.3} inlier_rmse={:.4} m correspondences={} overlap={} jump_sigma={:?} own_error={:.3} m shift=[{:.3} {:.3}] drift=[{:.3} {:.3}] vehicle_from_centre=[{:.1} {:.1}] degenerate={:?} {}",
                        (u.time_utc_ns - self.start_ns) as f64 / 60e9,
                        u.state.name(),
                        u.kind,
                        u.accepted,
                        u.fitness,
                        u.inlier_rmse,
                        u.correspondences,
                        u.overlap,
                        u.jump_sigma,
                        own,
                        shift[0],
                        shift[1],
                        d[0],
                        d[1],
                        self.vehicle[0] - u.centre_utm[0],
                        self.vehicle[1] - u.centre_utm[1],
                        u.degenerate,
                        u.reason.as_deref().unwrap_or("")
                    );
                }
                log.write_registration_update(&u).unwrap();
            }
            WorkerOutput::Fused(f) => {
                self.fused += 1;
                log.write_fused(&f).unwrap();
            }
        }
    }
}

/// The correction's own error at the model centre (a point of the wreck,
/// placed where it truly is): the truth moved by the INS drift alone at the
/// update's time, corrected, against the truth. For a rejected update it
/// scores the candidate.
fn own_error(u: &seafuse_core::onboard::Update, drift: &dyn Fn(i64) -> [f64; 2]) -> f64 {
    let c = u.transform;
    let w = u.centre_utm;
    let [de, dn] = drift(u.time_utc_ns);
    let p = seafuse_core::transform::apply(&c, [w[0] + de, w[1] + dn, w[2]]);
    ((p[0] - w[0]).powi(2) + (p[1] - w[1]).powi(2) + (p[2] - w[2]).powi(2)).sqrt()
}
