//! The processing chain as one synchronous state machine.

use super::nav::{NavExtractor, SampleTime};
use super::time::{QualityCounts, TimeModel, TimeSnapshot};
use crate::clock::UtcTime;
use crate::filters::{FilterChain, FilterCounts, FilterError};
use crate::georef::{BeamObservation, BeamRange, Georeferencer, PingObservation};
use crate::pose::{NavBuffer, NavSample, NoNav, PoseError};
use crate::sounding::Swath;
use seafuse_config::{Config, StreamFormat};
use seafuse_drivers::nmea::NmeaDecoder;
use seafuse_drivers::nmea::Sentence;
use seafuse_drivers::pd0::Pd0Decoder;
use seafuse_drivers::pps::{PPS_RECORD_LEN, PpsEdge};
use seafuse_drivers::s7k::{Decoded, Flavour, Ping, PingAssembler, S7kDecoder, StreamMode};
use seafuse_drivers::{DecodeSummary, RxTime};
use std::collections::VecDeque;

/// A ping waits at most this long (host receive time, which the log keeps,
/// so a replay decides exactly as the live run did) for navigation that
/// covers it, before it is declared `no_nav`. Keeps latency bounded when a
/// navigation source dies.
const MAX_PING_HOLD_NS: u64 = 1_000_000_000;
/// Pings held at once; beyond this the oldest is resolved immediately.
const MAX_HELD_PINGS: usize = 256;

/// One byte stream the processor decodes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Input {
    /// Sensor name (`/raw/<name>` in the log).
    pub name: String,
    pub format: StreamFormat,
    /// 7k only: network frames (a live socket) or bare records (a file).
    pub network: bool,
}

impl Input {
    /// The input a stream's first bytes show: for recorded sensors the
    /// configuration does not name, and for navigation files given without
    /// a format. Text formats may start after blank lines.
    pub fn sniff(name: &str, bytes: &[u8]) -> Input {
        let text_start = bytes.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(0);
        let (format, network) = match (bytes, bytes.get(text_start)) {
            ([5, 0, 36, 0, ..], _) => (StreamFormat::S7k, true),
            ([5, 0, _, _, 0xFF, 0xFF, 0, 0, ..], _) => (StreamFormat::S7k, false),
            ([0x7F, 0x7F, ..], _) => (StreamFormat::Pd0, false),
            (_, Some(b':')) => (StreamFormat::Pd6, false),
            _ => (StreamFormat::Nmea, false),
        };
        Input { name: name.to_string(), format, network }
    }

    /// Every input the configuration names: the sonar, serial and UDP sensors.
    pub fn from_config(config: &Config) -> Vec<Input> {
        let mut inputs = Vec::new();
        if let Some(s) = &config.sensors.sonar {
            inputs.push(Input { name: s.name.clone(), format: StreamFormat::S7k, network: true });
        }
        for s in &config.sensors.serial {
            inputs.push(Input { name: s.name.clone(), format: s.format, network: false });
        }
        for s in &config.sensors.udp {
            inputs.push(Input { name: s.name.clone(), format: s.format, network: false });
        }
        inputs
    }
}

/// What comes out, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// A navigation sample as it entered the navigation buffer.
    Nav { sensor: usize, sample: NavSample },
    /// A georeferenced, filtered swath (after the filter chain's latency).
    Swath(Swath),
    /// A ping that could not be posed; kept raw in the log, never guessed.
    NoNav { ping: u32, time_utc_ns: i64, reason: String },
}

