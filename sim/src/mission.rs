//! The mission plan and the vehicle's true and navigated trajectory.
//!
//! The vehicle steers on its own navigation, so the *navigated* horizontal
//! track is the plan, and the *true* track is the plan minus the INS drift
//! (random walk plus a current-induced bias). Depth follows the DVL altitude
//! over seabed and wreck with a first-order lag, plus an oscillation near the
//! wreck, which gives the altitude swings seen over real wrecks.
//!
//! Vehicle frame: x forward, y starboard, z down. Attitude is roll (about x,
//! starboard down positive), pitch (about y, bow up positive), heading
//! (clockwise from true north), applied z-y-x from vehicle to north-east-down.

use nalgebra::Matrix3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::scenario::Scenario;
use crate::world::{Vec3, World};

/// Time step of the precomputed trajectory, seconds.
pub const TRAJECTORY_DT: f64 = 0.01;

/// Correlation time of the INS drift velocity, seconds.
pub const DRIFT_CORRELATION_S: f64 = 30.0;

/// One step of the plan, before depth and attitude.
#[derive(Debug, Clone, Copy)]
struct PlanPoint {
    plan: [f64; 2],
    course: f64,
    line: Option<u32>,
    drift: [f64; 2],
}

/// A planned survey line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Index in flown order (before skipping).
    pub index: u32,
    pub start: [f64; 2],
    pub end: [f64; 2],
    /// Direction of travel, radians clockwise from north.
    pub heading: f64,
}

/// The vehicle's true state at one instant, in the mission frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueState {
    /// Mission time, seconds.
    pub t: f64,
    /// Vehicle reference point, mission frame (east, north, up).
    pub pos: Vec3,
    /// Ground velocity, mission frame, m/s.
    pub vel: Vec3,
    pub roll: f64,
    pub pitch: f64,
    /// Radians clockwise from north, unwrapped (continuous; may leave 0..2π).
    pub heading: f64,
    /// Navigated minus true horizontal position (the INS drift), metres east, north.
    pub drift: [f64; 2],
    /// Survey line being flown (flown-order index), or `None` in a turn.
    pub line: Option<u32>,
}

impl TrueState {
    /// Rotation from the vehicle frame (x fwd, y stbd, z down) to north-east-down.
    pub fn body_to_ned(&self) -> Matrix3<f64> {
        rotation_zyx(self.heading, self.pitch, self.roll)
    }

    /// Altitude-free position in UTM-friendly terms: depth positive down.
    pub fn depth(&self) -> f64 {
        -self.pos.z
    }
}

/// z-y-x (yaw, pitch, roll) rotation.
pub fn rotation_zyx(yaw: f64, pitch: f64, roll: f64) -> Matrix3<f64> {
    let (sy, cy) = yaw.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sr, cr) = roll.sin_cos();
    Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

/// North-east-down to the mission frame (east, north, up).
pub fn ned_to_enu(v: &Vec3) -> Vec3 {
    Vec3::new(v.y, v.x, -v.z)
}

/// The flown lines, in order, with skipped lines removed.
pub fn plan_lines(s: &Scenario) -> Vec<Line> {
    let m = &s.mission;
    let centre =
        [s.wreck.east_m + m.centre_offset_east_m, s.wreck.north_m + m.centre_offset_north_m];
    let half = m.line_length_m / 2.0 + m.run_in_m;
    let n = m.lines_per_direction;
    let mut lines = Vec::new();
    let sets: &[f64] = if m.crosshatch { &[0.0, 90.0] } else { &[0.0] };
    let mut index = 0;
    for &turn in sets {
        let h = (m.line_heading_deg + turn).to_radians();
        let along = [h.sin(), h.cos()];
        let across = [along[1], -along[0]];
        for k in 0..n {
            let off = (f64::from(k) - f64::from(n - 1) / 2.0) * m.line_spacing_m;
            let c = [centre[0] + across[0] * off, centre[1] + across[1] * off];
            let a = [c[0] - along[0] * half, c[1] - along[1] * half];
            let b = [c[0] + along[0] * half, c[1] + along[1] * half];
            let (start, end, heading) =
                if k % 2 == 0 { (a, b, h) } else { (b, a, h + std::f64::consts::PI) };
            if !m.skip_lines.contains(&index) {
                lines.push(Line { index, start, end, heading });
            }
            index += 1;
        }
    }
    lines
}

