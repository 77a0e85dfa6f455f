//! Sensor models: MB2250 multibeam, INS, DVL, PPS. Each draws its noise
//! from its own ChaCha stream (the sonar one per ping), so a fault on one
//! sensor never changes another's numbers.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::clock::{SensorClock, utc_ns};
use crate::geo::GridMap;
use crate::mission::{TrueState, ned_to_enu, rotation_zyx, wrap_2pi};
use crate::samples::{DvlSample, InsSample, PpsEdge, SonarBeam, SonarPing, Stamp};
use crate::scenario::{DvlConfig, InsConfig, SonarConfig};
use crate::truth::{BeamTruth, InsTruth, Outlier, PingTruth};
use crate::world::{Surface, Vec3, World};

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Host receive stamp: measurement time plus latency (never negative), on the host clock.
pub fn stamp(
    rng: &mut ChaCha8Rng,
    start: i64,
    t: f64,
    sensor: &SensorClock,
    host: &SensorClock,
) -> Stamp {
    let latency = (sensor.latency_s + sensor.latency_jitter_s * normal(rng)).max(0.0);
    Stamp {
        utc_ns: utc_ns(start, t),
        sensor_ns: sensor.read_ns(start, t),
        host_ns: host.read_ns(start, t + latency),
        host_mono_ns: host.read_mono_ns(t + latency),
    }
}

/// The multibeam: fixed geometry plus noise and outlier rates.
#[derive(Debug, Clone)]
pub struct Multibeam {
    cfg: SonarConfig,
    /// Sonar to vehicle rotation.
    mount: nalgebra::Matrix3<f64>,
    lever: Vec3,
    angles: Vec<f64>,
    seed: u64,
}

impl Multibeam {
    pub fn new(cfg: &SonarConfig, seed: u64) -> Self {
        let [r, p, y] = cfg.mount_rpy_deg;
        let n = usize::from(cfg.beams);
        let swath = cfg.swath_deg.to_radians();
        let angles = (0..n).map(|i| -swath / 2.0 + swath * (i as f64 + 0.5) / n as f64).collect();
        Self {
            cfg: cfg.clone(),
            mount: rotation_zyx(y.to_radians(), p.to_radians(), r.to_radians()),
            lever: Vec3::from(cfg.lever_arm_m),
            angles,
            seed,
        }
    }

    /// Beam angles, radians, port (negative) to starboard.
    pub fn angles(&self) -> &[f64] {
        &self.angles
    }

    /// Sonar position in the mission frame at a true vehicle state.
    pub fn position(&self, st: &TrueState) -> Vec3 {
        st.pos + ned_to_enu(&(st.body_to_ned() * self.lever))
    }

