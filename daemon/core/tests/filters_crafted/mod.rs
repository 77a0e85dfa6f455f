//! Crafted MB2250 swaths with ground truth, until the simulator exists.
//!
//! A Gavia runs one survey line north at 1.5 m/s, pinging at 20 Hz (7.5 cm
//! between pings), over a seabed at ~60 m with a cross and along slope and
//! sand ripples (4 cm, 0.8 m wavelength). Half way along lies a wreck: a
//! box (2.4 m × 8 m, 3.5 m proud, flat top, vertical walls, sharp corners)
//! and beside it a cylinder lying along track (radius 2.4 m, 4.7 m proud).
//! The vehicle follows the bottom at 6 m and climbs 2.5 m over the wreck,
//! with a 0.8 m wobble and ±2° roll: its altitude above the seabed swings
//! between about 5 and 9.5 m, above the wreck tops down to about 3 m.
//!
//! The MB2250: 512 beams evenly over ±60°, 10 m maximum range (beams
//! further out report no detection, quality 0), range noise
//! σ = 6 mm + 0.4 % × range × tan²(angle). Quality 3 on detections, 1
//! (colinearity failed) on 0.1 % of the good ones, as the simulator does.
//!
//! Injected outliers (the truth says which), none of which the sonar marks:
//! - spikes: 0.4 % of beams, range off by ±0.5 … 3 m;
//! - water-column echoes: 0.3 % of beams, at a uniform range between 0.5 m
//!   and 0.5 m short of the seabed, 30 % of them as a fish-like group of
//!   2-3 neighbouring beams at nearly the same range;
//! - nadir artefacts: in 25 % of pings, a burst of 2-6 neighbouring beams
//!   within 2° of nadir, 0.3 … 1.5 m short of the seabed (a common offset,
//!   2 cm scatter).

#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use seafuse_core::filters::Truth;
use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};

pub const BEAMS: usize = 512;
pub const MAX_RANGE_M: f64 = 10.0;
pub const PING_SPACING_M: f64 = 0.075;

/// Truth for one swath, indexed like its soundings.
pub struct SwathTruth {
    pub truth: Vec<Truth>,
    /// The true return is on the wreck (not the seabed).
    pub on_wreck: Vec<bool>,
}

fn seabed(x: f64, y: f64) -> f64 {
    use std::f64::consts::TAU;
    60.0 + 0.08 * x
        + 0.03 * y
        + 0.04 * (TAU * y / 0.8 + 0.5 * x).sin()
        + 0.02 * (TAU * x / 1.7).sin()
}

const BOX_X: (f64, f64) = (-3.0, -0.6);
const BOX_Y: (f64, f64) = (16.0, 24.0);
const CYL_X: f64 = 3.0;
const CYL_Y: (f64, f64) = (18.0, 29.0);
const CYL_R: f64 = 2.4;
const TRACK_M: f64 = 45.0;

fn box_top() -> f64 {
    seabed(-1.8, 20.0) - 3.5
}

fn cyl_centre_depth() -> f64 {
    seabed(CYL_X, 23.5) - CYL_R + 0.1
}

