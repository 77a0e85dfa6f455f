//! `[filters]`: the swath filter chain.
//!
//! Each filter has its own section with `enabled` and its parameters; `order`
//! says which filters run and in what order. A filter runs only when it is
//! both enabled and listed in `order`. Defaults fit a BlueView MB2250 on a
//! Gavia at about 6 m altitude over a wreck standing up to 5 m proud: they
//! catch spikes, water-column noise and nadir artefacts without eating the
//! wreck. Site-specific windows (depth box, across-track limits, nadir and
//! outer cutoffs) are wide open by default: set them per site.

use crate::Validator;
use serde::{Deserialize, Serialize};

/// The filters, as named in `filters.order`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterKind {
    /// `[filters.quality]`: detections the sonar marked absent or poor.
    Quality,
    /// `[filters.box]`: static depth and across-track window.
    Box,
    /// `[filters.cutoff]`: nadir region and outer beams by angle.
    Cutoff,
    /// `[filters.height]`: too far above / below the running seabed estimate.
    Height,
    /// `[filters.slope]`: spike-shaped slope to the neighbouring beams.
    Slope,
    /// `[filters.spike]`: deviation from the median of neighbours across and along track.
    Spike,
    /// `[filters.density]`: soundings in sparsely populated cross-section bins.
    Density,
}

impl FilterKind {
    /// Every filter, in the default order.
    pub const ALL: [FilterKind; 7] = [
        FilterKind::Quality,
        FilterKind::Box,
        FilterKind::Cutoff,
        FilterKind::Height,
        FilterKind::Slope,
        FilterKind::Spike,
        FilterKind::Density,
    ];

    /// The config section name (`filters.<name>`).
    pub const fn name(self) -> &'static str {
        match self {
            FilterKind::Quality => "quality",
            FilterKind::Box => "box",
            FilterKind::Cutoff => "cutoff",
            FilterKind::Height => "height",
            FilterKind::Slope => "slope",
            FilterKind::Spike => "spike",
            FilterKind::Density => "density",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FiltersConfig {
    /// Filters to run, in order; each at most once.
    pub order: Vec<FilterKind>,
    pub quality: QualityFilterConfig,
    #[serde(rename = "box")]
    pub static_box: BoxFilterConfig,
    pub cutoff: CutoffFilterConfig,
    pub height: HeightFilterConfig,
    pub slope: SlopeFilterConfig,
    pub spike: SpikeFilterConfig,
    pub density: DensityFilterConfig,
}

impl Default for FiltersConfig {
    fn default() -> Self {
        Self {
            order: FilterKind::ALL.to_vec(),
            quality: QualityFilterConfig::default(),
            static_box: BoxFilterConfig::default(),
            cutoff: CutoffFilterConfig::default(),
            height: HeightFilterConfig::default(),
            slope: SlopeFilterConfig::default(),
            spike: SpikeFilterConfig::default(),
            density: DensityFilterConfig::default(),
        }
    }
}

impl FiltersConfig {
    /// Whether `kind` is switched on in its own section.
    pub fn enabled(&self, kind: FilterKind) -> bool {
        match kind {
            FilterKind::Quality => self.quality.enabled,
            FilterKind::Box => self.static_box.enabled,
            FilterKind::Cutoff => self.cutoff.enabled,
            FilterKind::Height => self.height.enabled,
            FilterKind::Slope => self.slope.enabled,
            FilterKind::Spike => self.spike.enabled,
            FilterKind::Density => self.density.enabled,
        }
    }

    /// The filters that will actually run, in order.
    pub fn active(&self) -> impl Iterator<Item = FilterKind> + '_ {
        self.order.iter().copied().filter(|k| self.enabled(*k))
    }

    pub fn validate(&self, v: &mut Validator) {
        let mut seen: Vec<FilterKind> = Vec::new();
        for kind in &self.order {
            v.check(
                !seen.contains(kind),
                "filters.order",
                kind.name(),
                "each filter may appear only once",
            );
            seen.push(*kind);
        }
        for kind in FilterKind::ALL {
            // An enabled filter missing from `order` is almost always a
            // config slip; running it silently in some position would hide it.
            let key = format!("filters.{}.enabled", kind.name());
            v.check(
                !self.enabled(kind) || self.order.contains(&kind),
                &key,
                true,
                "the filter is enabled but not listed in filters.order",
            );
        }
        self.quality.validate(v);
        self.static_box.validate(v);
        self.cutoff.validate(v);
        self.height.validate(v);
        self.slope.validate(v);
        self.spike.validate(v);
        self.density.validate(v);
    }
}

/// Which 7027 quality bits a detection must have passed.
///
/// 7027 `quality` bit 0: the brightness filter passed; bit 1: the
/// colinearity filter passed. 7006 quality bytes use the same two bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QualityRequirement {
    /// Only the no-detection rule applies.
    None,
    Brightness,
    Colinearity,
    /// Brightness or colinearity.
    Either,
    /// Brightness and colinearity.
    Both,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QualityFilterConfig {
    pub enabled: bool,
    /// Quality bits a detection must have passed (else flagged QUALITY).
    pub require: QualityRequirement,
    /// Quality 0 means "no detection" as in 7027 (flagged NO_DETECTION).
    /// Set false for a source that writes 0 when it has no quality at all.
    pub zero_is_no_detection: bool,
    /// Flag detections whose reported uncertainty exceeds this, metres; 0 = off.
    pub max_uncertainty_m: f64,
}

impl Default for QualityFilterConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            // Quality 3 (both filters passed) is a good 7027 detection;
            // Reson and BlueView processing treat anything less as poor.
            require: QualityRequirement::Both,
            zero_is_no_detection: true,
            max_uncertainty_m: 0.0,
        }
    }
}

