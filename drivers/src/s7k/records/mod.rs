//! Typed 7k records: 7000, 7001, 7004, 7006, 7027, 7200, 7300, 1003, 1012,
//! 1013, 1015, 1016; every other type kept whole as [`Record::Raw`].
//!
//! Each struct keeps every field of its record type header, reserved ones
//! included, so decode → encode reproduces the body byte for byte for the
//! layouts described here. Angles are radians, distances metres, as stored.

mod beams;
mod file;
mod nav;
mod settings;

pub use beams::{Bathymetry, BeamGeometry, Detection, RawDetection};
pub use file::{CatalogEntry, FileCatalog, FileHeader};
pub use nav::{Attitude, AttitudeSample, Heading, Navigation, Position, RollPitchHeave};
pub use settings::{Configuration, DeviceInfo, SonarSettings};

use serde::{Deserialize, Serialize};

use super::S7kError;
use super::bytes::{Reader, Writer};

pub const SONAR_SETTINGS: u32 = 7000;
pub const CONFIGURATION: u32 = 7001;
pub const BEAM_GEOMETRY: u32 = 7004;
pub const BATHYMETRY: u32 = 7006;
pub const RAW_DETECTION: u32 = 7027;
pub const FILE_HEADER: u32 = 7200;
pub const FILE_CATALOG: u32 = 7300;
pub const POSITION: u32 = 1003;
pub const ROLL_PITCH_HEAVE: u32 = 1012;
pub const HEADING: u32 = 1013;
pub const NAVIGATION: u32 = 1015;
pub const ATTITUDE: u32 = 1016;

/// One decoded record body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    SonarSettings(SonarSettings),
    Configuration(Configuration),
    BeamGeometry(BeamGeometry),
    Bathymetry(Bathymetry),
    RawDetection(RawDetection),
    FileHeader(FileHeader),
    FileCatalog(FileCatalog),
    Position(Position),
    RollPitchHeave(RollPitchHeave),
    Heading(Heading),
    Navigation(Navigation),
    Attitude(Attitude),
    /// A record type this crate does not interpret: its body as received.
    Raw {
        record_type: u32,
        bytes: Vec<u8>,
    },
}

impl Record {
    /// Decodes `body` (record type header + data) of a record of `record_type`.
    pub fn decode(record_type: u32, body: &[u8]) -> Result<Self, S7kError> {
        let mut r = Reader::new(record_type, body);
        Ok(match record_type {
            SONAR_SETTINGS => Self::SonarSettings(SonarSettings::read(&mut r)?),
            CONFIGURATION => Self::Configuration(Configuration::read(&mut r)?),
            BEAM_GEOMETRY => Self::BeamGeometry(BeamGeometry::read(&mut r)?),
            BATHYMETRY => Self::Bathymetry(Bathymetry::read(&mut r)?),
            RAW_DETECTION => Self::RawDetection(RawDetection::read(&mut r)?),
            FILE_HEADER => Self::FileHeader(FileHeader::read(&mut r)?),
            FILE_CATALOG => Self::FileCatalog(FileCatalog::read(&mut r)?),
            POSITION => Self::Position(Position::read(&mut r)?),
            ROLL_PITCH_HEAVE => Self::RollPitchHeave(RollPitchHeave::read(&mut r)?),
            HEADING => Self::Heading(Heading::read(&mut r)?),
            NAVIGATION => Self::Navigation(Navigation::read(&mut r)?),
            ATTITUDE => Self::Attitude(Attitude::read(&mut r)?),
            _ => Self::Raw { record_type, bytes: body.to_vec() },
        })
    }

    /// The record type id.
    pub fn record_type(&self) -> u32 {
        match self {
            Self::SonarSettings(_) => SONAR_SETTINGS,
            Self::Configuration(_) => CONFIGURATION,
            Self::BeamGeometry(_) => BEAM_GEOMETRY,
            Self::Bathymetry(_) => BATHYMETRY,
            Self::RawDetection(_) => RAW_DETECTION,
            Self::FileHeader(_) => FILE_HEADER,
            Self::FileCatalog(_) => FILE_CATALOG,
            Self::Position(_) => POSITION,
            Self::RollPitchHeave(_) => ROLL_PITCH_HEAVE,
            Self::Heading(_) => HEADING,
            Self::Navigation(_) => NAVIGATION,
            Self::Attitude(_) => ATTITUDE,
            Self::Raw { record_type, .. } => *record_type,
        }
    }

    /// The body bytes (record type header + data) of this record.
    pub fn encode_body(&self) -> Vec<u8> {
        let mut w = Writer::default();
        match self {
            Self::SonarSettings(x) => x.write(&mut w),
            Self::Configuration(x) => x.write(&mut w),
            Self::BeamGeometry(x) => x.write(&mut w),
            Self::Bathymetry(x) => x.write(&mut w),
            Self::RawDetection(x) => x.write(&mut w),
            Self::FileHeader(x) => x.write(&mut w),
            Self::FileCatalog(x) => x.write(&mut w),
            Self::Position(x) => x.write(&mut w),
            Self::RollPitchHeave(x) => x.write(&mut w),
            Self::Heading(x) => x.write(&mut w),
            Self::Navigation(x) => x.write(&mut w),
            Self::Attitude(x) => x.write(&mut w),
            Self::Raw { bytes, .. } => w.bytes(bytes),
        }
        w.0
    }

    /// Ping number and multi-ping index of ping records (7000, 7006, 7027).
    pub fn ping(&self) -> Option<(u32, u16)> {
        match self {
            Self::SonarSettings(x) => Some((x.ping_number, x.multi_ping)),
            Self::Bathymetry(x) => Some((x.ping_number, x.multi_ping)),
            Self::RawDetection(x) => Some((x.ping_number, x.multi_ping)),
            _ => None,
        }
    }
}
