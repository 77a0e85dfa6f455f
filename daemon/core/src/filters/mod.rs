//! Streaming swath filters that flag, never delete.
//!
//! A [`FilterChain`] is built from `[filters]` and fed one georeferenced
//! [`Swath`] per ping. Each filter sets its own [`Flags`] bit on the
//! soundings it rejects; no sounding is ever removed or moved. Filters run
//! in the configured order, and each one judges every sounding but builds
//! its statistics (medians, densities, seabed estimate) only from
//! soundings that no earlier filter rejected.
//!
//! # Latency
//! Every filter but one looks at a single ping (plus, for the height filter,
//! a bounded memory of past pings). The spike filter compares each sounding
//! with the previous *and next* `along_pings` pings, so the chain emits each
//! swath exactly [`FilterChain::latency`] pings after it was pushed: the
//! default is 1 ping (50 ms at the MB2250's 20 Hz survey rate). With the
//! spike filter off, or `along_pings = 0`, the latency is 0 and every push
//! returns its own swath. At the end of the stream, [`FilterChain::flush`]
//! returns the swaths still held.
//!
//! # Determinism
//! State is bounded (a few pings of depths, a ring of per-bin medians),
//! nothing depends on time or thread count, and all sorting is total
//! (`f32::total_cmp`), so the same swaths give the same flags: replay
//! equals live.
//!
//! # Sonar quality mapping
//! 7027 `quality`: bit 0 = the brightness filter passed, bit 1 = the
//! colinearity filter passed; 0 = no detection (flagged
//! [`Flags::NO_DETECTION`] unless `zero_is_no_detection = false`). A detection
//! that does not pass the bits `[filters.quality] require` asks for (by
//! default both: quality 3) is flagged [`Flags::QUALITY`]; so is one whose
//! uncertainty exceeds `max_uncertainty_m` when that is set.

//!
//! # Evaluation
//! [`score`] compares flags with ground truth ([`Truth`] per sounding) and
//! gives recall per outlier kind, precision and the fraction of good
//! soundings flagged. `daemon/core/tests/filters_eval.rs` scores the default
//! chain on crafted swaths over a wreck, `daemon/core/tests/filters_sim.rs` on
//! the simulator's nominal scenario; both assert recall ≥ 0.98 and ≤ 2 %
//! of good soundings flagged (on the wreck too) and print the figures with
//! `cargo test -p seafuse-core --release --test filters_eval --test filters_sim -- --nocapture`.

mod cutoff;
mod density;
mod height;
mod quality;
mod score;
mod slope;
mod spike;
mod static_box;

pub use cutoff::CutoffFilter;
pub use density::DensityFilter;
pub use height::HeightFilter;
pub use quality::QualityFilter;
pub use score::{Score, ScoreError, Tally, Truth, score};
pub use slope::SlopeFilter;
pub use spike::SpikeFilter;
pub use static_box::BoxFilter;

use crate::sounding::{Flags, Sounding, Swath};
use seafuse_config::{FilterKind, FiltersConfig, Problem, Validator};
use serde::Serialize;

/// Why a chain could not be built.
#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    #[error("invalid filter configuration: {}", problems.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("; "))]
    InvalidConfig { problems: Vec<Problem> },
}

/// Soundings one filter looked at and flagged.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FilterCount {
    /// Soundings the filter judged (those with a detection).
    pub seen: u64,
    /// Soundings the filter flagged (whether or not another filter did too).
    pub flagged: u64,
}

/// Counters of the whole chain, for health reports. Only filters that ran
/// have non-zero counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FilterCounts {
    /// Swaths emitted.
    pub swaths: u64,
    /// Soundings emitted.
    pub soundings: u64,
    /// Emitted soundings no filter rejected.
    pub accepted: u64,
    /// Soundings without a usable detection (range ≤ 0 or non-finite
    /// position), flagged NO_DETECTION on entry whatever filters run.
    pub no_position: u64,
    pub quality: FilterCount,
    #[serde(rename = "box")]
    pub static_box: FilterCount,
    pub cutoff: FilterCount,
    pub height: FilterCount,
    pub slope: FilterCount,
    pub spike: FilterCount,
    pub density: FilterCount,
}

impl FilterCounts {
    pub fn get(&self, kind: FilterKind) -> FilterCount {
        match kind {
            FilterKind::Quality => self.quality,
            FilterKind::Box => self.static_box,
            FilterKind::Cutoff => self.cutoff,
            FilterKind::Height => self.height,
            FilterKind::Slope => self.slope,
            FilterKind::Spike => self.spike,
            FilterKind::Density => self.density,
        }
    }