#[derive(Debug, thiserror::Error)]
pub enum ProcessorError {
    #[error("filters: {0}")]
    Filters(#[from] FilterError),
    #[error("navigation: {0}")]
    Pose(#[from] PoseError),
}

/// Tallies for health and the demo report.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ProcessorCounters {
    pub pings: u64,
    pub swaths: u64,
    pub soundings: u64,
    pub no_nav: u64,
    pub georef_errors: u64,
    pub nav_samples: u64,
    pub nav_rejected: u64,
    /// Pings whose records did not yield detections.
    pub empty_pings: u64,
    /// How each ping's time was put on UTC.
    pub ping_time: QualityCounts,
    /// PPS edges read from the PPS input.
    pub pps_edges: u64,
    /// Bytes of the PPS input that did not make a whole record at the end.
    pub pps_bad_bytes: u64,
}

enum Decoder {
    S7k {
        decoder: Box<S7kDecoder>,
        pings: PingAssembler,
    },
    Nmea(NmeaDecoder),
    Pd0(Pd0Decoder),
    Pd6(seafuse_drivers::pd6::Pd6Decoder),
    /// The PPS source's raw records ([`PpsEdge::to_record`]).
    Pps {
        partial: Vec<u8>,
    },
}

struct Sensor {
    input: Input,
    decoder: Decoder,
    nav: NavExtractor,
    /// Receive time of the latest bytes (what the end-of-stream flush uses).
    last_rx: RxTime,
    /// The latest sensor time stamp given to the clock model.
    last_stamp: Option<i64>,
    /// Navigation in this input's records feeds the navigation buffer.
    use_nav: bool,
}

impl Sensor {
    fn new(input: Input, pps_name: &str) -> Self {
        if input.name == pps_name {
            return Sensor {
                input,
                decoder: Decoder::Pps { partial: Vec::new() },
                nav: NavExtractor::new(),
                last_rx: RxTime::default(),
                last_stamp: None,
                use_nav: false,
            };
        }
        let decoder = match input.format {
            StreamFormat::S7k => Decoder::S7k {
                decoder: Box::new(S7kDecoder::with_mode(
                    Flavour::Auto,
                    if input.network { StreamMode::Network } else { StreamMode::File },
                )),
                pings: PingAssembler::default(),
            },
            StreamFormat::Nmea => Decoder::Nmea(NmeaDecoder::new()),
            StreamFormat::Pd0 => Decoder::Pd0(Pd0Decoder::new()),
            StreamFormat::Pd6 => Decoder::Pd6(seafuse_drivers::pd6::Pd6Decoder::new()),
        };
        Sensor {
            input,
            decoder,
            nav: NavExtractor::new(),
            last_rx: RxTime::default(),
            last_stamp: None,
            use_nav: true,
        }
    }
}

/// The whole chain: decode → navigation buffer → pose at ping time →
/// georeference → filters.
pub struct Processor {
    sensors: Vec<Sensor>,
    /// The input carrying PPS edges.
    pps_name: String,
    time: TimeModel,
    nav: NavBuffer,
    georef: Georeferencer,
    /// `georef.sonar.roll_stabilised`, with the mounting roll (radians).
    roll_stabilised: Option<f64>,
    filters: FilterChain,
    /// Pings waiting for navigation: ping time, host arrival (monotonic ns), ping.
    held: VecDeque<(UtcTime, u64, Ping)>,
    /// Host monotonic receive time of the latest chunk.
    now_mono_ns: u64,
    counters: ProcessorCounters,
    // Scratch buffers reused across calls: no allocation per chunk.
    pings: Vec<Ping>,
    nav_scratch: Vec<(NavSample, SampleTime)>,
    s7k_nav_scratch: Vec<NavSample>,
    nmea_scratch: Vec<seafuse_drivers::nmea::NmeaRecord>,
    pd0_scratch: Vec<seafuse_drivers::pd0::Ensemble>,
    pd6_scratch: Vec<seafuse_drivers::pd6::Pd6Record>,
}

impl Processor {
    pub fn new(config: &Config, inputs: Vec<Input>) -> Result<Self, ProcessorError> {
        let pps_name = config.sensors.pps.as_ref().map_or("pps", |p| p.name.as_str()).to_string();
        let mut time = TimeModel::new(&config.time);
        let sensors: Vec<Sensor> =
            inputs.into_iter().map(|input| Sensor::new(input, &pps_name)).collect();
        for (i, s) in sensors.iter().enumerate() {
            time.add_sensor(i, &s.input.name);
        }
        Ok(Self {
            sensors,
            pps_name,
            time,
            nav: NavBuffer::new(&config.georef)?,
            georef: Georeferencer::new(&config.georef),
            roll_stabilised: config
                .georef
                .sonar
                .roll_stabilised
                .then(|| config.georef.sonar.roll_deg.to_radians()),
            filters: FilterChain::from_config(&config.filters)?,
            held: VecDeque::new(),
            now_mono_ns: 0,
            counters: ProcessorCounters::default(),
            pings: Vec::new(),
            nav_scratch: Vec::new(),
            s7k_nav_scratch: Vec::new(),
            nmea_scratch: Vec::new(),
            pd0_scratch: Vec::new(),
            pd6_scratch: Vec::new(),
        })
    }

