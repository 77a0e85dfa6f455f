//! The products the service keeps while the survey runs: the coverage grid
//! over the model's footprint ([`crate::coverage`]), the change since the
//! photogrammetry survey ([`crate::change`]) and the periodic modem status
//! summary ([`crate::modem`]), logged on [`MODEM_TOPIC`]. The core task
//! calls [`Onsite::on_swath`] with every filtered swath and
//! [`Onsite::on_fused`] with every swath the on-board registration has
//! corrected and fused; everything here is bookkeeping on data time.
//!
//! Change needs corrected soundings, so it starts with the first accepted
//! correction: until then the modem's mean-distance and changed-cell fields
//! stay unknown. The combined uncertainty of a cell uses the sounding's TPU
//! and the model's scatter at the model point fusion matched
//! ([`crate::fusion::Fused::model_sigma`], the same numbers the report uses).

use crate::change::{ChangeGrid, ChangeParams};
use crate::cloud::PointCloud;
use crate::coverage::{CoverageParams, CoverageView, Tracker};
use crate::modem::{self, ModemStatus};
use crate::onboard::FusedSwath;
use crate::sounding::Swath;
use crate::transform::{self, Mat4};
use seafuse_config::Config;

/// Topic of the modem summaries (JSON: the 48 bytes as hex, and the fields).
pub const MODEM_TOPIC: &str = "/health/modem";

/// Coverage and the modem summary, as the core task holds them.
#[derive(Debug)]
pub struct Onsite {
    tracker: Option<Tracker>,
    /// Why there is no tracker (`disabled`, `no_model`, or the error).
    state: String,
    period_ns: i64,
    next_modem_ns: Option<i64>,
    soundings: u64,
    accepted: u64,
    pings: u32,
    registration: Registration,
    /// `registration.placement` inverted; none when the model is in UTM.
    utm_to_model: Option<Mat4>,
    change: Option<LiveChange>,
    /// While the model is read: what the coverage will count at install.
    waiting: Option<Waiting>,
}

/// Soundings kept for coverage while the model is read, at most: over a
/// minute of the MB2250 at 30 pings/s, 24 MB. A model that takes longer
/// leaves the swaths past this out of coverage (counted, and said at
/// install) rather than growing memory without bound.
pub const MAX_WAITING_SOUNDINGS: usize = 1 << 20;

/// What arrived before the model, in order.
#[derive(Debug, Default)]
struct Waiting {
    events: Vec<Event>,
    soundings: usize,
    missed: u64,
}

#[derive(Debug)]
enum Event {
    /// Accepted soundings of a swath (easting, northing, −depth).
    Swath(Vec<[f64; 3]>),
    Correction(Option<Mat4>),
}

/// The coverage tracker over `cloud`'s footprint with `config`'s coverage
/// settings and placement. Pure: the service reads the model once and
/// builds this off the ping path.
pub fn coverage_tracker(config: &Config, cloud: &PointCloud) -> Result<Tracker, String> {
    let c = &config.coverage;
    let xy: Vec<[f64; 2]> = cloud.positions.iter().map(|p| [p[0], p[1]]).collect();
    let params = CoverageParams { cell_m: c.cell_m, min_soundings: c.min_soundings };
    let utm_to_model = config.registration.placement.map(|p| p.world_to_model());
    Tracker::new(&xy, params, utm_to_model, c.map_width).map_err(|e| e.to_string())
}

/// Signed distances per cell of the model frame, from the fused soundings.
#[derive(Debug)]
struct LiveChange {
    grid: ChangeGrid,
}

/// What the modem reports of the on-board registration.
#[derive(Debug, Clone, Copy, Default)]
struct Registration {
    /// Modem code of the latest state (0 none, 1 searching, 2 tracking, 3 lost).
    state: u8,
    /// The correction in force: data time, fitness, inlier RMSE, translation.
    accepted: Option<(i64, f64, f64, [f64; 3])>,
}