fn smoothstep(a: f64, b: f64, t: f64) -> f64 {
    let u = ((t - a) / (b - a)).clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// Ray (origin x, depth; direction sin, cos) against the wreck in the
/// plane at northing `y`: the nearest positive hit distance.
fn wreck_hit(ox: f64, od: f64, dx: f64, dd: f64, y: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    let mut keep = |t: f64| {
        if t > 1e-6 && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    if (BOX_Y.0..=BOX_Y.1).contains(&y) {
        // Slabs: x in BOX_X, depth in [top, top + 10] (the bottom is buried).
        let (top, bottom) = (box_top(), box_top() + 10.0);
        let slab = |o: f64, d: f64, lo: f64, hi: f64| {
            if d.abs() < 1e-12 {
                if (lo..=hi).contains(&o) {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (1.0, -1.0)
                }
            } else {
                let (a, b) = ((lo - o) / d, (hi - o) / d);
                (a.min(b), a.max(b))
            }
        };
        let (x0, x1) = slab(ox, dx, BOX_X.0, BOX_X.1);
        let (d0, d1) = slab(od, dd, top, bottom);
        let (t0, t1) = (x0.max(d0), x1.min(d1));
        if t0 <= t1 {
            keep(t0);
        }
    }
    if (CYL_Y.0..=CYL_Y.1).contains(&y) {
        let (cx, cd) = (ox - CYL_X, od - cyl_centre_depth());
        let b = cx * dx + cd * dd;
        let c = cx * cx + cd * cd - CYL_R * CYL_R;
        let disc = b * b - c;
        if disc >= 0.0 {
            keep(-b - disc.sqrt());
        }
    }
    best
}

/// Distance along the ray to the seabed.
fn seabed_hit(ox: f64, od: f64, dx: f64, dd: f64, y: f64) -> Option<f64> {
    let g = |t: f64| od + t * dd - seabed(ox + t * dx, y);
    // Start near the hit on a flat seabed (ripples and slope are gentle).
    let flat = (seabed(ox, y) - od) / dd.max(1e-3);
    let mut lo = (0.8 * flat).max(0.0);
    if g(lo) >= 0.0 {
        lo = 0.0;
    }
    let mut hi = lo + 0.25;
    while g(hi) < 0.0 {
        lo = hi;
        hi += 0.25;
        if hi > 2.0 * MAX_RANGE_M {
            return None;
        }
    }
    // Illinois (regula falsi with halving): converges in a few steps.
    let (mut glo, mut ghi) = (g(lo), g(hi));
    let mut side = 0;
    for _ in 0..40 {
        let t = (lo * ghi - hi * glo) / (ghi - glo);
        let gt = g(t);
        if gt.abs() < 1e-7 || hi - lo < 1e-7 {
            return Some(t);
        }
        if gt < 0.0 {
            (lo, glo) = (t, gt);
            if side == -1 {
                ghi *= 0.5;
            }
            side = -1;
        } else {
            (hi, ghi) = (t, gt);
            if side == 1 {
                glo *= 0.5;
            }
            side = 1;
        }
    }
    Some(0.5 * (lo + hi))
}

#[derive(Clone, Copy, PartialEq)]
enum Inject {
    None,
    Spike,
    WaterColumn,
    Nadir,
}

/// One survey line of `pings` pings (at most 600, the line is 45 m) with
/// its truth. Same seed, same swaths.
pub fn survey_line(seed: u64, pings: usize) -> Vec<(Swath, SwathTruth)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let pings = pings.min((TRACK_M / PING_SPACING_M) as usize);
    let mut out = Vec::with_capacity(pings);
    for p in 0..pings {
        let y = p as f64 * PING_SPACING_M;
        let t = p as f64 / 20.0;
        let climb = smoothstep(12.0, 16.0, y) * (1.0 - smoothstep(29.0, 33.0, y));
        let xv = 0.2 * (y / 7.0).sin();
        let dv = seabed(xv, y) - 6.0 - 2.5 * climb + 0.8 * (std::f64::consts::TAU * y / 11.0).sin();
        let roll = 2f64.to_radians() * (std::f64::consts::TAU * t / 4.0).sin();

        // Which beams get which outlier.
        let mut inject = [Inject::None; BEAMS];
        let mut b = 0;
        while b < BEAMS {
            let u: f64 = rng.r#gen();
            if u < 0.004 {
                inject[b] = Inject::Spike;
            } else if u < 0.007 {
                let group = if rng.gen_bool(0.3) { rng.gen_range(2..=3) } else { 1 };
                inject[b..(b + group).min(BEAMS)].iter_mut().for_each(|i| *i = Inject::WaterColumn);
                b += group;
                continue;
            }
            b += 1;
        }
        if rng.gen_bool(0.25) {
            let per_deg = (BEAMS - 1) as f64 / 120.0;
            let half = (2.0 * per_deg) as usize;
            let len = rng.gen_range(2..=6);
            let start = rng.gen_range(BEAMS / 2 - half..BEAMS / 2 + half - len);
            inject[start..start + len].iter_mut().for_each(|i| *i = Inject::Nadir);
        }
        let nadir_offset = rng.gen_range(0.3..1.5);
        let mut group_range: Option<f64> = None;

        let mut soundings = Vec::with_capacity(BEAMS);
        let mut truth = Vec::with_capacity(BEAMS);
        let mut on_wreck = Vec::with_capacity(BEAMS);
        for (beam, &inj) in inject.iter().enumerate() {
            let theta = (-60.0 + 120.0 * beam as f64 / (BEAMS - 1) as f64).to_radians();
            let phi = theta + roll;
            let (dx, dd) = (phi.sin(), phi.cos());
            let bed = seabed_hit(xv, dv, dx, dd, y);
            let wreck = wreck_hit(xv, dv, dx, dd, y);
            let (r_true, hit_wreck) = match (bed, wreck) {
                (Some(a), Some(w)) if w < a => (w, true),
                (Some(a), _) => (a, false),
                (None, Some(w)) => (w, true),
                (None, None) => (f64::INFINITY, false),
            };
            let sigma = 0.006 + 0.004 * r_true.min(MAX_RANGE_M) * theta.tan().powi(2);
            let mut kind = Truth::Good;
            let mut range = r_true + sigma * unit.sample(&mut rng);
            if r_true <= MAX_RANGE_M {
                match inj {
                    Inject::Spike => {
                        let mut dr =
                            rng.gen_range(0.5..3.0) * if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
                        if r_true + dr > MAX_RANGE_M || r_true + dr < 0.3 {
                            dr = -dr;
                        }
                        range = (r_true + dr).clamp(0.3, MAX_RANGE_M);
                        kind = Truth::Spike;
                    }
                    Inject::WaterColumn if r_true > 1.2 => {
                        range = match group_range {
                            Some(g) if g < r_true - 0.5 => g + 0.05 * unit.sample(&mut rng),
                            _ => rng.gen_range(0.5..r_true - 0.5),
                        };
                        group_range = Some(range);
                        kind = Truth::WaterColumn;
                    }
                    Inject::Nadir => {
                        range = r_true - nadir_offset + 0.02 * unit.sample(&mut rng);
                        kind = Truth::Nadir;
                    }
                    _ => {}
                }
            }
            if inj != Inject::WaterColumn {
                group_range = None;
            }
            let detected = r_true <= MAX_RANGE_M;
            if !detected {
                kind = Truth::NoDetection;
            }
            let quality = if !detected {
                0
            } else if kind == Truth::Good && rng.gen_bool(0.001) {
                1
            } else {
                3
            };
            let (range, depth) = if detected { (range, dv + range * dd) } else { (0.0, f64::NAN) };
            soundings.push(Sounding {
                ping: p as u32,
                beam: beam as u16,
                easting: 500_000.0 + xv + range * dx,
                northing: 4_000_000.0 + y,
                depth,
                angle: theta as f32,
                range: range as f32,
                across: (range * dx) as f32,
                along: 0.0,
                below_sonar: (range * dd) as f32,
                quality,
                uncertainty: sigma as f32,
                flags: Flags::default(),
            });
            truth.push(kind);
            on_wreck.push(detected && hit_wreck && kind == Truth::Good);
        }
        let swath = Swath {
            ping: p as u32,
            time_utc_ns: 1_700_000_000_000_000_000 + p as i64 * 50_000_000,
            pose: VehiclePose {
                easting: 500_000.0 + xv,
                northing: 4_000_000.0 + y,
                depth: dv,
                altitude: seabed(xv, y) - dv,
                roll,
                pitch: 0.0,
                heading: 0.0,
            },
            utm_zone: 33,
            soundings,
        };
        out.push((swath, SwathTruth { truth, on_wreck }));
    }
    out
}
