//! `[georef]`: mounting geometry, projection, navigation interpolation and
//! the uncertainty model.
//!
//! Vehicle frame: x forward, y starboard, z down, origin at the vehicle
//! reference point. Angles follow the vehicle attitude conventions: roll
//! positive starboard down, pitch positive bow up, yaw positive clockwise
//! seen from above (bow to starboard); the rotation from a mounted frame
//! into the vehicle frame is `Rz(yaw) · Ry(pitch) · Rx(roll)`.
//!
//! Defaults describe a BlueView MB2250 looking straight down from a Gavia's
//! payload module. The lever arms are placeholders of the right size:
//! measure them on the vehicle and set them here.

use crate::Validator;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeorefConfig {
    /// UTM zone (1-60); 0 takes it from the first fix.
    pub utm_zone: u8,
    /// With a fixed `utm_zone`: the southern hemisphere (false northing
    /// 10 000 km). Ignored when the zone comes from the first fix.
    pub utm_south: bool,
    /// Refuse to georeference a ping further than this past the last fix, seconds.
    pub max_extrapolation_s: f64,
    /// Refuse to interpolate across a gap longer than this between two
    /// samples of one navigation stream, seconds.
    pub max_nav_gap_s: f64,
    /// Navigation history kept for interpolation, seconds.
    pub nav_history_s: f64,
    /// Sound speed at the transducer, m/s; 0 uses the value the sonar
    /// reports with each ping (7000 record, or the sound-velocity sensor).
    pub sound_speed_override_mps: f64,
    /// Sonar acoustic centre and orientation in the vehicle frame.
    pub sonar: SonarMountingConfig,
    /// The point the INS position and depth refer to.
    pub ins: InsMountingConfig,
    /// Inputs of the total propagated uncertainty.
    pub uncertainty: UncertaintyConfig,
}