    /// One ping at the true state `st`: the sonar's report and the truth behind it.
    pub fn ping(
        &self,
        world: &World,
        ping: u32,
        st: &TrueState,
        stamp: Stamp,
        grid: &GridMap,
    ) -> (SonarPing, PingTruth) {
        let c = &self.cfg;
        let mut rng = ChaCha8Rng::from_seed(seed_bytes(self.seed));
        rng.set_stream(u64::from(ping));
        let r_ns = st.body_to_ned() * self.mount;
        let origin = self.position(st);
        let c_true = c.sound_speed_mps;
        let c_rep = c.reported_sound_speed_mps.unwrap_or(c_true);
        let half_bw = c.beam_width_deg.to_radians() / 2.0;
        let max_angle = c.swath_deg.to_radians() / 2.0;
        let nadir = c.nadir_half_angle_deg.to_radians();
        let mut beams = Vec::with_capacity(self.angles.len());
        let mut truth = Vec::with_capacity(self.angles.len());
        for (i, &theta) in self.angles.iter().enumerate() {
            let beam = i as u16;
            let d_sonar = Vec3::new(0.0, theta.sin(), theta.cos());
            let d = ned_to_enu(&(r_ns * d_sonar));
            // Always draw the same number of values per beam so one beam's
            // outcome never shifts the noise of the next.
            let u_nadir: f64 = rng.r#gen();
            let u_kind: f64 = rng.r#gen();
            let u_val: f64 = rng.r#gen();
            let u_flag: f64 = rng.r#gen();
            let u_int: f64 = rng.r#gen();
            let z_noise = normal(&mut rng);
            let hit = world.cast(&origin, &d, 0.0, c.max_range_m * 1.5);
            let rel = (theta / max_angle).abs();
            let sigma_range =
                c.range_noise_nadir_m + (c.range_noise_outer_m - c.range_noise_nadir_m) * rel * rel;
            let mut bt = BeamTruth {
                beam,
                surface: None,
                point_utm: [f64::NAN; 3],
                true_range: f64::NAN,
                measured_range: f64::NAN,
                outlier: Outlier::None,
            };
            let mut b = SonarBeam {
                beam,
                rx_angle: theta as f32,
                detection_sample: None,
                twtt_s: None,
                quality: 0,
                uncertainty: 0.0,
                intensity: 0.0,
            };
            if let Some(h) = hit.filter(|h| h.t >= c.min_range_m && h.t <= c.max_range_m) {
                bt.surface = Some(h.surface);
                let [e, n] = grid.to_utm(h.point.x, h.point.y);
                bt.point_utm = [e, n, -h.point.z];
                bt.true_range = h.t;
                let cos_inc = h.normal.dot(&(-d)).clamp(0.05, 1.0);
                let tan_inc = (1.0 - cos_inc * cos_inc).sqrt() / cos_inc;
                // Leading edge to trailing edge of the footprint on a tilted
                // surface, as a uniform spread around the beam centre.
                let sigma_fp = h.t * half_bw.tan() * tan_inc.min(6.0) / 3f64.sqrt();
                let sigma = (sigma_range * sigma_range + sigma_fp * sigma_fp).sqrt();
                let kind = if theta.abs() <= nadir && u_nadir < c.nadir_rate {
                    Outlier::Nadir
                } else if u_kind < c.spike_rate {
                    Outlier::Spike
                } else if u_kind < c.spike_rate + c.water_column_rate {
                    Outlier::WaterColumn
                } else {
                    Outlier::None
                };
                let range = match kind {
                    Outlier::None => h.t + sigma * z_noise,
                    // Specular return near nadir pulls the detection short.
                    Outlier::Nadir => h.t * (0.55 + 0.37 * u_val),
                    Outlier::Spike => {
                        let off = 0.3 + 1.2 * u_val;
                        // Deep when it fits in the range window, else shallow.
                        if u_int < 0.5 || h.t + off > c.max_range_m { h.t - off } else { h.t + off }
                    }
                    Outlier::WaterColumn => c.min_range_m + (0.85 * h.t - c.min_range_m) * u_val,
                }
                .clamp(c.min_range_m, c.max_range_m);
                let poor = if kind == Outlier::None {
                    u_flag < c.good_flagged_rate
                } else {
                    u_flag < c.outlier_flagged_rate
                };
                let twtt = 2.0 * range / c_true;
                let strength = match h.surface {
                    Surface::Seabed => 1.0,
                    Surface::Wreck(_) => 3.0,
                };
                bt.outlier = kind;
                bt.measured_range = range;
                b.twtt_s = Some(twtt);
                b.detection_sample = Some((twtt * c.sample_rate_hz) as f32);
                b.quality = if poor { 1 } else { 3 };
                b.uncertainty = sigma as f32;
                b.intensity = (strength * cos_inc * cos_inc / (range * range)
                    * (0.8 + 0.4 * u_int)
                    * 1e4) as f32;
            }
            beams.push(b);
            truth.push(bt);
        }
        (
            SonarPing {
                ping,
                stamp,
                sound_speed: c_rep,
                sample_rate: c.sample_rate_hz,
                beam_width: c.beam_width_deg.to_radians() as f32,
                min_range: c.min_range_m as f32,
                max_range: c.max_range_m as f32,
                beams,
            },
            PingTruth {
                ping,
                utc_ns: stamp.utc_ns,
                sonar_utm: {
                    let [e, n] = grid.to_utm(origin.x, origin.y);
                    [e, n, -origin.z]
                },
                beams: truth,
            },
        )
    }
}

/// 32 seed bytes from a 64-bit seed (ChaCha keys are 256 bits).
pub fn seed_bytes(seed: u64) -> [u8; 32] {
    let mut out = [0u8; 32];
    let mut x = seed;
    for chunk in out.chunks_mut(8) {
        x = crate::splitmix64(x);
        chunk.copy_from_slice(&x.to_le_bytes());
    }
    out
}

