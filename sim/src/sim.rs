//! The simulation: scenario in, time-ordered sensor samples and truth out.

use std::collections::BTreeSet;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::SimError;
use crate::clock::SensorClock;
use crate::mission::Trajectory;
use crate::samples::{DvlSample, InsSample, PpsEdge, SonarPing, Stamp, StreamEvent};
use crate::scenario::{Fault, Scenario, SensorId};
use crate::sensors::{self, InsModel, Multibeam};
use crate::truth::{Counts, InsTruth, PingTruth};
use crate::world::{Vec3, World};

/// One thing the host receives, in host-time order.
#[derive(Debug, Clone, PartialEq)]
pub enum Sample {
    /// A ping, with the truth behind every beam.
    Sonar(Box<SonarPing>, Box<PingTruth>),
    Ins(InsSample, InsTruth),
    Dvl(DvlSample),
    Pps(PpsEdge),
    Event(StreamEvent),
}

impl Sample {
    /// Host clock when the sample's first byte arrives, ns.
    pub fn host_ns(&self) -> i64 {
        match self {
            Sample::Sonar(p, _) => p.stamp.host_ns,
            Sample::Ins(s, _) => s.stamp.host_ns,
            Sample::Dvl(s) => s.stamp.host_ns,
            Sample::Pps(e) => e.host_ns,
            Sample::Event(e) => e.host_ns(),
        }
    }

    fn order(&self) -> u8 {
        match self {
            Sample::Event(_) => 0,
            Sample::Pps(_) => 1,
            Sample::Ins(..) => 2,
            Sample::Dvl(_) => 3,
            Sample::Sonar(..) => 4,
        }
    }
}

/// A delivered ping's schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PingSlot {
    ping: u32,
    t: f64,
    stamp: Stamp,
}

/// A prepared simulation. Navigation, PPS and events are computed up front
/// (small); pings are ray-cast on demand, so a long mission streams in
/// constant memory.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub scenario: Scenario,
    pub world: World,
    pub trajectory: Trajectory,
    pub multibeam: Multibeam,
    /// Unix ns of mission time zero.
    pub start_utc_ns: i64,
    pub utm_zone: u8,
    pub north: bool,
    /// UTM easting / northing of the mission frame's origin.
    pub origin_utm: [f64; 2],
    /// Mission frame to UTM grid (convergence and scale included).
    pub grid: crate::geo::GridMap,
    pings: Vec<PingSlot>,
    pings_lost: u64,
    ins: Vec<(InsSample, InsTruth)>,
    dvl: Vec<DvlSample>,
    pps: Vec<PpsEdge>,
    events: Vec<StreamEvent>,
}

fn in_window(t: f64, start: f64, duration: f64) -> bool {
    t >= start && t < start + duration
}

impl Simulation {
    /// Prepares a scenario. A `kind = "cloud"` wreck is read with
    /// [`crate::load_cloud_xyz`]; use [`Simulation::with_cloud`] to supply
    /// points from another loader.
    pub fn new(scenario: Scenario) -> Result<Self, SimError> {
        let cloud = match (&scenario.wreck.kind, &scenario.wreck.cloud_path) {
            (crate::scenario::WreckKind::Cloud, Some(path)) => Some(crate::load_cloud_xyz(path)?),
            _ => None,
        };
        Self::with_cloud(scenario, cloud.as_deref())
    }