impl Onsite {
    /// Coverage waiting for the model when `coverage.enabled` and
    /// `registration.model` are set: the service reads the model once, off
    /// the ping path, and hands the footprint over with [`Onsite::install`].
    /// Until then swaths and corrections are kept (positions only, bounded
    /// by [`MAX_WAITING_SOUNDINGS`]) and counted into the grid at install,
    /// so coverage comes out as if the model had been there from the first ping.
    pub fn new(config: &Config) -> Self {
        let c = &config.coverage;
        let period_ns = (c.modem_period_s * 1e9) as i64;
        let mut me = Onsite {
            tracker: None,
            state: String::new(),
            period_ns: period_ns.max(1),
            next_modem_ns: None,
            soundings: 0,
            accepted: 0,
            pings: 0,
            registration: Registration::default(),
            utm_to_model: None,
            change: None,
            waiting: None,
        };
        // Change needs no footprint: it follows the fused soundings even
        // with coverage off. Default parameters: the report judges change the same way.
        if let Ok(grid) = ChangeGrid::new(ChangeParams::default()) {
            me.change = Some(LiveChange { grid });
        }
        if !c.enabled {
            me.state = "disabled".into();
            return me;
        }
        if config.registration.model.is_none() {
            me.state = "no_model".into();
            return me;
        }
        // Validation has refused a placement that cannot be inverted.
        me.utm_to_model = config.registration.placement.map(|p| p.world_to_model());
        me.state = "loading".into();
        me.waiting = Some(Waiting::default());
        me
    }

    /// [`Onsite::new`] with the model read here, at once (the commands
    /// ashore and tests). Never fails: a missing or unreadable model leaves
    /// coverage off, and says why.
    pub fn from_config(config: &Config) -> Self {
        let mut me = Onsite::new(config);
        if let (Some(_), Some(path)) = (&me.waiting, &config.registration.model) {
            let footprint = crate::cloud::read_cloud(path)
                .map_err(|e| format!("model unreadable: {e}"))
                .and_then(|cloud| coverage_tracker(config, &cloud));
            me.install(footprint);
        }
        me
    }

    /// Whether coverage still waits for [`Onsite::install`].
    pub fn waiting_for_model(&self) -> bool {
        self.waiting.is_some()
    }

    /// The coverage tracker over the model's footprint ([`coverage_tracker`]),
    /// or why there is none. Counts what arrived while the model was read.
    pub fn install(&mut self, tracker: Result<Tracker, String>) {
        let Some(waiting) = self.waiting.take() else { return };
        let mut t = match tracker {
            Ok(t) => t,
            Err(e) => {
                tracing::error!("coverage off: {e}");
                self.state = e;
                return;
            }
        };
        for event in waiting.events {
            match event {
                Event::Swath(positions) => t.add_positions(&positions),
                Event::Correction(c) => t.set_correction(c),
            }
        }
        if waiting.missed > 0 {
            tracing::warn!(
                "coverage: {} swaths before the model was read are not counted",
                waiting.missed
            );
        }
        self.tracker = Some(t);
        self.state = "tracking".into();
    }

    /// The registration's latest accepted correction (raw → model frame),
    /// for the on-board registration to feed.
    pub fn set_correction(&mut self, raw_to_model: Option<Mat4>) {
        if let Some(t) = self.tracker.as_mut() {
            t.set_correction(raw_to_model);
        } else if let Some(w) = self.waiting.as_mut() {
            w.events.push(Event::Correction(raw_to_model));
        }
    }

    /// A registration update (from the on-board worker): `state` is the
    /// modem code (1 searching, 2 tracking, 3 lost); an accepted update
    /// becomes the correction the modem reports, with its quality.
    pub fn on_registration(
        &mut self,
        time_utc_ns: i64,
        state: u8,
        accepted: bool,
        fitness: f64,
        inlier_rmse: f64,
        raw_to_corrected: &Mat4,
    ) {
        self.registration.state = state;
        if accepted {
            let t = [raw_to_corrected[0][3], raw_to_corrected[1][3], raw_to_corrected[2][3]];
            self.registration.accepted = Some((time_utc_ns, fitness, inlier_rmse, t));
            // Later swaths count where the correction puts them.
            let c = transform::to_matrix(raw_to_corrected);
            let raw_to_model = match &self.utm_to_model {
                Some(m) => transform::to_matrix(m) * c,
                None => c,
            };
            self.set_correction(Some(transform::from_matrix(&raw_to_model)));
        }
    }

    /// Adds the accepted soundings of a swath the on-board registration
    /// corrected and fused (its signed distances to the model) to the change grid.
    pub fn on_fused(&mut self, f: &FusedSwath) {
        let Some(c) = self.change.as_mut() else { return };
        // Binned where fusion measured the distance: in the tracker's model
        // frame, which is the configured placement's or, without one, the
        // tracker's anchor at its first acquisition.
        for ((s, m), fu) in f.swath.soundings.iter().zip(&f.in_model).zip(&f.fused) {
            let Some(fu) = fu else { continue };
            if !s.flags.accepted() || !fu.distance.is_finite() {
                continue;
            }
            let sigma = f64::from(fu.model_sigma);
            c.grid.add(m[0], m[1], f64::from(fu.distance), f64::from(s.uncertainty), sigma);
        }
    }