    pub fn inputs(&self) -> impl Iterator<Item = &Input> {
        self.sensors.iter().map(|s| &s.input)
    }

    /// Adds an input (a recorded sensor the configuration does not name);
    /// returns its index.
    pub fn add_input(&mut self, input: Input) -> usize {
        let index = self.sensors.len();
        self.time.add_sensor(index, &input.name);
        self.sensors.push(Sensor::new(input, &self.pps_name));
        index
    }

    /// Lets the navigation buffer hold up to `samples` per stream (see
    /// [`NavBuffer::hold_samples`]), for whole files fed navigation first.
    pub fn hold_navigation_samples(&mut self, samples: usize) {
        self.nav.hold_samples(samples);
    }

    /// Stops input `sensor`'s records from feeding the navigation buffer
    /// (a 7k stream's embedded navigation when navigation files are given);
    /// its time stamps still drive its clock.
    pub fn ignore_navigation(&mut self, sensor: usize) {
        if let Some(s) = self.sensors.get_mut(sensor) {
            s.use_nav = false;
        }
    }

    /// Index of the input named `name`.
    pub fn input_index(&self, name: &str) -> Option<usize> {
        self.sensors.iter().position(|s| s.input.name == name)
    }

    pub fn counters(&self) -> &ProcessorCounters {
        &self.counters
    }

    pub fn filter_counts(&self) -> &FilterCounts {
        self.filters.counts()
    }

    /// The clock model: PPS state, and per sensor its offset, drift and
    /// uncertainty (what health's `time` answer shows).
    pub fn time_snapshot(&self) -> TimeSnapshot {
        self.time.snapshot()
    }

    /// The clock model itself, for tests and tools.
    pub fn time_model(&self) -> &TimeModel {
        &self.time
    }

    /// The decoder's running summary for input `sensor`.
    pub fn decode_summary(&self, sensor: usize) -> Option<DecodeSummary> {
        let s = self.sensors.get(sensor)?;
        Some(match &s.decoder {
            Decoder::S7k { decoder, .. } => decoder.summary().clone(),
            Decoder::Nmea(d) => d.summary(),
            Decoder::Pd0(d) => d.summary().clone(),
            Decoder::Pd6(d) => d.summary().clone(),
            Decoder::Pps { .. } => DecodeSummary::default(),
        })
    }

    /// The sonar stream was cut (TCP reconnect): a half-received record is
    /// reported as truncated and dropped; everything complete was decoded.
    pub fn reset_stream(&mut self, sensor: usize, out: &mut Vec<Output>) {
        let rx = self.sensors.get(sensor).map_or_else(RxTime::default, |s| s.last_rx);
        self.decode_s7k(sensor, rx, None);
        self.absorb(sensor, rx, out);
    }

    /// Feeds bytes received from input `sensor` at `rx`.
    pub fn push(&mut self, sensor: usize, rx: RxTime, bytes: &[u8], out: &mut Vec<Output>) {
        self.now_mono_ns = self.now_mono_ns.max(rx.mono_ns);
        self.time.on_receive(rx);
        if let Some(s) = self.sensors.get_mut(sensor) {
            s.last_rx = rx;
        }
        self.decode(sensor, rx, Some(bytes));
        self.absorb(sensor, rx, out);
    }

