//! Pings: the records that belong to one ping number, as one value.

use std::collections::VecDeque;
use std::io::Read;
use std::path::Path;
use std::sync::Arc;

use thiserror::Error;

use super::decoder::{Decoded, S7kDecoder, StreamMode};
use super::records::{Bathymetry, BeamGeometry, RawDetection, Record, SonarSettings};
use super::time::SevenKTime;
use super::{Flavour, RecordHeader, S7kError};

/// One ping: settings (7000), the beam geometry in force (7004, sent
/// occasionally, so shared), and its detections (7027 and/or 7006).
#[derive(Debug, Clone, PartialEq)]
pub struct Ping {
    pub device_id: u32,
    pub ping_number: u32,
    pub multi_ping: u16,
    /// Time tag of the ping (end of transmit): the 7027's DRF time, else the 7006's, else the 7000's.
    pub time: SevenKTime,
    pub settings: Option<SonarSettings>,
    pub beam_geometry: Option<Arc<BeamGeometry>>,
    pub raw_detections: Option<RawDetection>,
    pub bathymetry: Option<Bathymetry>,
}

impl Ping {
    /// Ping time in Unix nanoseconds.
    pub fn time_unix_ns(&self) -> Result<i64, S7kError> {
        self.time.to_unix_ns()
    }

    /// Sound speed at the transducer, from the settings or the 7006.
    pub fn sound_velocity_mps(&self) -> Option<f32> {
        self.settings
            .as_ref()
            .map(|s| s.sound_velocity_mps)
            .or_else(|| self.bathymetry.as_ref().map(|b| b.sound_velocity_mps))
    }
}

/// Sonar heads whose beam geometry is kept at once. Device ids come from
/// the input, so a stream of ever-new ones would otherwise grow the table
/// without bound; a vehicle carries a few heads. The head heard from least
/// recently gives way.
pub const MAX_GEOMETRY_DEVICES: usize = 8;

/// Partial ping while its records arrive.
#[derive(Debug)]
struct Partial {
    key: (u32, u32, u16),
    time: Option<(u8, SevenKTime)>,
    settings: Option<SonarSettings>,
    raw: Option<RawDetection>,
    bathy: Option<Bathymetry>,
}

/// Groups ping records by (device, ping number, multi-ping index).
///
/// Memory is bounded: at most `window` pings are open at once; when a
/// record of a new ping arrives and the window is full, the oldest open
/// ping is emitted as it is. A ping is emitted at once when complete:
/// settings present and every detection record type this sonar has been
/// seen to send (7027, 7006) present. A ping with no detections at all is
/// not emitted (its records remain available from the decoder) and is
/// counted in [`PingAssembler::incomplete`].
#[derive(Debug)]
pub struct PingAssembler {
    window: usize,
    open: VecDeque<Partial>,
    /// Latest beam geometry per device, least recently updated first.
    geometry: Vec<(u32, Arc<BeamGeometry>)>,
    sends_7027: bool,
    sends_7006: bool,
    incomplete: u64,
}

impl Default for PingAssembler {
    fn default() -> Self {
        Self::new(1)
    }
}

impl PingAssembler {
    /// `window`: pings open at once (at least 1; 1 = a ping is emitted as
    /// soon as a record of the next ping arrives).
    pub fn new(window: usize) -> Self {
        Self {
            window: window.max(1),
            open: VecDeque::new(),
            geometry: Vec::new(),
            sends_7027: false,
            sends_7006: false,
            incomplete: 0,
        }
    }

    /// Sonar heads whose beam geometry is held (at most [`MAX_GEOMETRY_DEVICES`]).
    pub fn geometry_devices(&self) -> usize {
        self.geometry.len()
    }

    /// Pings open, waiting for more of their records (at most the window).
    pub fn open_pings(&self) -> usize {
        self.open.len()
    }

    /// Pings dropped for lack of any detection record.
    pub fn incomplete(&self) -> u64 {
        self.incomplete
    }