    fn get_mut(&mut self, kind: FilterKind) -> &mut FilterCount {
        match kind {
            FilterKind::Quality => &mut self.quality,
            FilterKind::Box => &mut self.static_box,
            FilterKind::Cutoff => &mut self.cutoff,
            FilterKind::Height => &mut self.height,
            FilterKind::Slope => &mut self.slope,
            FilterKind::Spike => &mut self.spike,
            FilterKind::Density => &mut self.density,
        }
    }
}

/// Whether a sounding has a detection the geometric filters can judge.
/// Depths are compared in f32: one that does not fit is no detection.
pub(crate) fn has_position(s: &Sounding) -> bool {
    !s.flags.contains(Flags::NO_DETECTION)
        && s.range > 0.0
        && (s.depth as f32).is_finite()
        && s.range.is_finite()
        && s.across.is_finite()
        && s.below_sonar.is_finite()
        && s.angle.is_finite()
}

/// Whether a sounding may feed a filter's statistics: it has a position and
/// no earlier filter rejected it.
pub(crate) fn usable(s: &Sounding) -> bool {
    s.flags.accepted() && has_position(s)
}

/// Sets `flag` on `s`, counting it once for the filter.
#[inline]
pub(crate) fn flag(s: &mut Sounding, flag: Flags, count: &mut FilterCount) {
    s.flags.insert(flag);
    count.flagged += 1;
}

enum Stage {
    Quality(QualityFilter),
    Box(BoxFilter),
    Cutoff(CutoffFilter),
    Height(HeightFilter),
    Slope(SlopeFilter),
    Spike(SpikeFilter),
    Density(DensityFilter),
}

impl Stage {
    fn kind(&self) -> FilterKind {
        match self {
            Stage::Quality(_) => FilterKind::Quality,
            Stage::Box(_) => FilterKind::Box,
            Stage::Cutoff(_) => FilterKind::Cutoff,
            Stage::Height(_) => FilterKind::Height,
            Stage::Slope(_) => FilterKind::Slope,
            Stage::Spike(_) => FilterKind::Spike,
            Stage::Density(_) => FilterKind::Density,
        }
    }
}

/// The configured filters, applied ping by ping.
pub struct FilterChain {
    stages: Vec<Stage>,
    counts: FilterCounts,
    latency: u32,
    /// Swaths between stages; reused so a push does not allocate.
    batch: Vec<Swath>,
    next: Vec<Swath>,
}

impl FilterChain {
    /// Builds the chain `config` describes, after validating it.
    pub fn from_config(config: &FiltersConfig) -> Result<Self, FilterError> {
        let mut v = Validator::default();
        config.validate(&mut v);
        let problems = v.into_problems();
        if !problems.is_empty() {
            return Err(FilterError::InvalidConfig { problems });
        }
        let mut latency = 0;
        let stages = config
            .active()
            .map(|kind| match kind {
                FilterKind::Quality => Stage::Quality(QualityFilter::new(&config.quality)),
                FilterKind::Box => Stage::Box(BoxFilter::new(&config.static_box)),
                FilterKind::Cutoff => Stage::Cutoff(CutoffFilter::new(&config.cutoff)),
                FilterKind::Height => Stage::Height(HeightFilter::new(&config.height)),
                FilterKind::Slope => Stage::Slope(SlopeFilter::new(&config.slope)),
                FilterKind::Spike => {
                    latency += config.spike.along_pings;
                    Stage::Spike(SpikeFilter::new(&config.spike))
                }
                FilterKind::Density => Stage::Density(DensityFilter::new(&config.density)),
            })
            .collect();
        Ok(Self {
            stages,
            counts: FilterCounts::default(),
            latency,
            batch: Vec::new(),
            next: Vec::new(),
        })
    }

    /// Pings between a swath's push and its emission.
    pub fn latency(&self) -> u32 {
        self.latency
    }

    /// The filters that run, in order.
    pub fn kinds(&self) -> Vec<FilterKind> {
        self.stages.iter().map(Stage::kind).collect()
    }

    /// Counters since the chain was built.
    pub fn counts(&self) -> &FilterCounts {
        &self.counts
    }

    /// Feeds one ping. Returns the swath pushed [`Self::latency`] pings ago,
    /// once there is one, with its flags final.
    pub fn push(&mut self, mut swath: Swath) -> Option<Swath> {
        for s in &mut swath.soundings {
            if !has_position(s) {
                s.flags.insert(Flags::NO_DETECTION);
                self.counts.no_position += 1;
            }
        }
        self.batch.clear();
        self.batch.push(swath);
        self.run(0, false);
        self.emit_one()
    }