    /// Counts a filtered swath. Returns the modem summary when one is due
    /// (every `coverage.modem_period_s` of data time, the first at the first swath).
    pub fn on_swath(
        &mut self,
        swath: &Swath,
        logging: bool,
        disk_free_bytes: Option<u64>,
    ) -> Option<ModemStatus> {
        self.pings = self.pings.saturating_add(1);
        self.soundings += swath.soundings.len() as u64;
        self.accepted += swath.accepted().count() as u64;
        if let Some(t) = self.tracker.as_mut() {
            t.add_swath(swath);
        } else if let Some(w) = self.waiting.as_mut() {
            let n = swath.accepted().count();
            if w.soundings.saturating_add(n) <= MAX_WAITING_SOUNDINGS {
                w.soundings += n;
                let positions = swath.accepted().map(|s| [s.easting, s.northing, -s.depth]);
                w.events.push(Event::Swath(positions.collect()));
            } else {
                w.missed += 1;
            }
        }
        let due = self.next_modem_ns.is_none_or(|d| swath.time_utc_ns >= d);
        if !due {
            return None;
        }
        self.next_modem_ns = Some(swath.time_utc_ns.saturating_add(self.period_ns));
        let mut m = ModemStatus::unknown(
            u32::try_from(swath.time_utc_ns.div_euclid(1_000_000_000)).unwrap_or(0),
        );
        m.flags = modem::FLAG_SONAR
            | if swath.pose.easting.is_finite() { modem::FLAG_NAV } else { 0 }
            | if logging { modem::FLAG_LOGGING } else { modem::FLAG_FAILED };
        m.pings = self.pings;
        m.accepted = u32::try_from(self.accepted).unwrap_or(u32::MAX);
        m.accepted_permille = modem::u16_of(
            (self.soundings > 0).then(|| self.accepted as f64 / self.soundings as f64),
            1e-3,
        );
        if let Some(t) = &self.tracker {
            m.set_coverage(&t.grid().summary());
        }
        if let Some(c) = &self.change {
            m.set_change(&c.grid.view());
        }
        m.registration_state = self.registration.state;
        if let Some((t, fitness, rmse, shift)) = self.registration.accepted {
            m.fitness_permille = modem::u16_of(Some(fitness), 1e-3);
            m.inlier_rmse_mm = modem::u16_of(Some(rmse), 1e-3);
            m.correction_mm = shift.map(|v| modem::i16_of(Some(v), 1e-3));
            let age_s = (swath.time_utc_ns.saturating_sub(t)) as f64 / 1e9;
            m.correction_age_s = modem::u16_of(Some(age_s.max(0.0)), 1.0);
        }
        m.depth_dm = modem::u16_of(Some(swath.pose.depth), 0.1);
        m.free_100mb = modem::u16_of(disk_free_bytes.map(|b| b as f64), 1e8);
        Some(m)
    }

    pub fn view(&self) -> CoverageView {
        let mut v = match &self.tracker {
            Some(t) => t.view(),
            None => CoverageView { state: self.state.clone(), ..Default::default() },
        };
        if let Some(c) = &self.change {
            v.change = c.grid.view();
        }
        v
    }
}

