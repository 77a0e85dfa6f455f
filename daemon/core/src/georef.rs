//! Beam to sounding: sonar frame, mounting, vehicle pose, projection.
//!
//! # Frames and sign conventions
//! * **Sonar frame**: x forward, y starboard, z down, origin at the
//!   acoustic centre. A beam with across-track angle `θ` (positive to
//!   starboard, 0 straight down the sonar's z axis) and along-track
//!   steering `α` (positive forward) points along
//!   `u = (sin α, cos α · sin θ, cos α · cos θ)`; the detection lies at
//!   `range · u`.
//! * **Vehicle frame**: x forward, y starboard, z down, origin at the
//!   vehicle reference point. The sonar sits at the lever arm
//!   `georef.sonar.lever_arm_m`, rotated by `Rz(yaw) · Ry(pitch) · Rx(roll)`
//!   from the `georef.sonar.*_deg` angles: roll positive starboard down
//!   (a nadir beam then points to port), pitch positive bow up (a nadir
//!   beam points forward), yaw positive clockwise from above (the sonar's
//!   starboard turns aft).
//! * **Navigation**: position and depth are those of the INS at
//!   `georef.ins.lever_arm_m`; attitude rotates the vehicle frame into
//!   north-east-down with the same conventions (see [`crate::pose`]).
//! * **Output**: UTM easting/northing and depth positive down. The
//!   north-east offset from the INS to each sounding is turned onto the
//!   grid with the meridian convergence and point scale at the vehicle
//!   (0.3° and 0.9996 off the central meridian are centimetres at 10 m).
//!
//! # Uncertainty (1 sigma, vertical)
//! Combined in quadrature: range resolution along the beam (vertical part
//! `σr · |cos β|`, β the angle of the beam from the vertical), half the
//! beam width as angular sigma across the footprint (`r · σθ · sin β`),
//! roll and pitch sigma times the across- and along-track distance, the
//! navigation depth sigma, and the ping's timing uncertainty `σt` times how
//! fast the sounding moves vertically with the vehicle's motion
//! (`σt · |ḋ + across · ṙ − along · ṗ|`: a sounding timed with host receive
//! times instead of PPS carries it). Heading and horizontal position do not
//! move a sounding vertically; [`Georeferencer::horizontal_uncertainty`]
//! gives the horizontal counterpart from the same sounding.
//!
//! # Hot path
//! Everything that depends only on the ping (rotations, lever arms, grid
//! factors) is computed once per ping; per beam there are two `sin_cos`, a
//! 3×3 product and one `sqrt`, and the only allocation is the output `Vec`.

use crate::geodesy::{GeodesyError, Utm};
use crate::pose::NavPose;
use crate::sounding::{Flags, Sounding, Swath, VehiclePose};
use seafuse_config::GeorefConfig;

/// How a beam's range is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BeamRange {
    /// Two-way travel time, seconds (7006).
    TwoWayTravelTime(f64),
    /// Detection point in samples from transmit, two-way (7027); needs the
    /// ping's `sample_rate_hz`.
    DetectionSample(f64),
    /// Slant range, metres, already computed.
    Slant(f64),
}

/// One beam of one ping as the sonar reported it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamObservation {
    pub beam: u16,
    /// Across-track angle in the sonar frame, radians, positive to starboard.
    pub angle_rad: f64,
    /// Along-track steering angle, radians, positive forward; 0 if none.
    pub along_angle_rad: f64,
    pub range: BeamRange,
    /// Quality as the sonar reported it (7027 quality / 7006 quality; 0 unknown).
    pub quality: u32,
    /// The sonar found a bottom detection for this beam. A beam without
    /// one is kept as a sounding at the sonar flagged `NO_DETECTION`.
    pub detected: bool,
}

