//! Samples to raw bytes, with the drivers' encoders: what each sensor
//! would put on its line.
//!
//! - Sonar: per ping, records 7000 (settings), 7004 (beam geometry) and 7027
//!   (raw detections, detected beams only), each in its own 7k network
//!   transmission as on the sonar's TCP data port. Device id
//!   [`SONAR_DEVICE_ID`], 7k time = the sonar's own clock.
//! - INS: NMEA 0183 with talker `IN` at the INS rate: `GGA` (position, time
//!   of day, altitude = −depth), `PASHR` (heading true, roll starboard down
//!   positive, pitch bow up positive), `VTG` (course and speed over ground),
//!   and once per second of INS time a `ZDA` naming that whole second (the
//!   UTC label the PPS edge that began it is paired with, sent with the
//!   first output after the edge as a GNSS-aided INS does). All times are
//!   the INS clock's.
//! - DVL: one Teledyne RDI PD0 ensemble per sample (fixed leader, variable
//!   leader with the DVL clock's time, bottom track with the four vertical
//!   beam ranges in cm, 0 = no bottom lock, and the velocity over ground in
//!   ship coordinates, mm/s), as an ExplorerDVL sends it.
//! - PPS: the drivers' edge ([`pps_edge`]) as the live source logs it,
//!   [`seafuse_drivers::pps::PpsEdge::to_record`].
//! - Garbage faults: the random bytes, on the named sensor's line.

use seafuse_drivers::nmea::{self, Gga, Pashr, Sentence, TimeOfDay, Vtg, Zda};
use seafuse_drivers::s7k::{
    self, BeamGeometry, Detection, Flavour, NetworkEncoder, RawDetection, Record, RecordHeader,
    SevenKTime, SonarSettings,
};

use crate::samples::{DvlSample, InsSample, PpsEdge, SonarPing, StreamEvent};
use crate::scenario::SensorId;
use crate::sim::Sample;
use seafuse_drivers::pd0::{
    self, BAD_VELOCITY, BottomTrack, Ensemble, FixedLeader, VariableLeader,
};

/// The 7k device id the simulated MB2250 uses in its record headers.
pub const SONAR_DEVICE_ID: u32 = 2250;
/// MB2250 centre frequency, Hz.
pub const SONAR_FREQUENCY_HZ: f32 = 2_250_000.0;

/// A piece of a sensor's byte stream as the host receives it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawChunk {
    pub sensor: SensorId,
    /// Host `CLOCK_REALTIME` at the first byte, ns.
    pub host_ns: i64,
    /// Host `CLOCK_MONOTONIC` at the first byte, ns.
    pub host_mono_ns: u64,
    pub bytes: Vec<u8>,
}

/// Stateful encoder for the whole sample stream (network transmission ids,
/// the once-a-second ZDA).
#[derive(Debug, Clone)]
pub struct Wire {
    network: NetworkEncoder,
    last_zda_second: Option<i64>,
    nmea: String,
}

impl Default for Wire {
    fn default() -> Self {
        Self::new()
    }
}

const NS_PER_DAY: i64 = 86_400_000_000_000;

fn time_of_day(ns: i64) -> TimeOfDay {
    TimeOfDay { nanos: ns.rem_euclid(NS_PER_DAY) as u64 }
}

impl Wire {
    pub fn new() -> Self {
        Self { network: NetworkEncoder::default(), last_zda_second: None, nmea: String::new() }
    }

    /// The bytes a sample puts on its line, if it is a byte-stream sample.
    pub fn encode(&mut self, sample: &Sample) -> Option<RawChunk> {
        match sample {
            Sample::Sonar(p, _) => Some(RawChunk {
                sensor: SensorId::Sonar,
                host_ns: p.stamp.host_ns,
                host_mono_ns: p.stamp.host_mono_ns,
                bytes: self.sonar(p),
            }),
            Sample::Ins(s, _) => Some(RawChunk {
                sensor: SensorId::Ins,
                host_ns: s.stamp.host_ns,
                host_mono_ns: s.stamp.host_mono_ns,
                bytes: self.ins(s).into_bytes(),
            }),
            Sample::Event(StreamEvent::Garbage { sensor, host_ns, host_mono_ns, bytes }) => {
                Some(RawChunk {
                    sensor: *sensor,
                    host_ns: *host_ns,
                    host_mono_ns: *host_mono_ns,
                    bytes: bytes.clone(),
                })
            }
            Sample::Dvl(d) => Some(RawChunk {
                sensor: SensorId::Dvl,
                host_ns: d.stamp.host_ns,
                host_mono_ns: d.stamp.host_mono_ns,
                bytes: dvl(d),
            }),
            Sample::Pps(_) | Sample::Event(_) => None,
        }
    }

