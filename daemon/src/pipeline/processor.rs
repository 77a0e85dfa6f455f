//! The processing chain as one synchronous state machine.

use super::nav::NavExtractor;
use crate::filters::{FilterChain, FilterCounts, FilterError};
use crate::georef::{BeamObservation, BeamRange, Georeferencer, PingObservation};
use crate::pose::{NavBuffer, NavSample, NoNav, PoseError};
use crate::sounding::Swath;
use seafuse_config::{Config, StreamFormat};
use seafuse_drivers::nmea::NmeaDecoder;
use seafuse_drivers::pd0::Pd0Decoder;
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
}

enum Decoder {
    S7k { decoder: Box<S7kDecoder>, pings: PingAssembler },
    Nmea(NmeaDecoder),
    Pd0(Pd0Decoder),
    Pd6(seafuse_drivers::pd6::Pd6Decoder),
}

struct Sensor {
    input: Input,
    decoder: Decoder,
    nav: NavExtractor,
}

impl Sensor {
    fn new(input: Input, latency_s: f64) -> Self {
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
        Sensor { input, decoder, nav: NavExtractor::new(latency_s) }
    }
}

/// The whole chain: decode → navigation buffer → pose at ping time →
/// georeference → filters.
pub struct Processor {
    sensors: Vec<Sensor>,
    latency_s: f64,
    nav: NavBuffer,
    georef: Georeferencer,
    filters: FilterChain,
    /// Pings waiting for navigation: ping time, host arrival (monotonic ns), ping.
    held: VecDeque<(i64, u64, Ping)>,
    /// Host monotonic receive time of the latest chunk.
    now_mono_ns: u64,
    counters: ProcessorCounters,
    // Scratch buffers reused across calls: no allocation per chunk.
    pings: Vec<Ping>,
    nav_scratch: Vec<NavSample>,
    nmea_scratch: Vec<seafuse_drivers::nmea::NmeaRecord>,
    pd0_scratch: Vec<seafuse_drivers::pd0::Ensemble>,
    pd6_scratch: Vec<seafuse_drivers::pd6::Pd6Record>,
}