    /// Runs input `sensor`'s decoder on `bytes`, or to the end of its stream
    /// with `None`, collecting navigation (and, for 7k, completed pings).
    fn decode(&mut self, sensor: usize, rx: RxTime, bytes: Option<&[u8]>) {
        if matches!(self.sensors.get(sensor).map(|s| &s.decoder), Some(Decoder::S7k { .. })) {
            return self.decode_s7k(sensor, rx, bytes);
        }
        let Some(s) = self.sensors.get_mut(sensor) else { return };
        let nav = &mut self.nav_scratch;
        let time = &mut self.time;
        match &mut s.decoder {
            Decoder::S7k { .. } => {}
            Decoder::Nmea(d) => {
                let records = &mut self.nmea_scratch;
                match bytes {
                    Some(b) => d.feed(b, rx, records),
                    None => d.finish(records),
                }
                for r in records.drain(..) {
                    s.nav.note_date(&r);
                    if let Some(stamp) = s.nav.sentence_sensor_time(&r) {
                        // A ZDA names the second its PPS edge began, and is
                        // sent well after it: a label, not a sample time.
                        let label_only = matches!(r.sentence, Sentence::Zda(_));
                        if !label_only && s.last_stamp != Some(stamp) {
                            s.last_stamp = Some(stamp);
                            time.observe(sensor, stamp, r.rx);
                        }
                        if matches!(
                            r.sentence,
                            Sentence::Zda(_) | Sentence::Rmc(_) | Sentence::Gga(_)
                        ) {
                            time.label(stamp, r.rx);
                        }
                    }
                    nav.extend(s.nav.nmea(&r).filter(|_| s.use_nav));
                }
            }
            Decoder::Pd0(d) => {
                let ensembles = &mut self.pd0_scratch;
                match bytes {
                    Some(b) => d.feed(b, rx, ensembles),
                    None => d.finish(ensembles),
                }
                for e in ensembles.drain(..) {
                    if let Some(stamp) = e.sensor_time_ns()
                        && s.last_stamp != Some(stamp)
                    {
                        s.last_stamp = Some(stamp);
                        time.observe(sensor, stamp, e.rx);
                    }
                    nav.extend(s.nav.pd0(&e).filter(|_| s.use_nav));
                }
            }
            Decoder::Pd6(d) => {
                let records = &mut self.pd6_scratch;
                match bytes {
                    Some(b) => d.feed(b, rx, records),
                    None => d.finish(records),
                }
                for r in records.drain(..) {
                    if let Some(stamp) = r.group.sensor_time_ns()
                        && s.last_stamp != Some(stamp)
                    {
                        s.last_stamp = Some(stamp);
                        time.observe(sensor, stamp, r.rx);
                    }
                    nav.extend(s.nav.pd6(&r).filter(|_| s.use_nav));
                }
            }
            Decoder::Pps { partial } => {
                let Some(b) = bytes else {
                    self.counters.pps_bad_bytes += partial.len() as u64;
                    partial.clear();
                    return;
                };
                partial.extend_from_slice(b);
                let whole = partial.len() / PPS_RECORD_LEN * PPS_RECORD_LEN;
                for record in partial.get(..whole).unwrap_or_default().chunks_exact(PPS_RECORD_LEN)
                {
                    if let Ok(r) = <&[u8; PPS_RECORD_LEN]>::try_from(record) {
                        self.counters.pps_edges += 1;
                        time.pps_edge(&PpsEdge::from_record(r, rx));
                    }
                }
                partial.drain(..whole);
            }
        }
    }

