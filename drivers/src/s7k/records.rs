//! Typed 7k records: 7000, 7001, 7004, 7006, 7027, 7200, 7300, 1003, 1012,
//! 1013, 1015, 1016; every other type kept whole as [`Record::Raw`].
//!
//! Each struct keeps every field of its record type header, reserved ones
//! included, so decode → encode reproduces the body byte for byte for the
//! layouts described here. Angles are radians, distances metres, as stored.

use serde::{Deserialize, Serialize};

use super::S7kError;
use super::bytes::{Reader, Writer};
use super::time::SevenKTime;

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

/// Record 7000: the sonar settings in force for one ping (156-byte RTH, no data).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SonarSettings {
    pub sonar_id: u64,
    pub ping_number: u32,
    pub multi_ping: u16,
    pub frequency_hz: f32,
    pub sample_rate_hz: f32,
    pub receiver_bandwidth_hz: f32,
    pub tx_pulse_width_s: f32,
    pub tx_pulse_type: u32,
    pub tx_pulse_envelope: u32,
    pub tx_pulse_envelope_param: f32,
    pub tx_pulse_mode: u16,
    pub reserved0: u16,
    pub max_ping_rate_hz: f32,
    pub ping_period_s: f32,
    pub range_m: f32,
    pub power_db: f32,
    pub gain_db: f32,
    /// Bits 27-28 timestamp state, bit 26 PPS edge, bit 31 simulator.
    pub control_flags: u32,
    pub projector_id: u32,
    pub projector_steer_vertical_rad: f32,
    pub projector_steer_horizontal_rad: f32,
    pub projector_beamwidth_vertical_rad: f32,
    pub projector_beamwidth_horizontal_rad: f32,
    pub projector_focal_point_m: f32,
    pub projector_window_type: u32,
    pub projector_window_param: f32,
    pub tx_flags: u32,
    pub hydrophone_id: u32,
    pub rx_window_type: u32,
    pub rx_window_param: f32,
    pub rx_flags: u32,
    pub rx_beamwidth_rad: f32,
    pub bottom_detect_min_range_m: f32,
    pub bottom_detect_max_range_m: f32,
    pub bottom_detect_min_depth_m: f32,
    pub bottom_detect_max_depth_m: f32,
    pub absorption_db_km: f32,
    pub sound_velocity_mps: f32,
    pub spreading_db: f32,
    pub reserved1: u16,
}