impl QualityFilterConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("filters.quality.max_uncertainty_m", self.max_uncertainty_m, 0.0, 100.0);
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxFilterConfig {
    pub enabled: bool,
    /// Shallowest accepted depth, metres positive down.
    pub depth_min_m: f64,
    /// Deepest accepted depth, metres positive down.
    pub depth_max_m: f64,
    /// Furthest accepted to port, metres (negative = port).
    pub across_min_m: f64,
    /// Furthest accepted to starboard, metres.
    pub across_max_m: f64,
}

impl Default for BoxFilterConfig {
    fn default() -> Self {
        // Wide open: only soundings above the sea surface or outside any
        // MB2250 swath are caught. JU88 South used across -4 .. +4 m.
        Self {
            enabled: true,
            depth_min_m: 0.0,
            depth_max_m: 11_000.0,
            across_min_m: -50.0,
            across_max_m: 50.0,
        }
    }
}

impl BoxFilterConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("filters.box.depth_min_m", self.depth_min_m, -100.0, 11_000.0);
        v.range("filters.box.depth_max_m", self.depth_max_m, -100.0, 11_000.0);
        v.ordered(
            "filters.box.depth_min_m",
            self.depth_min_m,
            "filters.box.depth_max_m",
            self.depth_max_m,
        );
        v.range("filters.box.across_min_m", self.across_min_m, -1000.0, 1000.0);
        v.range("filters.box.across_max_m", self.across_max_m, -1000.0, 1000.0);
        v.ordered(
            "filters.box.across_min_m",
            self.across_min_m,
            "filters.box.across_max_m",
            self.across_max_m,
        );
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CutoffFilterConfig {
    pub enabled: bool,
    /// Nadir region, degrees in the sonar frame (positive starboard):
    /// soundings with inner_min < angle < inner_max are flagged NADIR.
    /// Equal values switch the nadir cutoff off.
    pub inner_min_deg: f64,
    pub inner_max_deg: f64,
    /// Soundings with angle < outer_min or angle > outer_max are flagged OUTER.
    pub outer_min_deg: f64,
    pub outer_max_deg: f64,
}

impl Default for CutoffFilterConfig {
    fn default() -> Self {
        // The MB2250 swath is at most 120°: the outer limits only catch
        // angles no beam has. Nadir is left alone: the spike filter removes
        // the nadir artefacts without discarding every nadir sounding.
        Self {
            enabled: true,
            inner_min_deg: 0.0,
            inner_max_deg: 0.0,
            outer_min_deg: -61.0,
            outer_max_deg: 61.0,
        }
    }
}