/// The JSON written on [`MODEM_TOPIC`]: the bytes as sent, and what they say.
pub fn modem_json(m: &ModemStatus) -> serde_json::Value {
    let bytes = m.encode();
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    serde_json::json!({"size": bytes.len(), "hex": hex, "status": m})
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sounding::{Flags, Sounding, VehiclePose};

    fn swath(ping: u32, t_s: i64, x: f64) -> Swath {
        let s = Sounding {
            ping,
            beam: 0,
            easting: x,
            northing: 0.5,
            depth: 10.0,
            angle: 0.0,
            range: 1.0,
            across: 0.0,
            along: 0.0,
            below_sonar: 1.0,
            quality: 0,
            uncertainty: 0.05,
            flags: Flags::default(),
        };
        Swath {
            ping,
            time_utc_ns: t_s * 1_000_000_000,
            pose: VehiclePose { depth: 4.0, ..Default::default() },
            utm_zone: 33,
            soundings: vec![s; 10],
        }
    }

    #[test]
    fn modem_summary_carries_the_correction_in_force() {
        let mut o = Onsite::from_config(&Config::default());
        let first = o.on_swath(&swath(1, 100, 0.0), true, None).unwrap();
        assert_eq!(first.registration_state, 0);
        assert_eq!(first.fitness_permille, modem::U16_UNKNOWN);
        let mut t = crate::transform::IDENTITY;
        (t[0][3], t[1][3], t[2][3]) = (0.123, -0.045, 0.01);
        o.on_registration(150 * 1_000_000_000, 2, true, 0.81, 0.034, &t);
        // A rejected update changes the state, not the correction reported.
        o.on_registration(155 * 1_000_000_000, 3, false, 0.1, 0.5, &[[0.0; 4]; 4]);
        let m = o.on_swath(&swath(2, 170, 0.0), true, None).unwrap();
        assert_eq!(m.registration_state, 3);
        assert_eq!(m.fitness_permille, 810);
        assert_eq!(m.inlier_rmse_mm, 34);
        assert_eq!(m.correction_mm, [123, -45, 10]);
        assert_eq!(m.correction_age_s, 20);
    }

    /// Coverage over a 1 m square model (four points) in 0.5 m cells of 5 soundings.
    fn one_metre_square(dir: &std::path::Path) -> Config {
        let model = dir.join("m.xyz");
        std::fs::write(&model, "0.1 0.1 0\n0.9 0.1 0\n0.1 0.9 0\n0.9 0.9 0\n").unwrap();
        let mut c = Config::default();
        c.registration.model = Some(model);
        c.coverage.cell_m = 0.5;
        c.coverage.min_soundings = 5;
        c
    }

    #[test]
    fn modem_summary_every_period_of_data_time_with_coverage() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = one_metre_square(dir.path());
        c.coverage.modem_period_s = 10.0;
        let mut o = Onsite::from_config(&c);
        assert_eq!(o.view().state, "tracking");
        let first = o.on_swath(&swath(1, 100, 0.25), true, Some(5_000_000_000)).unwrap();
        assert_eq!(first.covered_permille, 250);
        assert!(o.on_swath(&swath(2, 105, 0.75), true, None).is_none());
        let second = o.on_swath(&swath(3, 110, 0.75), true, None).unwrap();
        assert_eq!(second.pings, 3);
        assert_eq!(second.covered_permille, 500);
        assert_eq!(second.depth_dm, 40);
        assert_eq!(first.free_100mb, 50);
        let v = o.view();
        assert!((v.covered_fraction - 0.5).abs() < 1e-12);
        assert_eq!(v.frame, "georeferenced");
        let j = modem_json(&second);
        assert_eq!(j["size"], 48);
        assert_eq!(j["hex"].as_str().unwrap().len(), 96);
    }

    #[test]
    fn coverage_counts_soundings_where_the_accepted_correction_puts_them() {
        let dir = tempfile::tempdir().unwrap();
        let c = one_metre_square(dir.path());
        let mut o = Onsite::from_config(&c);
        // Raw soundings at x = -0.25: off the footprint until corrected.
        o.on_swath(&swath(1, 100, -0.25), true, None);
        assert_eq!(o.view().covered_fraction, 0.0);
        let mut t = crate::transform::IDENTITY;
        t[0][3] = 0.5;
        o.on_registration(101 * 1_000_000_000, 2, true, 0.9, 0.02, &t);
        o.on_swath(&swath(2, 102, -0.25), true, None);
        assert!((o.view().covered_fraction - 0.25).abs() < 1e-12);
    }

    /// Swaths and corrections that arrive while the model is read count as
    /// if the model had been there from the first ping.
    #[test]
    fn coverage_installed_late_counts_what_arrived_while_the_model_was_read() {
        let dir = tempfile::tempdir().unwrap();
        let c = one_metre_square(dir.path());
        let mut shift = crate::transform::IDENTITY;
        shift[0][3] = 0.5;
        let feed = |o: &mut Onsite| {
            o.on_swath(&swath(1, 100, 0.25), true, None);
            o.on_registration(101 * 1_000_000_000, 2, true, 0.9, 0.02, &shift);
            // Where the correction puts it: the next cell.
            o.on_swath(&swath(2, 102, 0.25), true, None);
        };
        let mut at_once = Onsite::from_config(&c);
        feed(&mut at_once);

        let mut late = Onsite::new(&c);
        assert!(late.waiting_for_model());
        assert_eq!(late.view().state, "loading");
        feed(&mut late);
        let cloud = crate::cloud::read_cloud(&c.registration.model.clone().unwrap()).unwrap();
        late.install(coverage_tracker(&c, &cloud));
        assert!(!late.waiting_for_model());
        let (a, b) = (at_once.view(), late.view());
        assert!((a.covered_fraction - 0.5).abs() < 1e-12, "{a:?}");
        assert_eq!(a.covered_fraction, b.covered_fraction);
        assert_eq!(a.soundings, b.soundings);
        assert_eq!(b.frame, "corrected");

        // A model that cannot be read leaves coverage off, saying why.
        let mut failed = Onsite::new(&c);
        failed.install(Err("model unreadable: no such file".into()));
        assert_eq!(failed.view().state, "model unreadable: no such file");
        assert!(!failed.waiting_for_model());
    }

    #[test]
    fn a_bump_on_the_wreck_shows_in_the_change_the_health_and_the_modem() {
        // A flat 4 m x 4 m model (5 cm spacing, no scatter), georeferenced.
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("m.xyz");
        let mut text = String::new();
        for j in 0..80 {
            for i in 0..80 {
                text.push_str(&format!("{} {} 0\n", f64::from(i) * 0.05, f64::from(j) * 0.05));
            }
        }
        std::fs::write(&model, text).unwrap();
        let mut c = Config::default();
        c.registration.model = Some(model);
        c.coverage.modem_period_s = 1.0;
        let mut o = Onsite::from_config(&c);
        let before = o.on_swath(&swath(1, 100, 1.0), true, None).unwrap();
        assert_eq!(before.mean_distance_mm, modem::I16_UNKNOWN, "no fused sounding yet");
        assert_eq!(before.changed_cells, modem::U16_UNKNOWN);
        assert_eq!(o.view().change.summary, None);
        // Corrected soundings on a 5 cm grid, TPU 5 cm, +-2 cm noise, and a
        // 1 m square 30 cm above the model (new debris): four 0.5 m cells.
        // The soundings at x = 0.5..1.0 are flagged and must not count.
        let mut ping = 2;
        for j in 0..80 {
            let mut sw = swath(ping, 100 + i64::from(ping), 0.0);
            sw.soundings.clear();
            let (mut corrected, mut fused) = (Vec::new(), Vec::new());
            for i in 0..80 {
                let (x, y) = (f64::from(i) * 0.05, f64::from(j) * 0.05);
                let bump =
                    if (1.0..2.0).contains(&x) && (1.0..2.0).contains(&y) { 0.3 } else { 0.0 };
                let noise = if (i + j) % 2 == 0 { 0.02 } else { -0.02 };
                let mut s = swath(ping, 0, x).soundings[0];
                s.beam = i as u16;
                if (0.5..1.0).contains(&x) {
                    s.flags = Flags::SPIKE;
                }
                sw.soundings.push(s);
                corrected.push([x, y, bump + noise]);
                fused.push(Some(crate::fusion::Fused {
                    index: (j * 80 + i) as u32,
                    nearest: 0.0,
                    distance: if (0.5..1.0).contains(&x) { 5.0 } else { (bump + noise) as f32 },
                    colour: None,
                    model_sigma: 0.0,
                }));
            }
            let f = FusedSwath {
                swath: std::sync::Arc::new(sw),
                correction_time_utc_ns: 0,
                correction: crate::transform::IDENTITY,
                in_model: corrected.clone(),
                corrected,
                fused,
            };
            o.on_fused(&f);
            ping += 1;
        }
        let v = o.view().change;
        let summary = v.summary.clone().unwrap();
        assert_eq!(v.soundings, 80 * 70);
        assert_eq!(summary.cells, 56, "64 cells less the flagged column: {summary:?}");
        assert_eq!(summary.changed_cells, 4, "{summary:?}");
        assert_eq!((summary.changed_above, summary.changed_below), (4, 0));
        // Distances travel as f32, as they do from fusion.
        assert!((summary.largest_change_m.unwrap() - 0.3).abs() < 1e-6);
        let centre = summary.largest_change_at.unwrap();
        assert!((1.0..2.0).contains(&centre[0]) && (1.0..2.0).contains(&centre[1]), "{centre:?}");
        // 400 soundings 0.3 m up among 5600; the noise cancels in pairs.
        let mean = v.mean_distance_m.unwrap();
        assert!((mean - 400.0 * 0.3 / 5600.0).abs() < 1e-6, "{mean}");
        let m = o.on_swath(&swath(ping, 200, 1.0), true, None).unwrap();
        assert_eq!(m.mean_distance_mm, (mean * 1000.0).round() as i16);
        assert_eq!(m.changed_cells, 4);
        let back = ModemStatus::decode(&m.encode()).unwrap();
        assert_eq!((back.mean_distance_mm, back.changed_cells), (21, 4));
    }

    #[test]
    fn no_model_is_reported_not_fatal() {
        let o = Onsite::from_config(&Config::default());
        assert_eq!(o.view().state, "no_model");
        let mut c = Config::default();
        c.registration.model = Some("/nonexistent/model.ply".into());
        assert!(Onsite::from_config(&c).view().state.contains("unreadable"));
    }
}