impl SonarSettings {
    pub const LEN: usize = 156;

    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        Ok(Self {
            sonar_id: r.u64("sonar_id")?,
            ping_number: r.u32("ping_number")?,
            multi_ping: r.u16("multi_ping")?,
            frequency_hz: r.f32("frequency")?,
            sample_rate_hz: r.f32("sample_rate")?,
            receiver_bandwidth_hz: r.f32("receiver_bandwidth")?,
            tx_pulse_width_s: r.f32("tx_pulse_width")?,
            tx_pulse_type: r.u32("tx_pulse_type")?,
            tx_pulse_envelope: r.u32("tx_pulse_envelope")?,
            tx_pulse_envelope_param: r.f32("tx_pulse_envelope_param")?,
            tx_pulse_mode: r.u16("tx_pulse_mode")?,
            reserved0: r.u16("reserved")?,
            max_ping_rate_hz: r.f32("max_ping_rate")?,
            ping_period_s: r.f32("ping_period")?,
            range_m: r.f32("range")?,
            power_db: r.f32("power")?,
            gain_db: r.f32("gain")?,
            control_flags: r.u32("control_flags")?,
            projector_id: r.u32("projector_id")?,
            projector_steer_vertical_rad: r.f32("projector_steer_vertical")?,
            projector_steer_horizontal_rad: r.f32("projector_steer_horizontal")?,
            projector_beamwidth_vertical_rad: r.f32("projector_beamwidth_vertical")?,
            projector_beamwidth_horizontal_rad: r.f32("projector_beamwidth_horizontal")?,
            projector_focal_point_m: r.f32("projector_focal_point")?,
            projector_window_type: r.u32("projector_window_type")?,
            projector_window_param: r.f32("projector_window_param")?,
            tx_flags: r.u32("tx_flags")?,
            hydrophone_id: r.u32("hydrophone_id")?,
            rx_window_type: r.u32("rx_window_type")?,
            rx_window_param: r.f32("rx_window_param")?,
            rx_flags: r.u32("rx_flags")?,
            rx_beamwidth_rad: r.f32("rx_beamwidth")?,
            bottom_detect_min_range_m: r.f32("bottom_detect_min_range")?,
            bottom_detect_max_range_m: r.f32("bottom_detect_max_range")?,
            bottom_detect_min_depth_m: r.f32("bottom_detect_min_depth")?,
            bottom_detect_max_depth_m: r.f32("bottom_detect_max_depth")?,
            absorption_db_km: r.f32("absorption")?,
            sound_velocity_mps: r.f32("sound_velocity")?,
            spreading_db: r.f32("spreading")?,
            reserved1: r.u16("reserved")?,
        })
    }

    fn write(&self, w: &mut Writer) {
        w.u64(self.sonar_id);
        w.u32(self.ping_number);
        w.u16(self.multi_ping);
        w.f32(self.frequency_hz);
        w.f32(self.sample_rate_hz);
        w.f32(self.receiver_bandwidth_hz);
        w.f32(self.tx_pulse_width_s);
        w.u32(self.tx_pulse_type);
        w.u32(self.tx_pulse_envelope);
        w.f32(self.tx_pulse_envelope_param);
        w.u16(self.tx_pulse_mode);
        w.u16(self.reserved0);
        w.f32(self.max_ping_rate_hz);
        w.f32(self.ping_period_s);
        w.f32(self.range_m);
        w.f32(self.power_db);
        w.f32(self.gain_db);
        w.u32(self.control_flags);
        w.u32(self.projector_id);
        w.f32(self.projector_steer_vertical_rad);
        w.f32(self.projector_steer_horizontal_rad);
        w.f32(self.projector_beamwidth_vertical_rad);
        w.f32(self.projector_beamwidth_horizontal_rad);
        w.f32(self.projector_focal_point_m);
        w.u32(self.projector_window_type);
        w.f32(self.projector_window_param);
        w.u32(self.tx_flags);
        w.u32(self.hydrophone_id);
        w.u32(self.rx_window_type);
        w.f32(self.rx_window_param);
        w.u32(self.rx_flags);
        w.f32(self.rx_beamwidth_rad);
        w.f32(self.bottom_detect_min_range_m);
        w.f32(self.bottom_detect_max_range_m);
        w.f32(self.bottom_detect_min_depth_m);
        w.f32(self.bottom_detect_max_depth_m);
        w.f32(self.absorption_db_km);
        w.f32(self.sound_velocity_mps);
        w.f32(self.spreading_db);
        w.u16(self.reserved1);
    }
}

/// Record 7001: the sonar's configuration, one entry per device.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Configuration {
    pub sonar_serial: u64,
    pub devices: Vec<DeviceInfo>,
}

/// One device of a 7001 record (DFD: 84 fixed bytes + device info).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DeviceInfo {
    /// Unique device identifier ("magic number").
    pub identifier: u32,
    /// 60-byte NUL-padded description.
    pub description: String,
    /// Data card definition (0x0400 Virtex 2, 0x0800 Virtex 5, 0x1000 Virtex 6).
    pub alphadata_card: u32,
    pub serial_number: u64,
    /// Device specific data, usually XML; kept as bytes.
    pub info: Vec<u8>,
}

impl DeviceInfo {
    const FIXED_LEN: usize = 4 + 60 + 4 + 8 + 4;

    /// The device info as text (it is XML on Reson sonars).
    pub fn info_text(&self) -> String {
        let end = memchr::memchr(0, &self.info).unwrap_or(self.info.len());
        String::from_utf8_lossy(self.info.get(..end).unwrap_or_default()).into_owned()
    }
}