impl CutoffFilterConfig {
    fn validate(&self, v: &mut Validator) {
        for (key, value) in [
            ("filters.cutoff.inner_min_deg", self.inner_min_deg),
            ("filters.cutoff.inner_max_deg", self.inner_max_deg),
            ("filters.cutoff.outer_min_deg", self.outer_min_deg),
            ("filters.cutoff.outer_max_deg", self.outer_max_deg),
        ] {
            v.range(key, value, -90.0, 90.0);
        }
        v.check(
            self.inner_min_deg <= self.inner_max_deg,
            "filters.cutoff.inner_min_deg",
            self.inner_min_deg,
            &format!("must not exceed filters.cutoff.inner_max_deg = {}", self.inner_max_deg),
        );
        v.ordered(
            "filters.cutoff.outer_min_deg",
            self.outer_min_deg,
            "filters.cutoff.outer_max_deg",
            self.outer_max_deg,
        );
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeightFilterConfig {
    pub enabled: bool,
    /// Flag soundings more than this above the seabed estimate, metres.
    pub max_above_m: f64,
    /// Flag soundings more than this below the seabed estimate, metres.
    pub max_below_m: f64,
    /// Width of the across-track bins of the seabed estimate, metres.
    pub bin_width_m: f64,
    /// Pings (including the current one) in the running median per bin.
    pub window_pings: u32,
    /// Pings with soundings a bin needs before it is trusted.
    pub min_pings: u32,
}

impl Default for HeightFilterConfig {
    fn default() -> Self {
        // The estimate follows the seabed and, after a few pings, the wreck
        // top; at the wreck's leading and trailing faces it still lags by
        // the full wreck height, so both limits exceed the tallest wreck
        // expected (5 m). What is left to catch is gross: ringing near the
        // sonar when the vehicle flies high, echoes far below the seabed.
        Self {
            enabled: true,
            max_above_m: 6.0,
            max_below_m: 6.0,
            bin_width_m: 0.5,
            window_pings: 9,
            min_pings: 3,
        }
    }
}

impl HeightFilterConfig {
    fn validate(&self, v: &mut Validator) {
        v.positive("filters.height.max_above_m", self.max_above_m);
        v.positive("filters.height.max_below_m", self.max_below_m);
        v.range("filters.height.bin_width_m", self.bin_width_m, 0.01, 10.0);
        v.int_range("filters.height.window_pings", self.window_pings, 1, 64);
        v.check(
            self.min_pings >= 1 && self.min_pings <= self.window_pings,
            "filters.height.min_pings",
            self.min_pings,
            "must be 1..=filters.height.window_pings",
        );
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlopeFilterConfig {
    pub enabled: bool,
    /// Steepest accepted slope to a neighbouring beam, degrees from horizontal.
    pub max_slope_deg: f64,
    /// Flag only when the slopes to both neighbours are too steep and point
    /// opposite ways (a one-beam peak or pit). A wreck's wall is steep to
    /// one side only and survives; `false` flags any steep pair, walls too.
    pub require_both_sides: bool,
}

impl Default for SlopeFilterConfig {
    fn default() -> Self {
        Self { enabled: true, max_slope_deg: 80.0, require_both_sides: true }
    }
}

impl SlopeFilterConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("filters.slope.max_slope_deg", self.max_slope_deg, 1.0, 89.9);
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpikeFilterConfig {
    pub enabled: bool,
    /// Neighbouring beams on each side in the median window.
    pub across_beams: u32,
    /// Previous and next pings in the median window; the chain's output
    /// lags its input by this many pings.
    pub along_pings: u32,
    /// Flag when |depth - median| exceeds max(threshold_m, threshold_fraction
    /// x height below sonar).
    pub threshold_m: f64,
    pub threshold_fraction: f64,
    /// Unless at least this many neighbours lie within the threshold of the
    /// sounding itself: a wreck's corner disagrees with the median of its
    /// window but is backed by its neighbours on the wreck; a spike is not.
    /// 0 = the plain median test.
    pub min_support: u32,
    /// Within this angle of nadir the support rule does not apply: a nadir
    /// artefact repeats from ping to ping and backs itself up. Nadir
    /// soundings are instead compared with the median of the beams just
    /// outside the band (`nadir_reference_deg` wide, port and starboard,
    /// this and the neighbouring pings), where both sides agree within the
    /// threshold (a wreck wall through nadir: the usual rule applies). 0 = off.
    pub nadir_half_angle_deg: f64,
    pub nadir_reference_deg: f64,
}

impl Default for SpikeFilterConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            across_beams: 3,
            along_pings: 1,
            threshold_m: 0.2,
            threshold_fraction: 0.02,
            min_support: 6,
            nadir_half_angle_deg: 2.5,
            nadir_reference_deg: 2.0,
        }
    }
}

impl SpikeFilterConfig {
    fn validate(&self, v: &mut Validator) {
        v.int_range("filters.spike.across_beams", self.across_beams, 1, 16);
        v.int_range("filters.spike.along_pings", self.along_pings, 0, 3);
        v.positive("filters.spike.threshold_m", self.threshold_m);
        v.range("filters.spike.threshold_fraction", self.threshold_fraction, 0.0, 1.0);
        v.range("filters.spike.nadir_half_angle_deg", self.nadir_half_angle_deg, 0.0, 30.0);
        v.range("filters.spike.nadir_reference_deg", self.nadir_reference_deg, 0.1, 30.0);
        let window = (2 * self.across_beams + 1) * (2 * self.along_pings + 1) - 1;
        v.check(
            self.min_support <= window,
            "filters.spike.min_support",
            self.min_support,
            &format!("must not exceed the window's {window} neighbours"),
        );
    }
}

/// How the swath cross-section is binned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DensityBinning {
    /// Beam angle x slant range bins.
    Equiangular,
    /// Across-track x vertical (below sonar) bins.
    Equidistant,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DensityFilterConfig {
    pub enabled: bool,
    pub binning: DensityBinning,
    /// Equiangular bin size: degrees and metres of range.
    pub angle_bin_deg: f64,
    pub range_bin_m: f64,
    /// Equidistant bin size: metres across track and metres vertical.
    pub across_bin_m: f64,
    pub vertical_bin_m: f64,
    /// Soundings in a bin with fewer than this many (itself included) are flagged.
    pub min_samples: u32,
}

impl Default for DensityFilterConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            binning: DensityBinning::Equiangular,
            angle_bin_deg: 1.5,
            range_bin_m: 0.5,
            across_bin_m: 0.25,
            vertical_bin_m: 0.2,
            min_samples: 2,
        }
    }
}