    /// Ends the stream: returns every swath still held, oldest first, and
    /// leaves the chain ready for a new stream (the height estimate is kept).
    pub fn flush(&mut self) -> Vec<Swath> {
        self.batch.clear();
        self.run(0, true);
        let out: Vec<Swath> = std::mem::take(&mut self.batch);
        for swath in &out {
            self.count_emitted(swath);
        }
        out
    }

    /// Runs the batch through stages `from..`; with `flush`, windowed stages
    /// release what they hold, which then runs through the stages after them.
    fn run(&mut self, from: usize, flush: bool) {
        for stage in self.stages.iter_mut().skip(from) {
            let kind = stage.kind();
            let count = self.counts.get_mut(kind);
            match stage {
                Stage::Spike(f) => {
                    self.next.clear();
                    for swath in self.batch.drain(..) {
                        if let Some(out) = f.push(swath, count) {
                            self.next.push(out);
                        }
                    }
                    if flush {
                        f.flush_into(&mut self.next, count);
                    }
                    std::mem::swap(&mut self.batch, &mut self.next);
                }
                Stage::Quality(f) => self.batch.iter_mut().for_each(|s| f.apply(s, count)),
                Stage::Box(f) => self.batch.iter_mut().for_each(|s| f.apply(s, count)),
                Stage::Cutoff(f) => self.batch.iter_mut().for_each(|s| f.apply(s, count)),
                Stage::Height(f) => self.batch.iter_mut().for_each(|s| f.apply(s, count)),
                Stage::Slope(f) => self.batch.iter_mut().for_each(|s| f.apply(s, count)),
                Stage::Density(f) => self.batch.iter_mut().for_each(|s| f.apply(s, count)),
            }
        }
    }

    fn emit_one(&mut self) -> Option<Swath> {
        // Only the spike stage holds swaths and it releases at most one per
        // push, so outside `flush` the batch has zero or one swath.
        let out = self.batch.pop();
        if let Some(swath) = &out {
            self.count_emitted(swath);
        }
        out
    }

    fn count_emitted(&mut self, swath: &Swath) {
        self.counts.swaths += 1;
        self.counts.soundings += swath.soundings.len() as u64;
        self.counts.accepted +=
            swath.soundings.iter().filter(|s| s.flags.accepted()).count() as u64;
    }
}

#[cfg(test)]
pub(crate) mod testutil {
    use crate::sounding::{Flags, Sounding, Swath, VehiclePose};

    /// A flat-seabed ping: `n` beams evenly over ±60°, sonar `altitude` m
    /// above a seabed at `depth` m.
    pub fn flat_swath(ping: u32, n: u16, depth: f64, altitude: f64) -> Swath {
        let sonar_depth = depth - altitude;
        let soundings = (0..n)
            .map(|beam| {
                let angle = (-60.0 + 120.0 * f64::from(beam) / f64::from(n - 1)).to_radians();
                let range = altitude / angle.cos();
                sounding(ping, beam, angle, range, sonar_depth)
            })
            .collect();
        Swath {
            ping,
            time_utc_ns: i64::from(ping) * 50_000_000,
            pose: VehiclePose { depth: sonar_depth, altitude, ..VehiclePose::default() },
            utm_zone: 33,
            soundings,
        }
    }

    /// A sounding on beam `beam` at `angle` rad and slant `range` m from a sonar at `sonar_depth`.
    pub fn sounding(ping: u32, beam: u16, angle: f64, range: f64, sonar_depth: f64) -> Sounding {
        Sounding {
            ping,
            beam,
            easting: 500_000.0 + range * angle.sin(),
            northing: 4_000_000.0 + f64::from(ping) * 0.075,
            depth: sonar_depth + range * angle.cos(),
            angle: angle as f32,
            range: range as f32,
            across: (range * angle.sin()) as f32,
            along: 0.0,
            below_sonar: (range * angle.cos()) as f32,
            quality: 3,
            uncertainty: 0.02,
            flags: Flags::default(),
        }
    }

    /// Moves beam `beam` along its ray by `dr` metres.
    pub fn move_along_beam(swath: &mut Swath, beam: usize, dr: f64) {
        let sonar_depth = swath.pose.depth;
        let s = &mut swath.soundings[beam];
        let angle = f64::from(s.angle);
        *s = sounding(s.ping, s.beam, angle, f64::from(s.range) + dr, sonar_depth);
    }