    /// Runs a 7k input's decoder on `bytes`, or to the end of its stream
    /// with `None`, collecting navigation and completed pings.
    fn decode_s7k(&mut self, sensor: usize, rx: RxTime, bytes: Option<&[u8]>) {
        let Some(Sensor {
            decoder: Decoder::S7k { decoder, pings }, nav, last_stamp, use_nav, ..
        }) = self.sensors.get_mut(sensor)
        else {
            return;
        };
        let nav_out = &mut self.s7k_nav_scratch;
        let ping_out = &mut self.pings;
        let time = &mut self.time;
        let mut sink = |d: Decoded<'_>| {
            if let Decoded::Record { frame, .. } = d
                && let Ok(record) = frame.record()
            {
                // The records of one ping share its time tag; the first
                // one's arrival is the ping's receive time.
                if let Ok(stamp) = frame.header.time.to_unix_ns()
                    && *last_stamp != Some(stamp)
                {
                    *last_stamp = Some(stamp);
                    time.observe(sensor, stamp, rx);
                }
                if *use_nav {
                    nav.s7k(&frame.header, &record, nav_out);
                }
                pings.push(&frame.header, record, ping_out);
            }
        };
        match bytes {
            Some(b) => decoder.push(b, &mut sink),
            None => {
                decoder.finish(&mut sink);
                pings.flush(ping_out);
            }
        }
        self.nav_scratch
            .extend(self.s7k_nav_scratch.drain(..).map(|n| (n, SampleTime::Sensor(n.time_utc_ns))));
    }

    /// End of all input: every held ping is resolved, the filters drained.
    pub fn finish(&mut self, out: &mut Vec<Output>) {
        for sensor in 0..self.sensors.len() {
            let rx = self.sensors.get(sensor).map_or_else(RxTime::default, |s| s.last_rx);
            self.decode(sensor, rx, None);
            self.absorb(sensor, rx, out);
        }
        while let Some((t, _, ping)) = self.held.pop_front() {
            self.resolve(t, ping, out);
        }
        for swath in self.filters.flush() {
            self.emit_swath(swath, out);
        }
    }

    /// Takes what the last decode produced: navigation into the buffer,
    /// pings into the hold queue; then releases every ping that can be posed.
    fn absorb(&mut self, sensor: usize, rx: RxTime, out: &mut Vec<Output>) {
        let mut nav = std::mem::take(&mut self.nav_scratch);
        for (mut sample, stamp) in nav.drain(..) {
            sample.time_utc_ns = match stamp {
                SampleTime::Sensor(t) => self.time.sensor_to_utc(sensor, t, rx).utc_ns,
                SampleTime::Received(r) => self.time.receive_to_utc(sensor, r).utc_ns,
                SampleTime::HostStamped(t) => t,
            };
            match self.nav.push(&sample) {
                Ok(()) => {
                    self.counters.nav_samples += 1;
                    out.push(Output::Nav { sensor, sample });
                }
                Err(_) => self.counters.nav_rejected += 1,
            }
        }
        self.nav_scratch = nav;
        for ping in std::mem::take(&mut self.pings) {
            self.counters.pings += 1;
            match ping.time_unix_ns() {
                Ok(stamp) => {
                    let t = self.time.sensor_to_utc(sensor, stamp, rx);
                    self.counters.ping_time.add(t.quality);
                    self.held.push_back((t, self.now_mono_ns, ping));
                }
                Err(e) => {
                    self.counters.no_nav += 1;
                    out.push(Output::NoNav {
                        ping: ping.ping_number,
                        time_utc_ns: 0,
                        reason: format!("bad ping time: {e}"),
                    });
                }
            }
        }
        self.release(out);
    }

    fn release(&mut self, out: &mut Vec<Output>) {
        let covered = self.nav.newest_complete_ns();
        while let Some(&(t, arrived, _)) = self.held.front() {
            let nav_ready = covered.is_some_and(|c| c >= t.utc_ns);
            let waited_enough = self.now_mono_ns.saturating_sub(arrived) > MAX_PING_HOLD_NS;
            if !(nav_ready || waited_enough || self.held.len() > MAX_HELD_PINGS) {
                break;
            }
            if let Some((t, _, ping)) = self.held.pop_front() {
                self.resolve(t, ping, out);
            }
        }
    }