impl Configuration {
    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let sonar_serial = r.u64("sonar_serial")?;
        let n = r.u32("device_count")?;
        let n = r.check_count(u64::from(n), DeviceInfo::FIXED_LEN, "devices")?;
        let mut devices = Vec::with_capacity(n);
        for _ in 0..n {
            let identifier = r.u32("device_identifier")?;
            let description = r.string(60, "device_description")?;
            let alphadata_card = r.u32("alphadata_card")?;
            let serial_number = r.u64("device_serial")?;
            let len = r.u32("device_info_length")?;
            let info = r.take(len as usize, "device_info")?.to_vec();
            devices.push(DeviceInfo {
                identifier,
                description,
                alphadata_card,
                serial_number,
                info,
            });
        }
        Ok(Self { sonar_serial, devices })
    }

    fn write(&self, w: &mut Writer) {
        w.u64(self.sonar_serial);
        w.u32(self.devices.len() as u32);
        for d in &self.devices {
            w.u32(d.identifier);
            w.string(&d.description, 60);
            w.u32(d.alphadata_card);
            w.u64(d.serial_number);
            w.u32(d.info.len() as u32);
            w.bytes(&d.info);
        }
    }
}

/// Record 7004: receive beam directions and widths (planar arrays of `N`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BeamGeometry {
    pub sonar_id: u64,
    /// Along-track (vertical) steering angle per beam.
    pub along_track_angle_rad: Vec<f32>,
    /// Across-track (horizontal) steering angle per beam.
    pub across_track_angle_rad: Vec<f32>,
    /// -3 dB beam width along-track (Y).
    pub beamwidth_along_rad: Vec<f32>,
    /// -3 dB beam width across-track (X).
    pub beamwidth_across_rad: Vec<f32>,
    /// Tx delay in fractional samples; only HydroSweep sonars send it,
    /// detected from the record size.
    pub tx_delay_samples: Option<Vec<f32>>,
}

impl BeamGeometry {
    pub fn beam_count(&self) -> usize {
        self.across_track_angle_rad.len()
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let sonar_id = r.u64("sonar_id")?;
        let n = r.u32("beam_count")?;
        let n = r.check_count(u64::from(n), 16, "beam arrays")?;
        let along = r.f32_array(n, "along_track_angle")?;
        let across = r.f32_array(n, "across_track_angle")?;
        let bw_along = r.f32_array(n, "beamwidth_along")?;
        let bw_across = r.f32_array(n, "beamwidth_across")?;
        let tx_delay =
            if n > 0 && r.remaining() >= 4 * n { Some(r.f32_array(n, "tx_delay")?) } else { None };
        Ok(Self {
            sonar_id,
            along_track_angle_rad: along,
            across_track_angle_rad: across,
            beamwidth_along_rad: bw_along,
            beamwidth_across_rad: bw_across,
            tx_delay_samples: tx_delay,
        })
    }

    fn write(&self, w: &mut Writer) {
        let n = self.beam_count();
        w.u64(self.sonar_id);
        w.u32(n as u32);
        // Arrays of unequal length are padded/cut to the across-track count so
        // the record stays self-consistent.
        for a in [
            &self.along_track_angle_rad,
            &self.across_track_angle_rad,
            &self.beamwidth_along_rad,
            &self.beamwidth_across_rad,
        ] {
            write_n(w, a, n);
        }
        if let Some(d) = &self.tx_delay_samples {
            write_n(w, d, n);
        }
    }
}

fn write_n(w: &mut Writer, v: &[f32], n: usize) {
    for i in 0..n {
        w.f32(v.get(i).copied().unwrap_or(0.0));
    }
}

fn write_n_u8(w: &mut Writer, v: &[u8], n: usize) {
    for i in 0..n {
        w.u8(v.get(i).copied().unwrap_or(0));
    }
}

/// Record 7006: bathymetric data (deprecated by 7027, still sent by many sonars).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Bathymetry {
    pub sonar_id: u64,
    pub ping_number: u32,
    pub multi_ping: u16,
    /// Bit 0 layer compensation, bit 1 XYZ compensation.
    pub flags: u8,
    /// 0 measured, 1 manually entered.
    pub sound_velocity_flag: u8,
    pub sound_velocity_mps: f32,
    /// Two-way travel time per beam.
    pub range_twtt_s: Vec<f32>,
    /// Quality bit field per beam (bit 0 brightness, bit 1 colinearity, bit 2 magnitude, bit 3 phase).
    pub quality: Vec<u8>,
    pub intensity: Vec<f32>,
    /// Min/max depth gate (two-way travel time), when the record carries them.
    pub depth_gates_s: Option<(Vec<f32>, Vec<f32>)>,
}

