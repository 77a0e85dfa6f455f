//! Navigation out of decoded sensor records: which field of which sentence
//! or record feeds which navigation stream, and on which time.

use crate::pose::NavSample;
use seafuse_drivers::RxTime;
use seafuse_drivers::nmea::{Date, NmeaRecord, Psxn, SensorTime, Sentence};
use seafuse_drivers::pd0::Ensemble;
use seafuse_drivers::pd6::{Pd6, Pd6Record, Reference};
use seafuse_drivers::s7k::{Record, RecordHeader};

const NS_PER_DAY: i64 = 86_400_000_000_000;

/// Where a navigation sample's time comes from; the processor's clock
/// model turns it into UTC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleTime {
    /// The sensor's own time stamp, on its clock.
    Sensor(i64),
    /// No time of its own: the receive time of its bytes.
    Received(RxTime),
    /// A host time stamp written beside the line by a logger (realtime).
    HostStamped(i64),
}

/// Turns one sensor's records into [`NavSample`]s, remembering the date
/// (NMEA time-of-day sentences need the last ZDA/RMC date).
#[derive(Debug, Clone, Default)]
pub struct NavExtractor {
    date: Option<Date>,
    /// The DVL's own time from the last PD6 `:TS` group.
    pd6_time_ns: Option<i64>,
}

impl NavExtractor {
    pub fn new() -> Self {
        Self::default()
    }

    /// The time of a sentence: its own full time, or its time of day on the
    /// last known date (or the host's date, correcting a midnight
    /// roll-over), or where it has none, the receive (or logger) time.
    fn sentence_time(&self, r: &NmeaRecord) -> SampleTime {
        match self.sentence_sensor_time(r) {
            Some(t) => SampleTime::Sensor(t),
            None => match r.host_time_ns {
                Some(t) => SampleTime::HostStamped(t),
                None => SampleTime::Received(r.rx),
            },
        }
    }

    /// The sensor's own time stamp of a sentence, on its clock, if it has one.
    pub fn sentence_sensor_time(&self, r: &NmeaRecord) -> Option<i64> {
        let host = r.host_time_ns.unwrap_or(r.rx.utc_ns);
        match r.sensor_time()? {
            SensorTime::Utc(t) => Some(t),
            SensorTime::TimeOfDay(tod) => Some({
                let on_date = self.date.and_then(|d| d.utc_ns(tod));
                on_date.unwrap_or_else(|| {
                    let day_start = host.div_euclid(NS_PER_DAY) * NS_PER_DAY;
                    let t = day_start + i64::try_from(tod.nanos).unwrap_or(0);
                    // Nearest to the host time: a fix stamped 23:59:59 received at 00:00:01.
                    if t - host > NS_PER_DAY / 2 {
                        t - NS_PER_DAY
                    } else if host - t > NS_PER_DAY / 2 {
                        t + NS_PER_DAY
                    } else {
                        t
                    }
                })
            }),
        }
    }

    /// Takes the date from ZDA and RMC (NMEA time-of-day sentences need it);
    /// call for every sentence, before [`Self::nmea`] and
    /// [`Self::sentence_sensor_time`].
    pub fn note_date(&mut self, r: &NmeaRecord) {
        if let Sentence::Zda(z) = &r.sentence
            && let Some(d) = z.date()
        {
            self.date = Some(d);
        }
        if let Sentence::Rmc(m) = &r.sentence
            && let Some(d) = m.date
        {
            self.date = Some(d);
        }
    }