    /// Prepares a scenario with the wreck cloud given as points in the wreck's
    /// local frame (x east, y north, z up, seabed near z = 0, centred on the
    /// wreck position).
    pub fn with_cloud(scenario: Scenario, cloud_local: Option<&[Vec3]>) -> Result<Self, SimError> {
        let problems = scenario.validate();
        if !problems.is_empty() {
            return Err(SimError::Invalid { file: scenario.name.clone(), problems });
        }
        let start_utc_ns = crate::geo::parse_utc(&scenario.start_utc).ok_or_else(|| {
            SimError::Invalid { file: scenario.name.clone(), problems: vec!["start_utc".into()] }
        })?;
        let zone = scenario.utm_zone();
        let north = scenario.origin.lat_deg >= 0.0;
        let grid = crate::geo::GridMap::new(scenario.origin.lat_deg, scenario.origin.lon_deg, zone);
        let seabed_probe = crate::world::Seabed::new(
            &scenario.seabed,
            [scenario.wreck.east_m, scenario.wreck.north_m],
        );
        let cloud_mission: Option<Vec<Vec3>> = cloud_local.map(|pts| {
            let g = seabed_probe.mean_height(scenario.wreck.east_m, scenario.wreck.north_m);
            pts.iter()
                .map(|p| {
                    Vec3::new(p.x + scenario.wreck.east_m, p.y + scenario.wreck.north_m, p.z + g)
                })
                .collect()
        });
        let world = World::new(&scenario.seabed, &scenario.wreck, cloud_mission.as_deref());
        let trajectory = Trajectory::new(&scenario, &world);
        let multibeam = Multibeam::new(&scenario.sonar, crate::derive_seed(scenario.seed, "sonar"));
        let mut sim = Self {
            scenario,
            world,
            trajectory,
            multibeam,
            start_utc_ns,
            utm_zone: zone,
            north,
            origin_utm: grid.origin_utm,
            grid,
            pings: Vec::new(),
            pings_lost: 0,
            ins: Vec::new(),
            dvl: Vec::new(),
            pps: Vec::new(),
            events: Vec::new(),
        };
        sim.schedule();
        Ok(sim)
    }

    fn clock(&self, sensor: SensorId) -> SensorClock {
        let c = &self.scenario.clocks;
        let cfg = match sensor {
            SensorId::Sonar => &c.sonar,
            SensorId::Ins => &c.ins,
            SensorId::Dvl => &c.dvl,
            SensorId::Pps => &c.host,
        };
        let steps = self
            .scenario
            .faults
            .iter()
            .filter_map(|f| match f {
                Fault::ClockStep { sensor: s, at_s, step_s } if *s == sensor => {
                    Some((*at_s, *step_s))
                }
                _ => None,
            })
            .collect();
        SensorClock::new(cfg, steps)
    }

    fn dropped(&self, sensor: SensorId, t: f64) -> bool {
        self.scenario.faults.iter().any(|f| match f {
            Fault::Dropout { sensor: s, start_s, duration_s } => {
                *s == sensor && in_window(t, *start_s, *duration_s)
            }
            Fault::PpsLoss { start_s, duration_s } => {
                sensor == SensorId::Pps && in_window(t, *start_s, *duration_s)
            }
            Fault::SonarDisconnect { at_s, duration_s } => {
                sensor == SensorId::Sonar && in_window(t, *at_s, *duration_s)
            }
            _ => false,
        })
    }