impl Bathymetry {
    pub fn beam_count(&self) -> usize {
        self.range_twtt_s.len()
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let sonar_id = r.u64("sonar_id")?;
        let ping_number = r.u32("ping_number")?;
        let multi_ping = r.u16("multi_ping")?;
        let n = r.u32("beam_count")?;
        let flags = r.u8("flags")?;
        let sound_velocity_flag = r.u8("sound_velocity_flag")?;
        let sound_velocity_mps = r.f32("sound_velocity")?;
        let n = r.check_count(u64::from(n), 9, "beam arrays")?;
        let range_twtt_s = r.f32_array(n, "range")?;
        let quality = r.take(n, "quality")?.to_vec();
        let intensity = r.f32_array(n, "intensity")?;
        let depth_gates_s = if n > 0 && r.remaining() >= 8 * n {
            Some((r.f32_array(n, "min_depth_gate")?, r.f32_array(n, "max_depth_gate")?))
        } else {
            None
        };
        Ok(Self {
            sonar_id,
            ping_number,
            multi_ping,
            flags,
            sound_velocity_flag,
            sound_velocity_mps,
            range_twtt_s,
            quality,
            intensity,
            depth_gates_s,
        })
    }

    fn write(&self, w: &mut Writer) {
        let n = self.beam_count();
        w.u64(self.sonar_id);
        w.u32(self.ping_number);
        w.u16(self.multi_ping);
        w.u32(n as u32);
        w.u8(self.flags);
        w.u8(self.sound_velocity_flag);
        w.f32(self.sound_velocity_mps);
        write_n(w, &self.range_twtt_s, n);
        write_n_u8(w, &self.quality, n);
        write_n(w, &self.intensity, n);
        if let Some((min, max)) = &self.depth_gates_s {
            write_n(w, min, n);
            write_n(w, max, n);
        }
    }
}

/// Record 7027: raw detections, one per detected beam.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RawDetection {
    pub sonar_id: u64,
    pub ping_number: u32,
    pub multi_ping: u16,
    /// Bytes per detection in the data section (34 in DFD v3; larger in
    /// newer versions, the extra bytes are kept in `detection_extra`).
    pub data_field_size: u32,
    pub detection_algorithm: u8,
    pub flags: u32,
    pub sample_rate_hz: f32,
    pub tx_angle_rad: f32,
    pub applied_roll_rad: f32,
    pub reserved: [u32; 15],
    pub detections: Vec<Detection>,
    /// For `data_field_size > 34`: the extra bytes of every detection, concatenated.
    pub detection_extra: Vec<u8>,
}

impl Default for RawDetection {
    fn default() -> Self {
        Self {
            sonar_id: 0,
            ping_number: 0,
            multi_ping: 0,
            data_field_size: Detection::LEN as u32,
            detection_algorithm: 0,
            flags: 0,
            sample_rate_hz: 0.0,
            tx_angle_rad: 0.0,
            applied_roll_rad: 0.0,
            reserved: [0; 15],
            detections: Vec::new(),
            detection_extra: Vec::new(),
        }
    }
}

/// One beam's detection in a 7027 record (34 bytes).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    pub beam: u16,
    /// Fractional sample index of the detection; zero is transmit time.
    pub detection_point: f32,
    /// Receive steering angle (across-track).
    pub rx_angle_rad: f32,
    /// Bit 0 magnitude, bit 1 phase, bits 2-8 quality type, bits 9-12 priority.
    pub flags: u32,
    pub quality: u32,
    pub uncertainty: f32,
    pub intensity: f32,
    pub min_limit: f32,
    pub max_limit: f32,
}

impl Detection {
    pub const LEN: usize = 34;

    /// Slant range in metres: two-way sample time × sound speed / 2.
    pub fn range_m(&self, sample_rate_hz: f32, sound_velocity_mps: f32) -> f64 {
        f64::from(self.detection_point) / f64::from(sample_rate_hz) * f64::from(sound_velocity_mps)
            / 2.0
    }
}