    /// One ping as 7k network transmissions (7000, 7004, 7027).
    pub fn sonar(&mut self, p: &SonarPing) -> Vec<u8> {
        let mut out = Vec::with_capacity(64 * 1024);
        for record in ping_records(p) {
            let header = RecordHeader::new(
                record.record_type(),
                SONAR_DEVICE_ID,
                SevenKTime::from_unix_ns(p.stamp.sensor_ns),
            );
            let drf = s7k::encode_record(&record, &header, None, Flavour::Reson);
            self.network.encode_into(&drf, 1, &mut out);
        }
        out
    }

    /// One INS output as NMEA sentences.
    pub fn ins(&mut self, s: &InsSample) -> String {
        self.nmea.clear();
        let talker = *b"IN";
        let t = s.stamp.sensor_ns;
        let second = t.div_euclid(1_000_000_000);
        if self.last_zda_second != Some(second) {
            self.last_zda_second = Some(second);
            let (y, m, d) = civil_from_days(t.div_euclid(NS_PER_DAY));
            let zda = Zda {
                time: Some(time_of_day(second * 1_000_000_000)),
                day: Some(d),
                month: Some(m),
                year: u16::try_from(y).ok(),
                zone_hours: Some(0),
                zone_minutes: Some(0),
            };
            nmea::encode_into(&mut self.nmea, talker, &Sentence::Zda(zda));
        }
        let gga = Gga {
            time: Some(time_of_day(t)),
            lat: Some(s.lat_deg),
            lon: Some(s.lon_deg),
            // 6: dead reckoning, which is what a submerged INS is doing.
            quality: Some(6),
            satellites: Some(0),
            hdop: None,
            altitude_m: Some(-s.depth),
            geoid_separation_m: None,
            dgps_age_s: None,
            dgps_station: None,
        };
        nmea::encode_into(&mut self.nmea, talker, &Sentence::Gga(gga));
        let pashr = Pashr {
            time: Some(time_of_day(t)),
            heading_deg: Some(s.heading.to_degrees()),
            heading_true: Some(true),
            roll_deg: Some(s.roll.to_degrees()),
            pitch_deg: Some(s.pitch.to_degrees()),
            heave_m: Some(0.0),
            roll_sd_deg: Some(0.01),
            pitch_sd_deg: Some(0.01),
            heading_sd_deg: Some(0.02),
            aiding: Some(1),
            imu_status: Some(0),
        };
        nmea::encode_into(&mut self.nmea, talker, &Sentence::Pashr(pashr));
        let [ve, vn, _] = s.vel_enu;
        let speed = (ve * ve + vn * vn).sqrt();
        let vtg = Vtg {
            course_true_deg: Some(crate::mission::wrap_2pi(ve.atan2(vn)).to_degrees()),
            course_magnetic_deg: None,
            speed_knots: Some(speed * 3600.0 / 1852.0),
            speed_kmh: Some(speed * 3.6),
            mode: Some('E'),
        };
        nmea::encode_into(&mut self.nmea, talker, &Sentence::Vtg(vtg));
        self.nmea.clone()
    }
}

/// The drivers' PPS edge for a simulated one (its fetch return 50 µs later).
pub fn pps_edge(e: &PpsEdge) -> seafuse_drivers::pps::PpsEdge {
    seafuse_drivers::pps::PpsEdge {
        host_utc_ns: e.host_ns,
        sequence: e.sequence,
        received: seafuse_drivers::rx::RxTime {
            mono_ns: e.host_mono_ns + 50_000,
            utc_ns: e.host_ns + 50_000,
        },
    }
}