    pub fn flagged(swath: &Swath, flag: Flags) -> Vec<u16> {
        swath.soundings.iter().filter(|s| s.flags.contains(flag)).map(|s| s.beam).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::testutil::*;
    use super::*;

    #[test]
    fn default_chain_has_one_ping_latency_and_flushes_the_rest() {
        let mut chain = FilterChain::from_config(&FiltersConfig::default()).unwrap();
        assert_eq!(chain.latency(), 1);
        assert!(chain.push(flat_swath(0, 64, 50.0, 6.0)).is_none());
        assert_eq!(chain.push(flat_swath(1, 64, 50.0, 6.0)).unwrap().ping, 0);
        assert_eq!(chain.push(flat_swath(2, 64, 50.0, 6.0)).unwrap().ping, 1);
        let rest = chain.flush();
        assert_eq!(rest.iter().map(|s| s.ping).collect::<Vec<_>>(), vec![2]);
        assert_eq!(chain.counts().swaths, 3);
        assert_eq!(chain.counts().soundings, 3 * 64);
        assert!(chain.flush().is_empty());
    }

    #[test]
    fn without_along_track_neighbours_the_latency_is_zero() {
        let mut config = FiltersConfig::default();
        config.spike.along_pings = 0;
        let mut chain = FilterChain::from_config(&config).unwrap();
        assert_eq!(chain.latency(), 0);
        assert_eq!(chain.push(flat_swath(7, 64, 50.0, 6.0)).unwrap().ping, 7);
        assert!(chain.flush().is_empty());
    }

    #[test]
    fn a_clean_flat_seabed_is_all_accepted() {
        let mut chain = FilterChain::from_config(&FiltersConfig::default()).unwrap();
        let mut out = Vec::new();
        for ping in 0..10 {
            out.extend(chain.push(flat_swath(ping, 256, 50.0, 6.0)));
        }
        out.extend(chain.flush());
        assert_eq!(out.len(), 10);
        // Beams past ~53° are beyond 10 m range in real life, but this
        // hand-made swath has them: they are accepted too.
        let counts = chain.counts();
        assert_eq!(counts.accepted, counts.soundings, "{counts:?}");
        assert_eq!(counts.spike.seen, 10 * 256);
    }

    #[test]
    fn no_detection_is_flagged_even_with_every_filter_off() {
        let mut config = FiltersConfig::default();
        config.order.clear();
        for kind in FilterKind::ALL {
            match kind {
                FilterKind::Quality => config.quality.enabled = false,
                FilterKind::Box => config.static_box.enabled = false,
                FilterKind::Cutoff => config.cutoff.enabled = false,
                FilterKind::Height => config.height.enabled = false,
                FilterKind::Slope => config.slope.enabled = false,
                FilterKind::Spike => config.spike.enabled = false,
                FilterKind::Density => config.density.enabled = false,
            }
        }
        let mut chain = FilterChain::from_config(&config).unwrap();
        let mut swath = flat_swath(0, 16, 50.0, 6.0);
        swath.soundings[3].range = 0.0;
        swath.soundings[4].depth = f64::NAN;
        let out = chain.push(swath).unwrap();
        assert_eq!(flagged(&out, Flags::NO_DETECTION), vec![3, 4]);
        assert_eq!(out.soundings.len(), 16);
        assert_eq!(chain.counts().no_position, 2);
    }

    #[test]
    fn an_invalid_config_is_refused_naming_the_key() {
        let mut config = FiltersConfig::default();
        config.density.range_bin_m = -1.0;
        let err = FilterChain::from_config(&config).err().unwrap();
        assert!(err.to_string().contains("filters.density.range_bin_m"), "{err}");
    }

    #[test]
    fn the_order_is_the_configured_one() {
        let mut config = FiltersConfig::default();
        config.order.reverse();
        let chain = FilterChain::from_config(&config).unwrap();
        let mut expected = FilterKind::ALL.to_vec();
        expected.reverse();
        assert_eq!(chain.kinds(), expected);
    }
}

/// Median of `values` (reordered in place); the mean of the two middle
/// values for an even count. NaN for an empty slice.
pub(crate) fn median(values: &mut [f32]) -> f32 {
    let n = values.len();
    if n == 0 {
        return f32::NAN;
    }
    let (left, mid, _) = values.select_nth_unstable_by(n / 2, f32::total_cmp);
    let upper = *mid;
    if n % 2 == 1 {
        upper
    } else {
        let lower = left.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        0.5 * (lower + upper)
    }
}