/// The whole planned track as a dense horizontal polyline (mission frame,
/// 5 cm apart): the flown lines and the turns between them, as the
/// trajectory follows them before drift.
pub fn planned_track(s: &Scenario) -> Vec<[f64; 2]> {
    Path::new(&plan_lines(s)).pts
}

/// A dense horizontal polyline of the whole planned track.
struct Path {
    pts: Vec<[f64; 2]>,
    /// Cumulative arc length at each point.
    s: Vec<f64>,
    line: Vec<Option<u32>>,
}

impl Path {
    fn new(lines: &[Line]) -> Self {
        let mut p = Path { pts: Vec::new(), s: Vec::new(), line: Vec::new() };
        const STEP: f64 = 0.05;
        for (i, l) in lines.iter().enumerate() {
            if i > 0 {
                let prev = &lines[i - 1];
                let (p0, p1) = (prev.end, l.start);
                let d0 = [prev.heading.sin(), prev.heading.cos()];
                let d1 = [l.heading.sin(), l.heading.cos()];
                let chord = ((p1[0] - p0[0]).powi(2) + (p1[1] - p0[1]).powi(2)).sqrt();
                let m = chord.max(4.0) * 2.5;
                let n = ((chord + m) / STEP).ceil().max(2.0) as usize;
                for j in 1..n {
                    let u = j as f64 / n as f64;
                    let (h00, h10, h01, h11) = (
                        2.0 * u.powi(3) - 3.0 * u * u + 1.0,
                        u.powi(3) - 2.0 * u * u + u,
                        -2.0 * u.powi(3) + 3.0 * u * u,
                        u.powi(3) - u * u,
                    );
                    let q = [
                        h00 * p0[0] + h10 * m * d0[0] + h01 * p1[0] + h11 * m * d1[0],
                        h00 * p0[1] + h10 * m * d0[1] + h01 * p1[1] + h11 * m * d1[1],
                    ];
                    p.push(q, None);
                }
            }
            let len = ((l.end[0] - l.start[0]).powi(2) + (l.end[1] - l.start[1]).powi(2)).sqrt();
            let n = (len / STEP).ceil().max(1.0) as usize;
            for j in 0..=n {
                let u = j as f64 / n as f64;
                let q = [
                    l.start[0] + u * (l.end[0] - l.start[0]),
                    l.start[1] + u * (l.end[1] - l.start[1]),
                ];
                p.push(q, Some(l.index));
            }
        }
        p
    }

    fn push(&mut self, q: [f64; 2], line: Option<u32>) {
        let s = match (self.pts.last(), self.s.last()) {
            (Some(last), Some(s)) => {
                s + ((q[0] - last[0]).powi(2) + (q[1] - last[1]).powi(2)).sqrt()
            }
            _ => 0.0,
        };
        if self.s.last().is_some_and(|&prev| s - prev < 1e-9) {
            return;
        }
        self.pts.push(q);
        self.s.push(s);
        self.line.push(line);
    }

    fn length(&self) -> f64 {
        self.s.last().copied().unwrap_or(0.0)
    }

    /// Position, course (radians clockwise from north) and line at arc length `s`.
    fn at(&self, s: f64) -> ([f64; 2], f64, Option<u32>) {
        let n = self.pts.len();
        if n < 2 {
            return (self.pts.first().copied().unwrap_or([0.0, 0.0]), 0.0, None);
        }
        let i = match self.s.binary_search_by(|v| v.total_cmp(&s)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        };
        let (a, b) = (self.pts[i], self.pts[i + 1]);
        let u = ((s - self.s[i]) / (self.s[i + 1] - self.s[i])).clamp(0.0, 1.0);
        let q = [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])];
        let course = (b[0] - a[0]).atan2(b[1] - a[1]);
        (q, course, self.line[i])
    }
}