/// One ping: its beams and what is needed to turn them into ranges.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PingObservation {
    pub ping: u32,
    /// UTC of the transmit, nanoseconds since the Unix epoch.
    pub time_utc_ns: i64,
    /// Sound speed at the transducer, m/s (7000 settings or the SV sensor).
    pub sound_speed_mps: f64,
    /// Sample rate for `BeamRange::DetectionSample`, Hz (0 if unused).
    pub sample_rate_hz: f64,
    pub beams: Vec<BeamObservation>,
    /// 1-sigma uncertainty of `time_utc_ns`, seconds (the clock model's:
    /// microseconds with PPS, milliseconds on host receive times).
    pub time_sigma_s: f64,
    /// Roll rate (rad/s), pitch rate (rad/s) and depth rate (m/s) of the
    /// vehicle at the ping: with `time_sigma_s`, how far a timing error
    /// moves a sounding vertically.
    pub motion: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeorefError {
    #[error("ping {ping}: sound speed {value} m/s is outside 1300..1800")]
    SoundSpeed { ping: u32, value: f64 },
    #[error("ping {ping}: beam {beam} gives a detection sample but the sample rate is {value} Hz")]
    SampleRate { ping: u32, beam: u16, value: f64 },
    #[error("ping {ping}: navigation pose is not finite")]
    Pose { ping: u32 },
    #[error("ping {ping}: {source}")]
    Geodesy { ping: u32, source: GeodesyError },
}

type Mat3 = [[f64; 3]; 3];

fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

