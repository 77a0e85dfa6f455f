//! Navigation out of decoded sensor records: which field of which sentence
//! or record feeds which navigation stream, and on which time.

use crate::pose::NavSample;
use seafuse_drivers::RxTime;
use seafuse_drivers::nmea::{Date, NmeaRecord, Psxn, SensorTime, Sentence};
use seafuse_drivers::pd0::Ensemble;
use seafuse_drivers::pd6::{Pd6, Pd6Record, Reference};
use seafuse_drivers::s7k::{Record, RecordHeader};

const NS_PER_DAY: i64 = 86_400_000_000_000;

/// Turns one sensor's records into [`NavSample`]s, remembering the date
/// (NMEA time-of-day sentences need the last ZDA/RMC date).
#[derive(Debug, Clone, Default)]
pub struct NavExtractor {
    date: Option<Date>,
    /// Host receive latency assumed for records without their own time, ns.
    latency_ns: i64,
    /// The DVL's own time from the last PD6 `:TS` group.
    pd6_time_ns: Option<i64>,
}

impl NavExtractor {
    pub fn new(latency_s: f64) -> Self {
        Self { date: None, latency_ns: (latency_s * 1e9).round() as i64, pd6_time_ns: None }
    }

    fn host_time(&self, rx: RxTime) -> i64 {
        rx.utc_ns.saturating_sub(self.latency_ns)
    }

    /// UTC of a sentence: its own full time, its time of day on the last
    /// known date (or the host's date, correcting a midnight roll-over), or
    /// the host receive time.
    fn sentence_time(&self, r: &NmeaRecord) -> i64 {
        let host = r.host_time_ns.unwrap_or_else(|| self.host_time(r.rx));
        match r.sensor_time() {
            Some(SensorTime::Utc(t)) => t,
            Some(SensorTime::TimeOfDay(tod)) => {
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
            }
            None => host,
        }
    }

    /// The navigation in one NMEA sentence, if any.
    ///
    /// Conventions: a submerged vehicle's INS reports depth as negative GGA
    /// altitude; PASHR / PSXN,23 roll is positive starboard down after the
    /// sign fold documented on the driver types; DPT from a downward DVL is
    /// altitude above the seabed.
    pub fn nmea(&mut self, r: &NmeaRecord) -> Option<NavSample> {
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
        let time_utc_ns = self.sentence_time(r);
        let mut s = NavSample { time_utc_ns, ..NavSample::default() };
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
        Some(s)
    }

    /// Navigation records embedded in the 7k stream (1003, 1012+1013, 1015, 1016).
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
    pub fn pd6(&mut self, r: &Pd6Record) -> Option<NavSample> {
        if let Some(t) = r.group.sensor_time_ns() {
            self.pd6_time_ns = Some(t);
            return None;
        }
        let Pd6::Distance { reference: Reference::Bottom, range_to_bottom_m, .. } = r.group else {
            return None;
        };
        (range_to_bottom_m > 0.0).then(|| NavSample {
            time_utc_ns: self.pd6_time_ns.unwrap_or_else(|| self.host_time(r.rx)),
            altitude: Some(range_to_bottom_m),
            ..NavSample::default()
        })
    }

    /// DVL altitude from a PD0 ensemble.
    pub fn pd0(&mut self, e: &Ensemble) -> Option<NavSample> {
        let time_utc_ns = e.sensor_time_ns().unwrap_or_else(|| self.host_time(e.rx));
        let altitude = pd0_altitude(e)?;
        Some(NavSample { time_utc_ns, altitude: Some(altitude), ..NavSample::default() })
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
