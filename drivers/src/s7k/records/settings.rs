//! Sonar set-up records: 7000 sonar settings, 7001 configuration.

use serde::{Deserialize, Serialize};

use crate::s7k::S7kError;
use crate::s7k::bytes::{Reader, Writer};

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

    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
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

    pub(super) fn write(&self, w: &mut Writer) {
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
    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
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

    pub(super) fn write(&self, w: &mut Writer) {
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