    fn schedule(&mut self) {
        let s = &self.scenario;
        let seed = s.seed;
        let duration = self.trajectory.duration();
        let start = self.start_utc_ns;
        let host = self.clock(SensorId::Pps);
        // Sonar.
        let sonar_clock = self.clock(SensorId::Sonar);
        let mut rng = sensors::rng_for(seed, "sonar-latency");
        let period = s.sonar.ping_period_s;
        let mut k: u32 = 0;
        let mut last_host = i64::MIN;
        loop {
            let t = 0.25 + f64::from(k) * period;
            if t > duration {
                break;
            }
            let mut stamp = sensors::stamp(&mut rng, start, t, &sonar_clock, &host);
            // A stream delivers in order even when latency jitters.
            stamp.host_ns = stamp.host_ns.max(last_host.saturating_add(1));
            if self.dropped(SensorId::Sonar, t) {
                self.pings_lost += 1;
            } else {
                last_host = stamp.host_ns;
                self.pings.push(PingSlot { ping: k + 1, t, stamp });
            }
            k += 1;
        }
        // INS.
        let ins_clock = self.clock(SensorId::Ins);
        let mut rng = sensors::rng_for(seed, "ins");
        let model =
            InsModel { cfg: &s.ins, zone: self.utm_zone, north: self.north, grid: self.grid };
        let dt = 1.0 / s.ins.rate_hz;
        let mut k: u64 = 0;
        let mut last_host = i64::MIN;
        loop {
            let t = k as f64 * dt;
            if t > duration {
                break;
            }
            let st = self.trajectory.at(t);
            let mut stamp = sensors::stamp(&mut rng, start, t, &ins_clock, &host);
            stamp.host_ns = stamp.host_ns.max(last_host.saturating_add(1));
            let (sample, truth) = model.sample(&mut rng, &st, stamp);
            if !self.dropped(SensorId::Ins, t) {
                last_host = stamp.host_ns;
                self.ins.push((sample, truth));
            }
            k += 1;
        }
        // DVL.
        let dvl_clock = self.clock(SensorId::Dvl);
        let mut rng = sensors::rng_for(seed, "dvl");
        let dt = 1.0 / s.dvl.rate_hz;
        let mut k: u32 = 0;
        let mut last_host = i64::MIN;
        loop {
            let t = 0.1 + f64::from(k) * dt;
            if t > duration {
                break;
            }
            let st = self.trajectory.at(t);
            let mut stamp = sensors::stamp(&mut rng, start, t, &dvl_clock, &host);
            stamp.host_ns = stamp.host_ns.max(last_host.saturating_add(1));
            let sample = sensors::dvl_sample(&s.dvl, &self.world, &mut rng, &st, stamp, k + 1);
            if !self.dropped(SensorId::Dvl, t) {
                last_host = stamp.host_ns;
                self.dvl.push(sample);
            }
            k += 1;
        }
        // PPS on every whole UTC second.
        if s.pps.enabled {
            let mut rng = sensors::rng_for(seed, "pps");
            let first = start.div_euclid(1_000_000_000) + 1;
            let mut seq = 0u32;
            for sec in first.. {
                let t = (sec * 1_000_000_000 - start) as f64 * 1e-9;
                if t > duration {
                    break;
                }
                // The PPS counter counts every edge, seen or not.
                seq += 1;
                let edge = sensors::pps_edge(&mut rng, &host, start, t, s.pps.jitter_s, seq, sec);
                if !self.dropped(SensorId::Pps, t) {
                    self.pps.push(edge);
                }
            }
        }
        // Stream events.
        let mut rng = sensors::rng_for(seed, "garbage");
        for f in &s.faults {
            match f {
                Fault::Garbage { sensor, at_s, bytes } => self.events.push(StreamEvent::Garbage {
                    sensor: *sensor,
                    host_ns: host.read_ns(start, *at_s),
                    host_mono_ns: host.read_mono_ns(*at_s),
                    bytes: sensors::garbage(&mut rng, *bytes),
                }),
                Fault::SonarDisconnect { at_s, duration_s } => {
                    self.events
                        .push(StreamEvent::SonarDisconnect { host_ns: host.read_ns(start, *at_s) });
                    self.events.push(StreamEvent::SonarReconnect {
                        host_ns: host.read_ns(start, at_s + duration_s),
                    });
                }
                _ => {}
            }
        }
        self.events.sort_by_key(StreamEvent::host_ns);
    }

    /// What `sensor`'s clock reads at the true UTC `utc_ns` (PPS: the host clock).
    pub fn sensor_time_ns(&self, sensor: SensorId, utc_ns: i64) -> i64 {
        let t = (utc_ns - self.start_utc_ns) as f64 * 1e-9;
        self.clock(sensor).read_ns(self.start_utc_ns, t)
    }

    /// Mission duration, seconds.
    pub fn duration(&self) -> f64 {
        self.trajectory.duration()
    }

    /// Number of pings that will be delivered.
    pub fn ping_count(&self) -> usize {
        self.pings.len()
    }

    pub fn pings_lost(&self) -> u64 {
        self.pings_lost
    }

    /// Ray-casts the `i`-th delivered ping.
    pub fn ping(&self, i: usize) -> Option<(SonarPing, PingTruth)> {
        let slot = self.pings.get(i)?;
        let st = self.trajectory.at(slot.t);
        Some(self.multibeam.ping(&self.world, slot.ping, &st, slot.stamp, &self.grid))
    }