    fn resolve(&mut self, time: UtcTime, ping: Ping, out: &mut Vec<Output>) {
        let t = time.utc_ns;
        let pose = match self.nav.pose_at(t) {
            Ok(p) => p,
            Err(reason) => return self.no_nav(&ping, t, &reason, out),
        };
        let Some(mut obs) = ping_observation(&ping, t) else {
            self.counters.empty_pings += 1;
            return;
        };
        obs.time_sigma_s = time.sigma_s;
        obs.motion = self.motion_at(t);
        if let (Some(mount_roll), Some(raw)) = (self.roll_stabilised, &ping.raw_detections) {
            unstabilise(&mut obs, raw.applied_roll_rad, pose.attitude.to_euler().0 + mount_roll);
        }
        match self.georef.georeference(&obs, &pose) {
            Ok(swath) => {
                if let Some(filtered) = self.filters.push(swath) {
                    self.emit_swath(filtered, out);
                }
            }
            Err(e) => {
                self.counters.georef_errors += 1;
                self.counters.no_nav += 1;
                out.push(Output::NoNav {
                    ping: ping.ping_number,
                    time_utc_ns: t,
                    reason: e.to_string(),
                });
            }
        }
    }

    /// How fast the seabed under the sonar appears to move vertically per
    /// second of timing error: `[roll rate rad/s, pitch rate rad/s, depth
    /// rate m/s]` from the navigation 0.1 s either side of `t` (zeros where
    /// that is not covered).
    fn motion_at(&self, t: i64) -> [f64; 3] {
        const H_NS: i64 = 100_000_000;
        let (Ok(a), Ok(b)) = (self.nav.pose_at(t - H_NS), self.nav.pose_at(t + H_NS)) else {
            return [0.0; 3];
        };
        let (ra, pa, _) = a.attitude.to_euler();
        let (rb, pb, _) = b.attitude.to_euler();
        let dt = 2.0 * H_NS as f64 / 1e9;
        [(rb - ra) / dt, (pb - pa) / dt, (b.depth - a.depth) / dt]
    }

    fn no_nav(&mut self, ping: &Ping, t: i64, reason: &NoNav, out: &mut Vec<Output>) {
        self.counters.no_nav += 1;
        out.push(Output::NoNav {
            ping: ping.ping_number,
            time_utc_ns: t,
            reason: reason.to_string(),
        });
    }

    fn emit_swath(&mut self, swath: Swath, out: &mut Vec<Output>) {
        self.counters.swaths += 1;
        self.counters.soundings += swath.soundings.len() as u64;
        out.push(Output::Swath(swath));
    }
}

/// Turns roll-stabilised 7027 angles (across-track from the vertical) into
/// the sonar frame the georeferencing works in, when the ping says it was
/// stabilised (`applied_roll` zero). A beam at `θ` from the vertical, with
/// the sonar rolled by `φ` (starboard down), left the sonar at `θ + φ` from
/// its own z axis: with roll `φ` a beam along the sonar's z axis points
/// `φ` to port. `sonar_roll_rad` is the vehicle roll at the ping plus the
/// mounting roll; pitch and yaw of the mounting are taken as small.
pub fn unstabilise(obs: &mut PingObservation, applied_roll_rad: f32, sonar_roll_rad: f64) {
    if applied_roll_rad != 0.0 || !sonar_roll_rad.is_finite() {
        return;
    }
    for b in &mut obs.beams {
        b.angle_rad += sonar_roll_rad;
    }
}