impl Default for GeorefConfig {
    fn default() -> Self {
        Self {
            utm_zone: 0,
            utm_south: false,
            max_extrapolation_s: 0.2,
            max_nav_gap_s: 2.0,
            nav_history_s: 30.0,
            sound_speed_override_mps: 0.0,
            sonar: SonarMountingConfig::default(),
            ins: InsMountingConfig::default(),
            uncertainty: UncertaintyConfig::default(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarMountingConfig {
    /// Acoustic centre relative to the vehicle reference point, metres
    /// `[forward, starboard, down]`.
    pub lever_arm_m: [f64; 3],
    /// Rotation of the sonar frame relative to the vehicle frame, degrees.
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub yaw_deg: f64,
    /// The sonar stabilises its receive beams for roll: the 7027 detection
    /// angles are then across-track angles from the vertical, not from the
    /// sonar's own z axis, and are turned back into the sonar frame with
    /// the roll at the ping. Only pings whose 7027 `applied_roll` is zero
    /// are taken as stabilised (the 7k DFD: "roll value applied to gates;
    /// zero if roll stabilization is ON"); a non-zero one says this ping was
    /// not, and its angles are used as they are.
    pub roll_stabilised: bool,
}

impl Default for SonarMountingConfig {
    fn default() -> Self {
        Self {
            lever_arm_m: [0.6, 0.0, 0.1],
            roll_deg: 0.0,
            pitch_deg: 0.0,
            yaw_deg: 0.0,
            roll_stabilised: false,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InsMountingConfig {
    /// INS (navigation reference) relative to the vehicle reference point,
    /// metres `[forward, starboard, down]`.
    pub lever_arm_m: [f64; 3],
}

impl Default for InsMountingConfig {
    fn default() -> Self {
        Self { lever_arm_m: [0.0, 0.0, 0.0] }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UncertaintyConfig {
    /// Range resolution of the sonar, metres (MB2250: 6 mm).
    pub range_resolution_m: f64,
    /// Beam width, degrees (MB2250: 1°); half of it is taken as 1 sigma
    /// of the angle within the footprint.
    pub beam_width_deg: f64,
    /// Horizontal position of the navigation, 1 sigma, metres.
    pub position_sigma_m: f64,
    /// Depth of the navigation (pressure sensor), 1 sigma, metres.
    pub depth_sigma_m: f64,
    pub roll_sigma_deg: f64,
    pub pitch_sigma_deg: f64,
    pub heading_sigma_deg: f64,
}

impl Default for UncertaintyConfig {
    fn default() -> Self {
        Self {
            range_resolution_m: 0.006,
            beam_width_deg: 1.0,
            position_sigma_m: 0.5,
            depth_sigma_m: 0.05,
            roll_sigma_deg: 0.03,
            pitch_sigma_deg: 0.03,
            heading_sigma_deg: 0.1,
        }
    }
}

impl GeorefConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        v.check(
            self.utm_zone <= 60,
            "georef.utm_zone",
            self.utm_zone,
            "must be 0 (auto) or 1..=60",
        );
        v.range("georef.max_extrapolation_s", self.max_extrapolation_s, 0.0, 5.0);
        v.range("georef.max_nav_gap_s", self.max_nav_gap_s, 0.01, 60.0);
        v.range("georef.nav_history_s", self.nav_history_s, 1.0, 3600.0);
        v.check(
            self.sound_speed_override_mps == 0.0
                || (1300.0..=1800.0).contains(&self.sound_speed_override_mps),
            "georef.sound_speed_override_mps",
            self.sound_speed_override_mps,
            "must be 0 (use the sonar's) or between 1300 and 1800",
        );
        for (i, x) in self.sonar.lever_arm_m.iter().enumerate() {
            v.range(&format!("georef.sonar.lever_arm_m[{i}]"), *x, -20.0, 20.0);
        }
        for (i, x) in self.ins.lever_arm_m.iter().enumerate() {
            v.range(&format!("georef.ins.lever_arm_m[{i}]"), *x, -20.0, 20.0);
        }
        v.range("georef.sonar.roll_deg", self.sonar.roll_deg, -180.0, 180.0);
        v.range("georef.sonar.pitch_deg", self.sonar.pitch_deg, -90.0, 90.0);
        v.range("georef.sonar.yaw_deg", self.sonar.yaw_deg, -180.0, 360.0);
        let u = &self.uncertainty;
        v.range("georef.uncertainty.range_resolution_m", u.range_resolution_m, 0.0, 1.0);
        v.range("georef.uncertainty.beam_width_deg", u.beam_width_deg, 0.0, 30.0);
        v.range("georef.uncertainty.position_sigma_m", u.position_sigma_m, 0.0, 1000.0);
        v.range("georef.uncertainty.depth_sigma_m", u.depth_sigma_m, 0.0, 100.0);
        v.range("georef.uncertainty.roll_sigma_deg", u.roll_sigma_deg, 0.0, 10.0);
        v.range("georef.uncertainty.pitch_sigma_deg", u.pitch_sigma_deg, 0.0, 10.0);
        v.range("georef.uncertainty.heading_sigma_deg", u.heading_sigma_deg, 0.0, 30.0);
    }
}

#[cfg(test)]
mod tests {
    use crate::Config;

    #[test]
    fn mounting_reads_from_toml_and_bad_values_are_named() {
        let text = "[georef]\nutm_zone = 33\n[georef.sonar]\nlever_arm_m = [0.5, 0.0, 0.2]\npitch_deg = -2.0\n";
        let c = Config::from_toml_str(text, "g.toml").unwrap();
        assert_eq!(c.georef.sonar.lever_arm_m, [0.5, 0.0, 0.2]);
        assert_eq!(c.georef.sonar.pitch_deg, -2.0);
        let bad = "[georef]\nsound_speed_override_mps = 900.0\n[georef.ins]\nlever_arm_m = [0.0, 99.0, 0.0]\n";
        let err = Config::from_toml_str(bad, "g.toml").unwrap_err().to_string();
        assert!(err.contains("georef.sound_speed_override_mps"), "{err}");
        assert!(err.contains("georef.ins.lever_arm_m[1]"), "{err}");
        let unknown = "[georef.sonar]\nlever_arm = [0.0, 0.0, 0.0]\n";
        assert!(Config::from_toml_str(unknown, "g.toml").is_err());
    }
}