impl RawDetection {
    pub const RTH_LEN: usize = 99;

    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let sonar_id = r.u64("sonar_id")?;
        let ping_number = r.u32("ping_number")?;
        let multi_ping = r.u16("multi_ping")?;
        let n = r.u32("detection_count")?;
        let size = r.u32("data_field_size")?;
        let detection_algorithm = r.u8("detection_algorithm")?;
        let flags = r.u32("flags")?;
        let sample_rate_hz = r.f32("sample_rate")?;
        let tx_angle_rad = r.f32("tx_angle")?;
        let applied_roll_rad = r.f32("applied_roll")?;
        let mut reserved = [0u32; 15];
        for x in &mut reserved {
            *x = r.u32("reserved")?;
        }
        if (size as usize) < Detection::LEN {
            return Err(S7kError::Field {
                record_type: RAW_DETECTION,
                field: "data_field_size",
                value: u64::from(size),
            });
        }
        let n = r.check_count(u64::from(n), size as usize, "detections")?;
        let extra_len = size as usize - Detection::LEN;
        let mut detections = Vec::with_capacity(n);
        let mut detection_extra = Vec::with_capacity(n * extra_len);
        for _ in 0..n {
            detections.push(Detection {
                beam: r.u16("beam")?,
                detection_point: r.f32("detection_point")?,
                rx_angle_rad: r.f32("rx_angle")?,
                flags: r.u32("detection_flags")?,
                quality: r.u32("quality")?,
                uncertainty: r.f32("uncertainty")?,
                intensity: r.f32("intensity")?,
                min_limit: r.f32("min_limit")?,
                max_limit: r.f32("max_limit")?,
            });
            detection_extra.extend_from_slice(r.take(extra_len, "detection extra bytes")?);
        }
        Ok(Self {
            sonar_id,
            ping_number,
            multi_ping,
            data_field_size: size,
            detection_algorithm,
            flags,
            sample_rate_hz,
            tx_angle_rad,
            applied_roll_rad,
            reserved,
            detections,
            detection_extra,
        })
    }

    fn write(&self, w: &mut Writer) {
        let size = (self.data_field_size as usize).max(Detection::LEN);
        let extra = size - Detection::LEN;
        w.0.reserve(Self::RTH_LEN + self.detections.len() * size);
        w.u64(self.sonar_id);
        w.u32(self.ping_number);
        w.u16(self.multi_ping);
        w.u32(self.detections.len() as u32);
        w.u32(size as u32);
        w.u8(self.detection_algorithm);
        w.u32(self.flags);
        w.f32(self.sample_rate_hz);
        w.f32(self.tx_angle_rad);
        w.f32(self.applied_roll_rad);
        for x in self.reserved {
            w.u32(x);
        }
        for (i, d) in self.detections.iter().enumerate() {
            w.u16(d.beam);
            w.f32(d.detection_point);
            w.f32(d.rx_angle_rad);
            w.u32(d.flags);
            w.u32(d.quality);
            w.f32(d.uncertainty);
            w.f32(d.intensity);
            w.f32(d.min_limit);
            w.f32(d.max_limit);
            for k in 0..extra {
                w.u8(self.detection_extra.get(i * extra + k).copied().unwrap_or(0));
            }
        }
    }
}

/// Record 7200: file header, first record of a `.s7k` file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FileHeader {
    pub file_id: [u8; 16],
    pub version: u16,
    pub reserved: u16,
    pub session_id: [u8; 16],
    pub record_data_size: u32,
    pub recording_name: String,
    pub recording_program_version: String,
    pub user_defined_name: String,
    pub notes: String,
    /// (device id, system enumerator) of each device in the file.
    pub devices: Vec<(u32, u16)>,
}

impl FileHeader {
    pub const RTH_LEN: usize = 316;

    /// Catalog size and file offset from the optional data of a 7200 record
    /// (present when `optional_data_id` is 7300).
    pub fn catalog_pointer(optional: &[u8]) -> Option<(u32, u64)> {
        let size = u32::from_le_bytes(optional.get(0..4)?.try_into().ok()?);
        let offset = u64::from_le_bytes(optional.get(4..12)?.try_into().ok()?);
        Some((size, offset))
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let file_id = r.array("file_id")?;
        let version = r.u16("version")?;
        let reserved = r.u16("reserved")?;
        let session_id = r.array("session_id")?;
        let record_data_size = r.u32("record_data_size")?;
        let n = r.u32("device_count")?;
        let recording_name = r.string(64, "recording_name")?;
        let recording_program_version = r.string(16, "recording_program_version")?;
        let user_defined_name = r.string(64, "user_defined_name")?;
        let notes = r.string(128, "notes")?;
        let n = r.check_count(u64::from(n), 6, "devices")?;
        let mut devices = Vec::with_capacity(n);
        for _ in 0..n {
            devices.push((r.u32("device_id")?, r.u16("system_enumerator")?));
        }
        Ok(Self {
            file_id,
            version,
            reserved,
            session_id,
            record_data_size,
            recording_name,
            recording_program_version,
            user_defined_name,
            notes,
            devices,
        })
    }