impl DensityFilterConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("filters.density.angle_bin_deg", self.angle_bin_deg, 0.05, 90.0);
        v.range("filters.density.range_bin_m", self.range_bin_m, 0.001, 100.0);
        v.range("filters.density.across_bin_m", self.across_bin_m, 0.001, 100.0);
        v.range("filters.density.vertical_bin_m", self.vertical_bin_m, 0.001, 100.0);
        v.int_range("filters.density.min_samples", self.min_samples, 1, 1000);
    }
}

#[cfg(test)]
mod tests {
    use crate::Config;
    use crate::validate::problems;

    #[test]
    fn defaults_are_valid_and_run_every_filter() {
        let c = Config::from_toml_str("", "t.toml").unwrap();
        assert_eq!(c.filters.active().count(), 7);
    }

    #[test]
    fn unknown_filter_name_is_rejected() {
        let text = problems("[filters]\norder = [\"box\", \"wobble\"]\n");
        assert!(text.contains("wobble"), "{text}");
    }

    #[test]
    fn unknown_key_in_a_filter_is_rejected() {
        let text = problems("[filters.box]\ndepth_minimum = 3.0\n");
        assert!(text.contains("depth_minimum"), "{text}");
    }

    #[test]
    fn min_above_max_names_the_key() {
        let text = problems("[filters.box]\ndepth_min_m = 50.0\ndepth_max_m = 40.0\n");
        assert!(text.contains("filters.box.depth_min_m = 50"), "{text}");
        let text = problems("[filters.cutoff]\ninner_min_deg = 2.0\ninner_max_deg = -2.0\n");
        assert!(text.contains("filters.cutoff.inner_min_deg"), "{text}");
    }

    #[test]
    fn negative_bin_size_names_the_key() {
        let text = problems("[filters.density]\nrange_bin_m = -0.2\n");
        assert!(text.contains("filters.density.range_bin_m = -0.2"), "{text}");
        let text = problems("[filters.height]\nbin_width_m = -1.0\n");
        assert!(text.contains("filters.height.bin_width_m"), "{text}");
    }

    #[test]
    fn duplicate_or_missing_filter_in_order_is_rejected() {
        let text =
            problems("[filters]\norder = [\"box\", \"box\"]\n[filters.quality]\nenabled = false\n");
        assert!(text.contains("filters.order = box"), "{text}");
        // Spike is enabled by default but not listed.
        let text = problems("[filters]\norder = [\"box\"]\n");
        assert!(text.contains("filters.spike.enabled"), "{text}");
        // Disabled filters need not be listed.
        let ok = "[filters]\norder = [\"spike\"]\n[filters.quality]\nenabled = false\n\
                  [filters.box]\nenabled = false\n[filters.cutoff]\nenabled = false\n\
                  [filters.height]\nenabled = false\n[filters.slope]\nenabled = false\n\
                  [filters.density]\nenabled = false\n";
        assert_eq!(problems(ok), "");
    }
}