/// Records 7000, 7004 and 7027 of one ping.
pub fn ping_records(p: &SonarPing) -> [Record; 3] {
    let settings = SonarSettings {
        sonar_id: u64::from(SONAR_DEVICE_ID),
        ping_number: p.ping,
        multi_ping: 0,
        frequency_hz: SONAR_FREQUENCY_HZ,
        sample_rate_hz: p.sample_rate as f32,
        receiver_bandwidth_hz: 200_000.0,
        tx_pulse_width_s: 20e-6,
        max_ping_rate_hz: 30.0,
        ping_period_s: 0.05,
        range_m: p.max_range,
        power_db: 200.0,
        gain_db: 20.0,
        projector_beamwidth_vertical_rad: p.beam_width,
        projector_beamwidth_horizontal_rad: 120f32.to_radians(),
        rx_beamwidth_rad: p.beam_width,
        bottom_detect_min_range_m: p.min_range,
        bottom_detect_max_range_m: p.max_range,
        absorption_db_km: 600.0,
        sound_velocity_mps: p.sound_speed as f32,
        spreading_db: 30.0,
        ..SonarSettings::default()
    };
    let n = p.beams.len();
    let geometry = BeamGeometry {
        sonar_id: u64::from(SONAR_DEVICE_ID),
        along_track_angle_rad: vec![0.0; n],
        across_track_angle_rad: p.beams.iter().map(|b| b.rx_angle).collect(),
        beamwidth_along_rad: vec![p.beam_width; n],
        beamwidth_across_rad: vec![p.beam_width; n],
        tx_delay_samples: None,
    };
    let detections = p
        .beams
        .iter()
        .filter_map(|b| {
            let point = b.detection_sample?;
            // Magnitude detection near nadir, phase further out.
            let flags = if b.rx_angle.abs() < 15f32.to_radians() { 1 } else { 2 };
            Some(Detection {
                beam: b.beam,
                detection_point: point,
                rx_angle_rad: b.rx_angle,
                flags,
                quality: b.quality,
                uncertainty: b.uncertainty,
                intensity: b.intensity,
                min_limit: (f64::from(p.min_range) * 2.0 / p.sound_speed * p.sample_rate) as f32,
                max_limit: (f64::from(p.max_range) * 2.0 / p.sound_speed * p.sample_rate) as f32,
            })
        })
        .collect();
    let raw = RawDetection {
        sonar_id: u64::from(SONAR_DEVICE_ID),
        ping_number: p.ping,
        sample_rate_hz: p.sample_rate as f32,
        detections,
        ..RawDetection::default()
    };
    [Record::SonarSettings(settings), Record::BeamGeometry(geometry), Record::RawDetection(raw)]
}

/// (year, month, day) of days since 1970-01-01 (Howard Hinnant).
fn civil_from_days(z: i64) -> (i64, u8, u8) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u8;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u8;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

/// One DVL sample as a PD0 ensemble.
pub fn dvl(d: &DvlSample) -> Vec<u8> {
    let ns = d.stamp.sensor_ns;
    let secs = ns.div_euclid(1_000_000_000);
    let (year, month, day) = civil_from_days(secs.div_euclid(86_400));
    let sod = secs.rem_euclid(86_400);
    let hundredths = (ns.rem_euclid(1_000_000_000) / 10_000_000) as u8;
    let rtc = [
        (year % 100) as u8,
        month,
        day,
        (sod / 3600) as u8,
        (sod / 60 % 60) as u8,
        (sod % 60) as u8,
        hundredths,
    ];
    let range_cm = d
        .beam_range
        .map(|r| r.map_or(0u32, |m| (m * 100.0).round().clamp(0.0, 16_777_215.0) as u32));
    let mm_s = |v: f64| (v * 1000.0).round().clamp(-32_767.0, 32_767.0) as i16;
    let locked = d.altitude.is_some();
    let velocity = if locked {
        [mm_s(d.vel_body[1]), mm_s(d.vel_body[0]), mm_s(-d.vel_body[2]), 0]
    } else {
        [BAD_VELOCITY; 4]
    };
    let ensemble = Ensemble {
        fixed_leader: Some(FixedLeader {
            firmware_version: 51,
            beams: 4,
            cells: 0,
            pings_per_ensemble: 1,
            // Ship coordinates (EX bits 3-4 = 10), tilts and bin mapping used.
            coord_transform: 0b0001_0111,
            ..FixedLeader::default()
        }),
        variable_leader: Some(VariableLeader {
            ensemble_number: d.ensemble,
            rtc,
            sound_speed_m_s: 1500,
            ..VariableLeader::default()
        }),
        bottom_track: Some(BottomTrack {
            pings_per_ensemble: 1,
            range_lsw_cm: range_cm.map(|r| (r & 0xFFFF) as u16),
            range_msb: Some(range_cm.map(|r| (r >> 16) as u8)),
            velocity_mm_s: velocity,
            percent_good: if locked { [100; 4] } else { [0; 4] },
            ..BottomTrack::default()
        }),
        ..Ensemble::default()
    };
    pd0::encode_ensemble(&ensemble).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(19_886), (2024, 6, 12));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
    }
}