/// The beams of a ping as georeferencing needs them: 7027 detections
/// (sample + rx angle) when present, else 7006 travel times on the 7004
/// beam angles. `None` when the ping carries neither.
pub fn ping_observation(ping: &Ping, time_utc_ns: i64) -> Option<PingObservation> {
    let sound_speed_mps = f64::from(ping.sound_velocity_mps()?);
    if let Some(raw) = &ping.raw_detections {
        // 7027 steers every beam of the ping along track by the transmit angle.
        let along = f64::from(raw.tx_angle_rad);
        let beams = raw
            .detections
            .iter()
            .map(|d| BeamObservation {
                beam: d.beam,
                angle_rad: f64::from(d.rx_angle_rad),
                along_angle_rad: if along.is_finite() { along } else { 0.0 },
                range: BeamRange::DetectionSample(f64::from(d.detection_point)),
                quality: d.quality,
                detected: d.detection_point > 0.0,
            })
            .collect();
        return Some(PingObservation {
            ping: ping.ping_number,
            time_utc_ns,
            sound_speed_mps,
            sample_rate_hz: f64::from(raw.sample_rate_hz),
            beams,
            ..PingObservation::default()
        });
    }
    let bathy = ping.bathymetry.as_ref()?;
    let geometry = ping.beam_geometry.as_ref()?;
    let beams = bathy
        .range_twtt_s
        .iter()
        .zip(&bathy.quality)
        .zip(geometry.across_track_angle_rad.iter().zip(&geometry.along_track_angle_rad))
        .enumerate()
        .map(|(i, ((&twtt, &quality), (&across, &along)))| BeamObservation {
            beam: u16::try_from(i).unwrap_or(u16::MAX),
            angle_rad: f64::from(across),
            along_angle_rad: f64::from(along),
            range: BeamRange::TwoWayTravelTime(f64::from(twtt)),
            quality: u32::from(quality),
            detected: twtt > 0.0 && quality != 0,
        })
        .collect();
    Some(PingObservation {
        ping: ping.ping_number,
        time_utc_ns,
        sound_speed_mps,
        sample_rate_hz: 0.0,
        beams,
        ..PingObservation::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sniff_tells_the_formats_apart() {
        let f = |b: &[u8]| {
            let i = Input::sniff("x", b);
            (i.format, i.network)
        };
        assert_eq!(f(&[5, 0, 36, 0, 1, 0, 0, 0]), (StreamFormat::S7k, true));
        assert_eq!(f(&[5, 0, 60, 0, 0xFF, 0xFF, 0, 0]), (StreamFormat::S7k, false));
        assert_eq!(f(&[0x7F, 0x7F, 0x10, 0]), (StreamFormat::Pd0, false));
        assert_eq!(f(b"\r\n:SA,  +1.25, -0.50, 123.00\r\n"), (StreamFormat::Pd6, false));
        assert_eq!(
            f(b"$INGGA,120000.00,3549.26,N,01434.50,E,1,,,-51.0,M,,,,*hh\r\n"),
            (StreamFormat::Nmea, false)
        );
    }

    #[test]
    fn pps_records_split_across_chunks_are_read_whole_and_a_cut_one_counted() {
        let input = Input { name: "pps".into(), format: StreamFormat::Nmea, network: false };
        let mut p = Processor::new(&Config::default(), vec![input]).unwrap();
        let edge = PpsEdge {
            host_utc_ns: 1_718_182_801_000_002_000,
            sequence: 7,
            received: RxTime { mono_ns: 600_000_050_000, utc_ns: 1_718_182_801_000_052_000 },
        };
        let record = edge.to_record();
        let mut out = Vec::new();
        p.push(0, edge.received, &record[..5], &mut out);
        p.push(0, edge.received, &record[5..], &mut out);
        p.push(0, edge.received, &record[..3], &mut out);
        assert_eq!(p.counters().pps_edges, 1);
        assert_eq!(p.time_snapshot().pps.edges, 1);
        p.finish(&mut out);
        assert_eq!(p.counters().pps_bad_bytes, 3);
    }

    #[test]
    fn a_last_sentence_without_newline_still_counts_at_the_end() {
        let gga = seafuse_drivers::nmea::encode(
            *b"IN",
            &seafuse_drivers::nmea::Sentence::Gga(seafuse_drivers::nmea::Gga {
                time: Some(seafuse_drivers::nmea::TimeOfDay::from_hms_milli(12, 0, 0, 0)),
                lat: Some(35.82),
                lon: Some(14.575),
                quality: Some(1),
                altitude_m: Some(-51.0),
                ..Default::default()
            }),
        );
        let cut = gga.trim_end();
        let input = Input { name: "ins".into(), format: StreamFormat::Nmea, network: false };
        let mut p = Processor::new(&Config::default(), vec![input]).unwrap();
        let mut out = Vec::new();
        p.push(0, RxTime::default(), cut.as_bytes(), &mut out);
        p.finish(&mut out);
        assert_eq!(p.counters().nav_samples, 1, "{cut:?}");
    }
}