    fn write(&self, w: &mut Writer) {
        w.bytes(&self.file_id);
        w.u16(self.version);
        w.u16(self.reserved);
        w.bytes(&self.session_id);
        w.u32(self.record_data_size);
        w.u32(self.devices.len() as u32);
        w.string(&self.recording_name, 64);
        w.string(&self.recording_program_version, 16);
        w.string(&self.user_defined_name, 64);
        w.string(&self.notes, 128);
        for (id, e) in &self.devices {
            w.u32(*id);
            w.u16(*e);
        }
    }
}

/// Record 7300: file catalog, last record of a `.s7k` file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FileCatalog {
    /// RTH size as stored (14).
    pub rth_size: u32,
    pub version: u16,
    pub reserved: u32,
    pub entries: Vec<CatalogEntry>,
}

/// One record listed in a 7300 catalog (48 bytes; type and device are u16 here).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CatalogEntry {
    pub size: u32,
    pub offset: u64,
    pub record_type: u16,
    pub device_id: u16,
    pub system_enumerator: u16,
    pub time: SevenKTime,
    pub record_count: u32,
    pub reserved: [u16; 8],
}

impl FileCatalog {
    pub const RTH_LEN: usize = 14;

    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let rth_size = r.u32("rth_size")?;
        let version = r.u16("version")?;
        let n = r.u32("entry_count")?;
        let reserved = r.u32("reserved")?;
        let n = r.check_count(u64::from(n), 48, "entries")?;
        let mut entries = Vec::with_capacity(n);
        for _ in 0..n {
            let mut e = CatalogEntry {
                size: r.u32("size")?,
                offset: r.u64("offset")?,
                record_type: r.u16("record_type")?,
                device_id: r.u16("device_id")?,
                system_enumerator: r.u16("system_enumerator")?,
                time: r.time("time")?,
                record_count: r.u32("record_count")?,
                reserved: [0; 8],
            };
            for x in &mut e.reserved {
                *x = r.u16("reserved")?;
            }
            entries.push(e);
        }
        Ok(Self { rth_size, version, reserved, entries })
    }

    fn write(&self, w: &mut Writer) {
        w.u32(self.rth_size);
        w.u16(self.version);
        w.u32(self.entries.len() as u32);
        w.u32(self.reserved);
        for e in &self.entries {
            w.u32(e.size);
            w.u64(e.offset);
            w.u16(e.record_type);
            w.u16(e.device_id);
            w.u16(e.system_enumerator);
            w.time(&e.time);
            w.u32(e.record_count);
            for x in e.reserved {
                w.u16(x);
            }
        }
    }
}

/// Record 1003: a position fix.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Position {
    /// 0 = WGS84.
    pub datum: u32,
    pub latency_s: f32,
    /// Latitude (rad) when `position_type` is 0, northing (m) when 1.
    pub lat_or_northing: f64,
    /// Longitude (rad) when `position_type` is 0, easting (m) when 1.
    pub lon_or_easting: f64,
    pub height_m: f64,
    /// 0 geographic, 1 grid.
    pub position_type: u8,
    pub utm_zone: u8,
    /// 0 navigation quality, 1 dead reckoning.
    pub quality: u8,
    /// 0 GPS, 1 DGPS, ..., 15 RTK fixed, 16 RTK float.
    pub method: u8,
    pub satellites: u8,
}