    /// Takes one record; completed pings are appended to `out`.
    pub fn push(&mut self, header: &RecordHeader, record: Record, out: &mut Vec<Ping>) {
        let device = header.device_id;
        let (ping_number, multi_ping) = match &record {
            Record::BeamGeometry(_) => {
                if let Record::BeamGeometry(g) = record {
                    if let Some(i) = self.geometry.iter().position(|(d, _)| *d == device) {
                        self.geometry.remove(i);
                    } else if self.geometry.len() >= MAX_GEOMETRY_DEVICES {
                        self.geometry.remove(0);
                    }
                    self.geometry.push((device, Arc::new(g)));
                }
                return;
            }
            r => match r.ping() {
                Some(p) => p,
                None => return,
            },
        };
        let key = (device, ping_number, multi_ping);
        let idx = match self.open.iter().position(|p| p.key == key) {
            Some(i) => i,
            None => {
                while self.open.len() >= self.window {
                    if let Some(p) = self.open.pop_front() {
                        self.emit(p, out);
                    }
                }
                self.open.push_back(Partial {
                    key,
                    time: None,
                    settings: None,
                    raw: None,
                    bathy: None,
                });
                self.open.len() - 1
            }
        };
        let Some(p) = self.open.get_mut(idx) else { return };
        // Lower rank wins: the detection time tag is the ping's time.
        let (rank, time) = match record {
            Record::SonarSettings(s) => {
                p.settings = Some(s);
                (2, header.time)
            }
            Record::RawDetection(r) => {
                self.sends_7027 = true;
                p.raw = Some(r);
                (0, header.time)
            }
            Record::Bathymetry(b) => {
                self.sends_7006 = true;
                p.bathy = Some(b);
                (1, header.time)
            }
            _ => return,
        };
        if p.time.is_none_or(|(r, _)| rank < r) {
            p.time = Some((rank, time));
        }
        let complete = p.settings.is_some()
            && (p.raw.is_some() || p.bathy.is_some())
            && (!self.sends_7027 || p.raw.is_some())
            && (!self.sends_7006 || p.bathy.is_some());
        if complete && let Some(p) = self.open.remove(idx) {
            self.emit(p, out);
        }
    }

    /// Emits every open ping (end of stream).
    pub fn flush(&mut self, out: &mut Vec<Ping>) {
        while let Some(p) = self.open.pop_front() {
            self.emit(p, out);
        }
    }

    fn emit(&mut self, p: Partial, out: &mut Vec<Ping>) {
        if p.raw.is_none() && p.bathy.is_none() {
            self.incomplete += 1;
            return;
        }
        let (device_id, ping_number, multi_ping) = p.key;
        let beam_geometry =
            self.geometry.iter().find(|(d, _)| *d == device_id).map(|(_, g)| Arc::clone(g));
        out.push(Ping {
            device_id,
            ping_number,
            multi_ping,
            time: p.time.map(|(_, t)| t).unwrap_or_default(),
            settings: p.settings,
            beam_geometry,
            raw_detections: p.raw,
            bathymetry: p.bathy,
        });
    }
}

/// Why a ping source could not go on.
#[derive(Debug, Error)]
pub enum PingSourceError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
}

/// Anything that yields pings: a `.s7k` file here; a live socket or a
/// vendor SDK elsewhere. `Ok(None)` is the end of the source.
pub trait PingSource {
    fn next_ping(&mut self) -> Result<Option<Ping>, PingSourceError>;
}

/// Pings from a `.s7k` file (or any reader of bare DRFs, or of a captured
/// network stream), read in chunks with bounded memory.
pub struct FilePingSource<R: Read> {
    name: String,
    reader: R,
    decoder: S7kDecoder,
    assembler: PingAssembler,
    ready: VecDeque<Ping>,
    chunk: Vec<u8>,
    done: bool,
}

impl FilePingSource<std::io::BufReader<std::fs::File>> {
    /// Opens a `.s7k` file.
    pub fn open(path: &Path) -> Result<Self, PingSourceError> {
        let file = std::fs::File::open(path)
            .map_err(|source| PingSourceError::Io { path: path.display().to_string(), source })?;
        Ok(Self::from_reader(
            path.display().to_string(),
            std::io::BufReader::new(file),
            StreamMode::File,
        ))
    }
}

impl<R: Read> FilePingSource<R> {
    /// Pings from `reader`; `name` is used in error messages.
    pub fn from_reader(name: String, reader: R, mode: StreamMode) -> Self {
        Self {
            name,
            reader,
            decoder: S7kDecoder::with_mode(Flavour::Auto, mode),
            assembler: PingAssembler::default(),
            ready: VecDeque::new(),
            chunk: vec![0u8; 1 << 16],
            done: false,
        }
    }

    /// The decoder's tally so far (skipped bytes, errors with offsets).
    pub fn summary(&self) -> &crate::summary::DecodeSummary {
        self.decoder.summary()
    }
}

impl<R: Read> PingSource for FilePingSource<R> {
    fn next_ping(&mut self) -> Result<Option<Ping>, PingSourceError> {
        loop {
            if let Some(p) = self.ready.pop_front() {
                return Ok(Some(p));
            }
            if self.done {
                return Ok(None);
            }
            let n = loop {
                match self.reader.read(&mut self.chunk) {
                    Ok(n) => break n,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(source) => {
                        return Err(PingSourceError::Io { path: self.name.clone(), source });
                    }
                }
            };
            let mut pings = Vec::new();
            let assembler = &mut self.assembler;
            let mut sink = |d: Decoded<'_>| {
                if let Decoded::Record { frame, .. } = d
                    && let Ok(record) = frame.record()
                {
                    assembler.push(&frame.header, record, &mut pings);
                }
            };
            if n == 0 {
                self.decoder.finish(&mut sink);
                self.assembler.flush(&mut pings);
                self.done = true;
            } else if let Some(bytes) = self.chunk.get(..n) {
                self.decoder.push(bytes, &mut sink);
            }
            self.ready.extend(pings);
        }
    }
}