/// Everything needed to turn true states into INS outputs.
pub struct InsModel<'a> {
    pub cfg: &'a InsConfig,
    pub zone: u8,
    pub north: bool,
    pub grid: GridMap,
}

impl InsModel<'_> {
    /// The INS output at `st`: navigated = true + drift + noise.
    pub fn sample(
        &self,
        rng: &mut ChaCha8Rng,
        st: &TrueState,
        stamp: Stamp,
    ) -> (InsSample, InsTruth) {
        let c = self.cfg;
        let e_noise = [c.position_noise_m * normal(rng), c.position_noise_m * normal(rng)];
        let nav_x = st.pos.x + st.drift[0] + e_noise[0];
        let nav_y = st.pos.y + st.drift[1] + e_noise[1];
        let depth = -st.pos.z + c.depth_noise_m * normal(rng);
        let rp = c.roll_pitch_noise_deg.to_radians();
        let roll = st.roll + rp * normal(rng);
        let pitch = st.pitch + rp * normal(rng);
        let heading = wrap_2pi(
            st.heading
                + c.heading_bias_deg.to_radians()
                + c.heading_noise_deg.to_radians() * normal(rng),
        );
        let [easting, northing] = self.grid.to_utm(nav_x, nav_y);
        let (lat, lon) = crate::geo::from_utm(easting, northing, self.zone, self.north);
        let vel = [st.vel.x, st.vel.y, st.vel.z];
        (
            InsSample {
                stamp,
                lat_deg: lat,
                lon_deg: lon,
                easting,
                northing,
                depth,
                roll,
                pitch,
                heading,
                vel_enu: vel,
            },
            InsTruth {
                utc_ns: stamp.utc_ns,
                error_east: nav_x - st.pos.x,
                error_north: nav_y - st.pos.y,
                error_depth: depth + st.pos.z,
                error_heading: crate::mission::wrap_pi(heading - st.heading),
            },
        )
    }
}

/// Janus-beam DVL.
pub fn dvl_sample(
    cfg: &DvlConfig,
    world: &World,
    rng: &mut ChaCha8Rng,
    st: &TrueState,
    stamp: Stamp,
    ensemble: u32,
) -> DvlSample {
    let r = st.body_to_ned();
    let b = cfg.beam_angle_deg.to_radians();
    let mut beam_range = [None; 4];
    for (i, slot) in beam_range.iter_mut().enumerate() {
        let az = (45.0 + 90.0 * i as f64).to_radians();
        let d_body = Vec3::new(az.cos() * b.sin(), az.sin() * b.sin(), b.cos());
        let d = ned_to_enu(&(r * d_body));
        let noise = cfg.range_noise_m * normal(rng);
        if let Some(h) = world.cast(&st.pos, &d, 0.0, cfg.max_range_m) {
            *slot = Some(h.t * b.cos() + noise);
        }
    }
    let valid: Vec<f64> = beam_range.iter().flatten().copied().collect();
    let altitude = (!valid.is_empty()).then(|| valid.iter().sum::<f64>() / valid.len() as f64);
    let v_ned = Vec3::new(st.vel.y, st.vel.x, -st.vel.z);
    let v_body = r.transpose() * v_ned;
    let sv = cfg.velocity_noise_mps;
    DvlSample {
        stamp,
        ensemble,
        altitude,
        beam_range,
        vel_body: [
            v_body.x + sv * normal(rng),
            v_body.y + sv * normal(rng),
            v_body.z + sv * normal(rng),
        ],
    }
}

/// PPS edge at the UTC second `utc_second` (mission time `t`), time-stamped by the host.
pub fn pps_edge(
    rng: &mut ChaCha8Rng,
    host: &SensorClock,
    start: i64,
    t: f64,
    jitter_s: f64,
    sequence: u32,
    utc_second: i64,
) -> PpsEdge {
    let j = jitter_s * normal(rng);
    PpsEdge {
        sequence,
        utc_second,
        host_ns: host.read_ns(start, t + j.abs()),
        host_mono_ns: host.read_mono_ns(t + j.abs()),
    }
}

/// Fresh generator for a named purpose.
pub fn rng_for(seed: u64, purpose: &str) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(crate::derive_seed(seed, purpose))
}

/// Random garbage bytes (the one place that needs plain uniform bytes).
pub fn garbage(rng: &mut ChaCha8Rng, n: usize) -> Vec<u8> {
    (0..n).map(|_| rng.r#gen::<u8>()).collect()
}