/// The whole true trajectory, sampled every [`TRAJECTORY_DT`].
#[derive(Debug, Clone)]
pub struct Trajectory {
    states: Vec<TrueState>,
    pub lines: Vec<Line>,
}

impl Trajectory {
    pub fn new(s: &Scenario, world: &World) -> Self {
        let lines = plan_lines(s);
        let path = Path::new(&lines);
        let m = &s.mission;
        let mut duration = path.length() / m.speed_mps;
        if let Some(max) = s.max_duration_s {
            duration = duration.min(max);
        }
        let n = (duration / TRAJECTORY_DT).floor() as usize + 1;
        let mut rng = ChaCha8Rng::seed_from_u64(crate::derive_seed(s.seed, "ins-drift"));
        let wreck_centre = [s.wreck.east_m, s.wreck.north_m];
        let ins = &s.ins;
        let g = 9.81;
        // The drift wanders as an integrated Gauss-Markov velocity: smooth
        // (the vehicle does not jitter), and over minutes a random walk of
        // `position_random_walk` m/sqrt(s) per axis (sigma_v = q / sqrt(2 tau)).
        let tau = DRIFT_CORRELATION_S;
        let sigma_v = ins.position_random_walk / (2.0 * tau).sqrt();
        let phi = (-TRAJECTORY_DT / tau).exp();
        let kick = sigma_v * (1.0 - phi * phi).sqrt();
        let mut drift_vel = [0.0f64; 2];
        let mut walk = [0.0f64; 2];
        let mut raw: Vec<PlanPoint> = Vec::with_capacity(n);
        for k in 0..n {
            let t = k as f64 * TRAJECTORY_DT;
            let (plan, course, line) = path.at(t * m.speed_mps);
            if k > 0 {
                for (w, v) in walk.iter_mut().zip(&mut drift_vel) {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    *v = phi * *v + kick * z;
                    *w += *v * TRAJECTORY_DT;
                }
            }
            let drift =
                [ins.current_bias_mps[0] * t + walk[0], ins.current_bias_mps[1] * t + walk[1]];
            raw.push(PlanPoint { plan, course, line, drift });
        }
        // Depth: first-order lag towards "altitude above what the DVL sees".
        let mut states = Vec::with_capacity(n);
        let alpha = if m.follow_time_constant_s > 0.0 {
            1.0 - (-TRAJECTORY_DT / m.follow_time_constant_s).exp()
        } else {
            1.0
        };
        let mut z = f64::NAN;
        let mut course_prev = f64::NAN;
        let mut courses = Vec::with_capacity(n);
        for (k, &PlanPoint { plan, course, line, drift }) in raw.iter().enumerate() {
            let t = k as f64 * TRAJECTORY_DT;
            let x = plan[0] - drift[0];
            let y = plan[1] - drift[1];
            let target = world.top_height(x, y) + m.altitude_m;
            z = if z.is_nan() { target } else { z + alpha * (target - z) };
            let dw = ((x - wreck_centre[0]).powi(2) + (y - wreck_centre[1]).powi(2)).sqrt();
            let near = (-(dw / 12.0).powi(2)).exp();
            let wobble =
                m.wobble_amplitude_m * near * (std::f64::consts::TAU * t / m.wobble_period_s).sin();
            let c = if course_prev.is_nan() {
                course
            } else {
                course_prev + wrap_pi(course - course_prev)
            };
            course_prev = c;
            courses.push(c);
            states.push(TrueState {
                t,
                pos: Vec3::new(x, y, z + wobble),
                vel: Vec3::zeros(),
                roll: 0.0,
                pitch: 0.0,
                heading: c,
                drift,
                line,
            });
        }
        // Velocities, attitude from the motion, crab into the current.
        let len = states.len();
        let current = s.ins.water_current_mps;
        for k in 0..len {
            let (ka, kb) = (k.saturating_sub(1), (k + 1).min(len - 1));
            let (a, b) = (states[ka], states[kb]);
            let dt = (b.t - a.t).max(TRAJECTORY_DT);
            let vel = (b.pos - a.pos) / dt;
            let course_rate = (courses[kb] - courses[ka]) / dt;
            let st = &mut states[k];
            st.vel = vel;
            let t = st.t;
            let vh = (vel.x * vel.x + vel.y * vel.y).sqrt().max(0.1);
            // Speed through the water: ground velocity minus the current.
            let through = [vel.x - current[0], vel.y - current[1]];
            let crab = if vh > 0.2 {
                wrap_pi(through[0].atan2(through[1]) - vel.x.atan2(vel.y))
            } else {
                0.0
            };
            st.heading += crab;
            st.pitch = vel.z.atan2(vh) + 0.4f64.to_radians() * (0.9 * t).sin();
            st.roll = (vh * course_rate / g).atan() + 0.7f64.to_radians() * (1.1 * t + 0.3).sin();
        }
        Self { states, lines }
    }