    /// The navigation in one NMEA sentence, if any.
    ///
    /// Conventions: a submerged vehicle's INS reports depth as negative GGA
    /// altitude; PASHR / PSXN,23 roll is positive starboard down after the
    /// sign fold documented on the driver types; DPT from a downward DVL is
    /// altitude above the seabed.
    /// `time_utc_ns` of the sample is left 0: the time is the second value.
    pub fn nmea(&mut self, r: &NmeaRecord) -> Option<(NavSample, SampleTime)> {
        self.note_date(r);
        let time = self.sentence_time(r);
        let mut s = NavSample::default();
        match &r.sentence {
            Sentence::Gga(g) => {
                if g.quality == Some(0) {
                    return None;
                }
                s.lat_lon_deg = Some((g.lat?, g.lon?));
                s.depth = g.altitude_m.map(|a| -a);
            }
            Sentence::Gll(g) => s.lat_lon_deg = Some((g.lat?, g.lon?)),
            Sentence::Pashr(p) => {
                s.attitude = Some((
                    p.roll_deg?.to_radians(),
                    p.pitch_deg?.to_radians(),
                    p.heading_deg?.to_radians(),
                ));
            }
            Sentence::Psxn(Psxn::Attitude {
                roll_deg: Some(roll),
                pitch_deg: Some(pitch),
                heading_deg: Some(heading),
                ..
            }) => {
                // PSXN,23 roll is port-up positive: the same as starboard-down.
                s.attitude = Some((roll.to_radians(), pitch.to_radians(), heading.to_radians()));
            }
            Sentence::Dpt(d) => s.altitude = Some(d.depth_m?),
            _ => return None,
        }
        Some((s, time))
    }

    /// Navigation records embedded in the 7k stream (1003, 1012+1013, 1015,
    /// 1016), with `time_utc_ns` set to the sonar's own time stamp.
    pub fn s7k(&mut self, header: &RecordHeader, record: &Record, out: &mut Vec<NavSample>) {
        let Ok(t) = header.time.to_unix_ns() else { return };
        let mut s = NavSample { time_utc_ns: t, ..NavSample::default() };
        match record {
            Record::Position(p) if p.position_type == 0 => {
                s.lat_lon_deg =
                    Some((p.lat_or_northing.to_degrees(), p.lon_or_easting.to_degrees()));
                s.depth = Some(-p.height_m);
            }
            Record::Navigation(n) => {
                s.lat_lon_deg = Some((n.latitude_rad.to_degrees(), n.longitude_rad.to_degrees()));
                s.depth = Some(-f64::from(n.height_m));
            }
            Record::Attitude(a) => {
                for x in &a.samples {
                    out.push(NavSample {
                        time_utc_ns: t + i64::from(x.dt_ms) * 1_000_000,
                        attitude: Some((
                            f64::from(x.roll_rad),
                            f64::from(x.pitch_rad),
                            f64::from(x.heading_rad),
                        )),
                        ..NavSample::default()
                    });
                }
                return;
            }
            _ => return,
        }
        out.push(s);
    }

    /// DVL altitude from PD6 `:BD` range to bottom, on the last `:TS` time.
    pub fn pd6(&mut self, r: &Pd6Record) -> Option<(NavSample, SampleTime)> {
        if let Some(t) = r.group.sensor_time_ns() {
            self.pd6_time_ns = Some(t);
            return None;
        }
        let Pd6::Distance { reference: Reference::Bottom, range_to_bottom_m, .. } = r.group else {
            return None;
        };
        let time = self.pd6_time_ns.map_or(SampleTime::Received(r.rx), SampleTime::Sensor);
        (range_to_bottom_m > 0.0).then(|| {
            (NavSample { altitude: Some(range_to_bottom_m), ..NavSample::default() }, time)
        })
    }

    /// DVL altitude from a PD0 ensemble.
    pub fn pd0(&mut self, e: &Ensemble) -> Option<(NavSample, SampleTime)> {
        let time = e.sensor_time_ns().map_or(SampleTime::Received(e.rx), SampleTime::Sensor);
        let altitude = pd0_altitude(e)?;
        Some((NavSample { altitude: Some(altitude), ..NavSample::default() }, time))
    }
}

/// Altitude above the seabed from bottom track: the mean of the valid
/// beams' ranges (RDI reports them as vertical ranges already).
pub fn pd0_altitude(e: &Ensemble) -> Option<f64> {
    let bt = e.bottom_track.as_ref()?;
    let ranges: Vec<f64> = (0..4)
        .filter_map(|b| bt.range_cm(b))
        .filter(|&cm| cm > 0)
        .map(|cm| f64::from(cm) / 100.0)
        .collect();
    if ranges.is_empty() {
        return None;
    }
    Some(ranges.iter().sum::<f64>() / ranges.len() as f64)
}