impl Processor {
    pub fn new(config: &Config, inputs: Vec<Input>) -> Result<Self, ProcessorError> {
        let latency_s = config.time.default_latency_s;
        let sensors = inputs.into_iter().map(|input| Sensor::new(input, latency_s)).collect();
        Ok(Self {
            sensors,
            latency_s,
            nav: NavBuffer::new(&config.georef)?,
            georef: Georeferencer::new(&config.georef),
            filters: FilterChain::from_config(&config.filters)?,
            held: VecDeque::new(),
            now_mono_ns: 0,
            counters: ProcessorCounters::default(),
            pings: Vec::new(),
            nav_scratch: Vec::new(),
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
        let latency = self.latency_s;
        self.sensors.push(Sensor::new(input, latency));
        self.sensors.len() - 1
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

    /// The decoder's running summary for input `sensor`.
    pub fn decode_summary(&self, sensor: usize) -> Option<DecodeSummary> {
        let s = self.sensors.get(sensor)?;
        Some(match &s.decoder {
            Decoder::S7k { decoder, .. } => decoder.summary().clone(),
            Decoder::Nmea(d) => d.summary(),
            Decoder::Pd0(d) => d.summary().clone(),
            Decoder::Pd6(d) => d.summary().clone(),
        })
    }

    /// The sonar stream was cut (TCP reconnect): a half-received record is
    /// reported as truncated and dropped; everything complete was decoded.
    pub fn reset_stream(&mut self, sensor: usize, out: &mut Vec<Output>) {
        self.decode_s7k(sensor, None);
        self.absorb(sensor, out);
    }

    /// Feeds bytes received from input `sensor` at `rx`.
    pub fn push(&mut self, sensor: usize, rx: RxTime, bytes: &[u8], out: &mut Vec<Output>) {
        self.now_mono_ns = self.now_mono_ns.max(rx.mono_ns);
        self.decode(sensor, rx, Some(bytes));
        self.absorb(sensor, out);
    }

    /// Runs input `sensor`'s decoder on `bytes`, or to the end of its stream
    /// with `None`, collecting navigation (and, for 7k, completed pings).
    fn decode(&mut self, sensor: usize, rx: RxTime, bytes: Option<&[u8]>) {
        let Some(s) = self.sensors.get_mut(sensor) else { return };
        let nav = &mut self.nav_scratch;
        match &mut s.decoder {
            Decoder::S7k { .. } => self.decode_s7k(sensor, bytes),
            Decoder::Nmea(d) => {
                let records = &mut self.nmea_scratch;
                match bytes {
                    Some(b) => d.feed(b, rx, records),
                    None => d.finish(records),
                }
                nav.extend(records.drain(..).filter_map(|r| s.nav.nmea(&r)));
            }
            Decoder::Pd0(d) => {
                let ensembles = &mut self.pd0_scratch;
                match bytes {
                    Some(b) => d.feed(b, rx, ensembles),
                    None => d.finish(ensembles),
                }
                nav.extend(ensembles.drain(..).filter_map(|e| s.nav.pd0(&e)));
            }
            Decoder::Pd6(d) => {
                let records = &mut self.pd6_scratch;
                match bytes {
                    Some(b) => d.feed(b, rx, records),
                    None => d.finish(records),
                }
                nav.extend(records.drain(..).filter_map(|r| s.nav.pd6(&r)));
            }
        }
    }

    /// Runs a 7k input's decoder on `bytes`, or to the end of its stream
    /// with `None`, collecting navigation and completed pings.
    fn decode_s7k(&mut self, sensor: usize, bytes: Option<&[u8]>) {
        let Some(Sensor { decoder: Decoder::S7k { decoder, pings }, nav, .. }) =
            self.sensors.get_mut(sensor)
        else {
            return;
        };
        let nav_out = &mut self.nav_scratch;
        let ping_out = &mut self.pings;
        let mut sink = |d: Decoded<'_>| {
            if let Decoded::Record { frame, .. } = d
                && let Ok(record) = frame.record()
            {
                nav.s7k(&frame.header, &record, nav_out);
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
    }

    /// End of all input: every held ping is resolved, the filters drained.
    pub fn finish(&mut self, out: &mut Vec<Output>) {
        for sensor in 0..self.sensors.len() {
            self.decode(sensor, RxTime::default(), None);
            self.absorb(sensor, out);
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
    fn absorb(&mut self, sensor: usize, out: &mut Vec<Output>) {
        for sample in std::mem::take(&mut self.nav_scratch) {
            match self.nav.push(&sample) {
                Ok(()) => {
                    self.counters.nav_samples += 1;
                    out.push(Output::Nav { sensor, sample });
                }
                Err(_) => self.counters.nav_rejected += 1,
            }
        }
        for ping in std::mem::take(&mut self.pings) {
            self.counters.pings += 1;
            match ping.time_unix_ns() {
                Ok(t) => self.held.push_back((t, self.now_mono_ns, ping)),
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
            let nav_ready = covered.is_some_and(|c| c >= t);
            let waited_enough = self.now_mono_ns.saturating_sub(arrived) > MAX_PING_HOLD_NS;
            if !(nav_ready || waited_enough || self.held.len() > MAX_HELD_PINGS) {
                break;
            }
            if let Some((t, _, ping)) = self.held.pop_front() {
                self.resolve(t, ping, out);
            }
        }
    }

    fn resolve(&mut self, t: i64, ping: Ping, out: &mut Vec<Output>) {
        let pose = match self.nav.pose_at(t) {
            Ok(p) => p,
            Err(reason) => return self.no_nav(&ping, t, &reason, out),
        };
        let Some(obs) = ping_observation(&ping, t) else {
            self.counters.empty_pings += 1;
            return;
        };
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