    /// The INS drift alone (navigated minus true horizontal position,
    /// without the INS's white noise) at the true UTC `utc_ns`, on the UTM
    /// grid (easting, northing): a sounding navigated with the drift and
    /// nothing else lies at its truth shifted by this.
    pub fn drift_utm(&self, utc_ns: i64) -> [f64; 2] {
        let t = (utc_ns - self.start_utc_ns) as f64 * 1e-9;
        let [x, y] = self.trajectory.at(t).drift;
        let j = &self.grid.jacobian;
        [j[0][0] * x + j[0][1] * y, j[1][0] * x + j[1][1] * y]
    }

    pub fn ins(&self) -> &[(InsSample, InsTruth)] {
        &self.ins
    }

    pub fn dvl(&self) -> &[DvlSample] {
        &self.dvl
    }

    pub fn pps(&self) -> &[PpsEdge] {
        &self.pps
    }

    pub fn events(&self) -> &[StreamEvent] {
        &self.events
    }

    /// Every sample in host-receive order (ties: events, PPS, INS, DVL, sonar).
    pub fn samples(&self) -> Samples<'_> {
        Samples { sim: self, next: [0; 5] }
    }

    /// Counts over the whole run (ray-casts every ping: as costly as a run).
    pub fn counts(&self) -> Counts {
        let mut c = Counts::default();
        let nadir = self.scenario.sonar.nadir_half_angle_deg.to_radians();
        for i in 0..self.pings.len() {
            if let Some((_, t)) = self.ping(i) {
                c.add_ping(&t, nadir, self.multibeam.angles());
            }
        }
        self.fill_nav_counts(&mut c);
        c
    }

    pub(crate) fn fill_nav_counts(&self, c: &mut Counts) {
        c.pings_lost = self.pings_lost;
        c.ins_samples = self.ins.len() as u64;
        c.dvl_samples = self.dvl.len() as u64;
        c.pps_edges = self.pps.len() as u64;
        c.garbage_bytes = self
            .events
            .iter()
            .map(|e| match e {
                StreamEvent::Garbage { bytes, .. } => bytes.len() as u64,
                _ => 0,
            })
            .sum();
    }

    /// The set of survey lines flown (flown-order indices).
    pub fn flown_lines(&self) -> BTreeSet<u32> {
        self.trajectory.lines.iter().map(|l| l.index).collect()
    }

    /// A generator for a named purpose derived from the scenario seed.
    pub fn rng(&self, purpose: &str) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(crate::derive_seed(self.scenario.seed, purpose))
    }
}

/// Merges the five streams by host time.
pub struct Samples<'a> {
    sim: &'a Simulation,
    /// Next index into events, pps, ins, dvl, pings.
    next: [usize; 5],
}

impl Iterator for Samples<'_> {
    type Item = Sample;

    fn next(&mut self) -> Option<Sample> {
        let s = self.sim;
        let heads: [Option<(i64, u8)>; 5] = [
            s.events.get(self.next[0]).map(|e| (e.host_ns(), 0)),
            s.pps.get(self.next[1]).map(|e| (e.host_ns, 1)),
            s.ins.get(self.next[2]).map(|e| (e.0.stamp.host_ns, 2)),
            s.dvl.get(self.next[3]).map(|e| (e.stamp.host_ns, 3)),
            s.pings.get(self.next[4]).map(|p| (p.stamp.host_ns, 4)),
        ];
        let (_, which) = heads.iter().flatten().min()?;
        let i = usize::from(*which);
        let idx = self.next[i];
        self.next[i] += 1;
        let out = match i {
            0 => Sample::Event(s.events.get(idx)?.clone()),
            1 => Sample::Pps(*s.pps.get(idx)?),
            2 => {
                let (a, b) = s.ins.get(idx)?;
                Sample::Ins(*a, *b)
            }
            3 => Sample::Dvl(*s.dvl.get(idx)?),
            _ => {
                let (p, t) = s.ping(idx)?;
                Sample::Sonar(Box::new(p), Box::new(t))
            }
        };
        debug_assert_eq!(out.order(), *which);
        Some(out)
    }
}