impl Position {
    pub const LEN: usize = 37;
    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        Ok(Self {
            datum: r.u32("datum")?,
            latency_s: r.f32("latency")?,
            lat_or_northing: r.f64("latitude")?,
            lon_or_easting: r.f64("longitude")?,
            height_m: r.f64("height")?,
            position_type: r.u8("position_type")?,
            utm_zone: r.u8("utm_zone")?,
            quality: r.u8("quality")?,
            method: r.u8("method")?,
            satellites: r.u8("satellites")?,
        })
    }
    fn write(&self, w: &mut Writer) {
        w.u32(self.datum);
        w.f32(self.latency_s);
        w.f64(self.lat_or_northing);
        w.f64(self.lon_or_easting);
        w.f64(self.height_m);
        w.u8(self.position_type);
        w.u8(self.utm_zone);
        w.u8(self.quality);
        w.u8(self.method);
        w.u8(self.satellites);
    }
}

/// Record 1012: roll, pitch, heave.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RollPitchHeave {
    pub roll_rad: f32,
    pub pitch_rad: f32,
    pub heave_m: f32,
}

impl RollPitchHeave {
    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        Ok(Self { roll_rad: r.f32("roll")?, pitch_rad: r.f32("pitch")?, heave_m: r.f32("heave")? })
    }
    fn write(&self, w: &mut Writer) {
        w.f32(self.roll_rad);
        w.f32(self.pitch_rad);
        w.f32(self.heave_m);
    }
}

/// Record 1013: heading.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Heading {
    pub heading_rad: f32,
}

impl Heading {
    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        Ok(Self { heading_rad: r.f32("heading")? })
    }
    fn write(&self, w: &mut Writer) {
        w.f32(self.heading_rad);
    }
}

/// Record 1015: navigation (position, height, speed and course over ground, heading).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Navigation {
    /// 1 ellipsoid, 2 geoid, 3 chart datum.
    pub vertical_reference: u8,
    pub latitude_rad: f64,
    pub longitude_rad: f64,
    pub horizontal_accuracy_m: f32,
    pub height_m: f32,
    pub vertical_accuracy_m: f32,
    pub speed_over_ground_mps: f32,
    pub course_over_ground_rad: f32,
    pub heading_rad: f32,
}

impl Navigation {
    pub const LEN: usize = 41;
    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        Ok(Self {
            vertical_reference: r.u8("vertical_reference")?,
            latitude_rad: r.f64("latitude")?,
            longitude_rad: r.f64("longitude")?,
            horizontal_accuracy_m: r.f32("horizontal_accuracy")?,
            height_m: r.f32("height")?,
            vertical_accuracy_m: r.f32("vertical_accuracy")?,
            speed_over_ground_mps: r.f32("speed_over_ground")?,
            course_over_ground_rad: r.f32("course_over_ground")?,
            heading_rad: r.f32("heading")?,
        })
    }
    fn write(&self, w: &mut Writer) {
        w.u8(self.vertical_reference);
        w.f64(self.latitude_rad);
        w.f64(self.longitude_rad);
        w.f32(self.horizontal_accuracy_m);
        w.f32(self.height_m);
        w.f32(self.vertical_accuracy_m);
        w.f32(self.speed_over_ground_mps);
        w.f32(self.course_over_ground_rad);
        w.f32(self.heading_rad);
    }
}

/// Record 1016: a burst of attitude samples.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Attitude {
    pub samples: Vec<AttitudeSample>,
}

/// One 1016 sample (18 bytes).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct AttitudeSample {
    /// Milliseconds after the record's DRF time.
    pub dt_ms: u16,
    pub roll_rad: f32,
    pub pitch_rad: f32,
    pub heave_m: f32,
    pub heading_rad: f32,
}

impl Attitude {
    fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let n = r.u8("sample_count")?;
        let n = r.check_count(u64::from(n), 18, "samples")?;
        let mut samples = Vec::with_capacity(n);
        for _ in 0..n {
            samples.push(AttitudeSample {
                dt_ms: r.u16("dt_ms")?,
                roll_rad: r.f32("roll")?,
                pitch_rad: r.f32("pitch")?,
                heave_m: r.f32("heave")?,
                heading_rad: r.f32("heading")?,
            });
        }
        Ok(Self { samples })
    }
    /// At most 255 samples fit in one record; the rest are not written.
    fn write(&self, w: &mut Writer) {
        let n = self.samples.len().min(255);
        w.u8(n as u8);
        for s in self.samples.iter().take(n) {
            w.u16(s.dt_ms);
            w.f32(s.roll_rad);
            w.f32(s.pitch_rad);
            w.f32(s.heave_m);
            w.f32(s.heading_rad);
        }
    }
}