#[inline]
fn mat_vec(m: &Mat3, v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// `Rz(yaw) · Ry(pitch) · Rx(roll)`.
pub fn rotation_zyx(roll: f64, pitch: f64, yaw: f64) -> [[f64; 3]; 3] {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Sigmas {
    range: f64,
    beam_angle: f64,
    position: f64,
    depth: f64,
    roll: f64,
    pitch: f64,
    heading: f64,
}

/// Turns pings into swaths with a fixed mounting and uncertainty model.
#[derive(Debug, Clone, PartialEq)]
pub struct Georeferencer {
    sonar_lever: [f64; 3],
    sonar_rotation: Mat3,
    ins_lever: [f64; 3],
    sound_speed_override: Option<f64>,
    sigma: Sigmas,
}

impl Georeferencer {
    pub fn new(cfg: &GeorefConfig) -> Self {
        let s = &cfg.sonar;
        let u = &cfg.uncertainty;
        Self {
            sonar_lever: s.lever_arm_m,
            sonar_rotation: rotation_zyx(
                s.roll_deg.to_radians(),
                s.pitch_deg.to_radians(),
                s.yaw_deg.to_radians(),
            ),
            ins_lever: cfg.ins.lever_arm_m,
            sound_speed_override: (cfg.sound_speed_override_mps > 0.0)
                .then_some(cfg.sound_speed_override_mps),
            sigma: Sigmas {
                range: u.range_resolution_m,
                beam_angle: 0.5 * u.beam_width_deg.to_radians(),
                position: u.position_sigma_m,
                depth: u.depth_sigma_m,
                roll: u.roll_sigma_deg.to_radians(),
                pitch: u.pitch_sigma_deg.to_radians(),
                heading: u.heading_sigma_deg.to_radians(),
            },
        }
    }

    /// Georeferences every beam of `ping` at pose `nav` into a new swath.
    pub fn georeference(
        &self,
        ping: &PingObservation,
        nav: &NavPose,
    ) -> Result<Swath, GeorefError> {
        let mut soundings = Vec::with_capacity(ping.beams.len());
        let pose = self.georeference_into(ping, nav, &mut soundings)?;
        Ok(Swath {
            ping: ping.ping,
            time_utc_ns: ping.time_utc_ns,
            pose,
            utm_zone: nav.zone.signed(),
            soundings,
        })
    }

    /// As [`Self::georeference`], appending to `out` (cleared first) so a
    /// caller can reuse its buffer; returns the vehicle reference point pose.
    pub fn georeference_into(
        &self,
        ping: &PingObservation,
        nav: &NavPose,
        out: &mut Vec<Sounding>,
    ) -> Result<VehiclePose, GeorefError> {
        out.clear();
        let id = ping.ping;
        let c = self.sound_speed_override.unwrap_or(ping.sound_speed_mps);
        if !(1300.0..=1800.0).contains(&c) {
            return Err(GeorefError::SoundSpeed { ping: id, value: c });
        }
        if ![nav.easting, nav.northing, nav.depth].iter().all(|v| v.is_finite()) {
            return Err(GeorefError::Pose { ping: id });
        }
        let grid = Utm::new(nav.zone)
            .grid_factors(nav.easting, nav.northing)
            .map_err(|source| GeorefError::Geodesy { ping: id, source })?;

        // Per ping: vehicle -> NED, sonar -> NED, sonar -> heading-aligned level.
        let r_nb = nav.attitude.matrix();
        let (roll, pitch, heading) = nav.attitude.to_euler();
        let to_ned = mat_mul(&r_nb, &self.sonar_rotation);
        let unheading = rotation_zyx(0.0, 0.0, -heading);
        let to_level = mat_mul(&unheading, &to_ned);
        let lever = std::array::from_fn(|i| self.sonar_lever[i] - self.ins_lever[i]);
        let sonar_ned = mat_vec(&r_nb, lever);
        let ins_ned = mat_vec(&r_nb, self.ins_lever);
        let (ref_de, ref_dn) = grid.apply(-ins_ned[1], -ins_ned[0]);
        let pose = VehiclePose {
            easting: nav.easting + ref_de,
            northing: nav.northing + ref_dn,
            depth: nav.depth - ins_ned[2],
            altitude: nav.altitude,
            roll,
            pitch,
            heading,
        };
        let half_c = 0.5 * c;
        let sample_rate = ping.sample_rate_hz;
        let sig = self.sigma;
        let fixed_var = sig.depth * sig.depth;
        let [roll_rate, pitch_rate, depth_rate] = ping.motion;
        let time_sigma = if ping.time_sigma_s.is_finite() { ping.time_sigma_s } else { 0.0 };

        for b in &ping.beams {
            let range = match b.range {
                BeamRange::TwoWayTravelTime(t) => t * half_c,
                BeamRange::Slant(r) => r,
                BeamRange::DetectionSample(n) => {
                    if !(sample_rate > 0.0 && sample_rate.is_finite()) {
                        return Err(GeorefError::SampleRate {
                            ping: id,
                            beam: b.beam,
                            value: sample_rate,
                        });
                    }
                    n / sample_rate * half_c
                }
            };
            let valid = b.detected
                && range.is_finite()
                && range > 0.0
                && b.angle_rad.is_finite()
                && b.along_angle_rad.is_finite();
            let (range, flags) =
                if valid { (range, Flags::default()) } else { (0.0, Flags::NO_DETECTION) };
            let (st, ct) = if valid { b.angle_rad.sin_cos() } else { (0.0, 1.0) };
            let (sa, ca) = if valid { b.along_angle_rad.sin_cos() } else { (0.0, 1.0) };
            let u = [sa, ca * st, ca * ct];
            let v = mat_vec(&to_ned, u);
            let lv = mat_vec(&to_level, u);
            let north = sonar_ned[0] + range * v[0];
            let east = sonar_ned[1] + range * v[1];
            let (de, dn) = grid.apply(east, north);
            let (along, across, below) = (range * lv[0], range * lv[1], range * lv[2]);
            let vz = v[2].abs();
            let horiz2 = (1.0 - vz * vz).max(0.0);
            let var = fixed_var
                + (sig.range * vz).powi(2)
                + range * range * sig.beam_angle * sig.beam_angle * horiz2
                + (sig.roll * across).powi(2)
                + (sig.pitch * along).powi(2)
                + (time_sigma * (depth_rate + across * roll_rate - along * pitch_rate)).powi(2);
            out.push(Sounding {
                ping: id,
                beam: b.beam,
                easting: nav.easting + de,
                northing: nav.northing + dn,
                depth: nav.depth + sonar_ned[2] + range * v[2],
                angle: b.angle_rad as f32,
                range: range as f32,
                across: across as f32,
                along: along as f32,
                below_sonar: below as f32,
                quality: b.quality,
                uncertainty: if valid { var.sqrt() as f32 } else { 0.0 },
                flags,
            });
        }
        Ok(pose)
    }

    /// Horizontal total propagated uncertainty (1 sigma, metres) of a
    /// sounding made by this georeferencer: navigation position, range
    /// resolution and footprint across the beam, heading times the
    /// horizontal distance, roll and pitch times the height below the sonar.
    pub fn horizontal_uncertainty(&self, s: &Sounding) -> f64 {
        let sig = self.sigma;
        let r = f64::from(s.range);
        let below = f64::from(s.below_sonar);
        let horiz = f64::from(s.across).hypot(f64::from(s.along));
        let (cos_b, sin_b) =
            if r > 0.0 { ((below / r).abs().min(1.0), (horiz / r).min(1.0)) } else { (1.0, 0.0) };
        (sig.position.powi(2)
            + (sig.range * sin_b).powi(2)
            + (r * sig.beam_angle * cos_b).powi(2)
            + (sig.heading * horiz).powi(2)
            + (sig.roll * below).powi(2)
            + (sig.pitch * below).powi(2))
        .sqrt()
    }
}
