#![allow(dead_code)]

use std::path::PathBuf;

use seafuse_sim::{Sample, Scenario, Simulation};

pub fn scenario_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"))
}

pub fn load(name: &str) -> Scenario {
    Scenario::from_file(&scenario_path(name)).unwrap()
}

/// The nominal scenario cut to `seconds` of mission, over the wreck.
pub fn short(seconds: f64) -> Scenario {
    let mut s = load("nominal");
    // Start on the second line so the first seconds already cross the wreck.
    s.mission.skip_lines = vec![0];
    s.mission.line_length_m = 24.0;
    s.max_duration_s = Some(seconds);
    s.photogrammetry.spacing_m = 0.06;
    s
}

/// FNV-1a over everything observable in the sample stream.
pub struct Fnv(pub u64);

impl Fnv {
    pub fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    pub fn bytes(&mut self, b: &[u8]) {
        for x in b {
            self.0 ^= u64::from(*x);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    pub fn f64(&mut self, v: f64) {
        self.bytes(&v.to_bits().to_le_bytes());
    }
    pub fn i64(&mut self, v: i64) {
        self.bytes(&v.to_le_bytes());
    }
}

pub fn digest(sim: &Simulation) -> (u64, usize) {
    let mut h = Fnv::new();
    let mut n = 0;
    for s in sim.samples() {
        n += 1;
        h.i64(s.host_ns());
        match s {
            Sample::Sonar(p, t) => {
                h.bytes(serde_json::to_string(&*p).unwrap().as_bytes());
                for b in &t.beams {
                    b.point_utm.iter().for_each(|v| h.f64(*v));
                    h.f64(b.measured_range);
                    h.bytes(&[b.outlier.code()]);
                }
            }
            Sample::Ins(a, b) => {
                h.bytes(serde_json::to_string(&a).unwrap().as_bytes());
                h.bytes(serde_json::to_string(&b).unwrap().as_bytes());
            }
            Sample::Dvl(a) => h.bytes(serde_json::to_string(&a).unwrap().as_bytes()),
            Sample::Pps(a) => h.bytes(serde_json::to_string(&a).unwrap().as_bytes()),
            Sample::Event(a) => h.bytes(serde_json::to_string(&a).unwrap().as_bytes()),
        }
    }
    (h.0, n)
}