    pub fn duration(&self) -> f64 {
        self.states.last().map_or(0.0, |s| s.t)
    }

    pub fn states(&self) -> &[TrueState] {
        &self.states
    }

    /// True state at mission time `t` (linear between samples, clamped at the ends).
    pub fn at(&self, t: f64) -> TrueState {
        let n = self.states.len();
        let f = (t / TRAJECTORY_DT).max(0.0);
        let i = (f.floor() as usize).min(n.saturating_sub(2));
        let (Some(a), Some(b)) = (self.states.get(i), self.states.get(i + 1)) else {
            return self.states.first().copied().unwrap_or(TrueState {
                t,
                pos: Vec3::zeros(),
                vel: Vec3::zeros(),
                roll: 0.0,
                pitch: 0.0,
                heading: 0.0,
                drift: [0.0, 0.0],
                line: None,
            });
        };
        let u = (f - i as f64).clamp(0.0, 1.0);
        let lerp = |x: f64, y: f64| x + u * (y - x);
        TrueState {
            t,
            pos: a.pos + (b.pos - a.pos) * u,
            vel: a.vel + (b.vel - a.vel) * u,
            roll: lerp(a.roll, b.roll),
            pitch: lerp(a.pitch, b.pitch),
            heading: lerp(a.heading, b.heading),
            drift: [lerp(a.drift[0], b.drift[0]), lerp(a.drift[1], b.drift[1])],
            line: if u < 0.5 { a.line } else { b.line },
        }
    }
}

/// Wraps an angle to (-π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let r = a.rem_euclid(tau);
    if r > std::f64::consts::PI { r - tau } else { r }
}

/// Wraps an angle to [0, 2π).
pub fn wrap_2pi(a: f64) -> f64 {
    a.rem_euclid(std::f64::consts::TAU)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_x_at_heading_east_points_east() {
        let r = rotation_zyx(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        let v = ned_to_enu(&(r * Vec3::new(1.0, 0.0, 0.0)));
        assert!((v - Vec3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        // Starboard of a vehicle heading east is south.
        let s = ned_to_enu(&(r * Vec3::new(0.0, 1.0, 0.0)));
        assert!((s - Vec3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn positive_roll_puts_starboard_down() {
        let r = rotation_zyx(0.0, 0.0, 0.1);
        let s = r * Vec3::new(0.0, 1.0, 0.0);
        assert!(s.z > 0.0, "{s}");
        let p = rotation_zyx(0.0, 0.1, 0.0) * Vec3::new(1.0, 0.0, 0.0);
        assert!(p.z < 0.0, "bow up: {p}");
    }

    #[test]
    fn crosshatch_lines_alternate_and_skip() {
        let mut s = Scenario::default();
        let lines = plan_lines(&s);
        assert_eq!(lines.len(), 8);
        assert!(
            (wrap_pi(lines[1].heading - lines[0].heading).abs() - std::f64::consts::PI).abs()
                < 1e-12
        );
        s.mission.skip_lines = vec![1, 3, 5, 7];
        assert_eq!(plan_lines(&s).iter().map(|l| l.index).collect::<Vec<_>>(), [0, 2, 4, 6]);
    }
}
