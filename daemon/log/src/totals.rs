//! A finished file's totals: what a reader needs before the first point
//! of an export, written by the log writer as the last metadata record of
//! each file it closes or rotates (`seafuse.totals`), and found from the
//! file's summary section with a few seeks.
//!
//! Keys (all strings, as MCAP metadata holds them):
//! - `version`: `1`;
//! - `swaths`, `soundings`, `accepted`: the `/mbes/swath` messages in the
//!   file, their soundings, and those no filter flagged;
//! - `utm_zone`: the zone of the first swath (empty: no swath);
//! - `bounds`, `accepted_bounds`: the bounding box of the soundings'
//!   positions as logged, `[easting, northing, -depth]`, of all of them
//!   and of the accepted ones: six `f64` as 16 hex digits of their bits
//!   (lo then hi), so the values come back exact; empty for none;
//! - `corrections`: every `/registration/correction` message of the file,
//!   as a JSON array of the messages' own JSON, in file order.
//!
//! A file cut off by a crash has no totals, nor has `recover`'s output of
//! a file that lost messages, nor a log from before this record: readers
//! then read the messages as before. A reader still checks the totals
//! against the messages as they stream, since nothing forces a file's
//! writer to have told the truth.

use seafuse_core::cloud::Bounds;
use seafuse_core::onboard::Update;
use seafuse_core::sounding::Swath;
use serde::Deserializer;
use serde::de::{Error, SeqAccess, Visitor};
use serde_json::value::RawValue;
use std::collections::BTreeMap;

/// The topic whose messages a file's totals list (the registration's
/// corrections, `registration.rs`).
pub(crate) const CORRECTION_TOPIC: &str = "/registration/correction";

/// The metadata record's name.
pub const TOTALS_METADATA: &str = "seafuse.totals";

/// The most a totals record may be, as a reader takes it: its corrections
/// are the bulk, and a reader parses them whole before the first point.
/// A file of an hour at one correction a second holds about 3.4 MB of
/// them; a file with more gets no totals and is read in passes.
pub const MAX_TOTALS_BYTES: u64 = 4 << 20;

/// The corrections' JSON text kept for a file's totals: the record's
/// other keys take well under the rest of [`MAX_TOTALS_BYTES`].
pub(crate) const MAX_CORRECTIONS_TEXT: usize = (MAX_TOTALS_BYTES as usize) - (64 << 10);
const VERSION: &str = "1";

/// One file's totals, as [`read_totals`] gives them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FileTotals {
    pub swaths: u64,
    pub soundings: u64,
    pub accepted: u64,
    /// The UTM zone of the file's first swath.
    pub utm_zone: Option<i8>,
    /// Positions as logged, `[easting, northing, -depth]`: all soundings.
    pub bounds: Bounds,
    /// The same of the accepted soundings.
    pub accepted_bounds: Bounds,
    /// The `/registration/correction` messages, in file order.
    pub corrections: Vec<Update>,
}

#[derive(Debug, thiserror::Error)]
pub enum TotalsError {
    #[error("cannot read {file}: {source}")]
    Io { file: String, source: std::io::Error },
    #[error("{file}: {what}")]
    Malformed { file: String, what: String },
}

/// What one swath adds to its file's totals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SwathTotals {
    soundings: u64,
    accepted: u64,
    utm_zone: i8,
    bounds: Bounds,
    accepted_bounds: Bounds,
}

impl SwathTotals {
    pub(crate) fn of(swath: &Swath) -> Self {
        let (mut bounds, mut accepted_bounds) = (Bounds::default(), Bounds::default());
        for s in &swath.soundings {
            let p = [s.easting, s.northing, -s.depth];
            bounds.add(p);
            if s.flags.accepted() {
                accepted_bounds.add(p);
            }
        }
        SwathTotals {
            soundings: swath.soundings.len() as u64,
            accepted: accepted_bounds.points,
            utm_zone: swath.utm_zone,
            bounds,
            accepted_bounds,
        }
    }
}

/// The totals of the file being written, message by message.
#[derive(Debug, Default)]
pub(crate) struct TotalsBuilder {
    totals: FileTotals,
    /// The corrections' JSON array, without its closing bracket.
    corrections: String,
    /// Something went to the file that the totals cannot account for: the
    /// file gets none.
    unknown: bool,
}

impl TotalsBuilder {
    pub(crate) fn add_swath(&mut self, s: Option<SwathTotals>) {
        let Some(s) = s else {
            self.unknown = true;
            return;
        };
        let t = &mut self.totals;
        t.swaths += 1;
        t.soundings += s.soundings;
        t.accepted += s.accepted;
        t.utm_zone.get_or_insert(s.utm_zone);
        t.bounds.merge(&s.bounds);
        t.accepted_bounds.merge(&s.accepted_bounds);
    }

    /// A correction message's bytes, which must be JSON text. Past
    /// [`MAX_CORRECTIONS_TEXT`] the file gets no totals, and what was kept
    /// for them is freed: the writer's memory stays bounded whatever the
    /// file's length.
    pub(crate) fn add_correction(&mut self, encoding: &str, data: &[u8]) {
        if self.unknown {
            return;
        }
        match std::str::from_utf8(data) {
            Ok(text)
                if encoding == "json"
                    && self.corrections.len() + text.len() < MAX_CORRECTIONS_TEXT =>
            {
                self.corrections.push(if self.corrections.is_empty() { '[' } else { ',' });
                self.corrections.push_str(text);
            }
            _ => {
                self.unknown = true;
                self.corrections = String::new();
            }
        }
    }

    /// The metadata record, none when the totals are unknown.
    pub(crate) fn metadata(&self) -> Option<mcap::records::Metadata> {
        if self.unknown {
            return None;
        }
        let t = &self.totals;
        let corrections = if self.corrections.is_empty() {
            "[]".to_string()
        } else {
            format!("{}]", self.corrections)
        };
        let metadata = BTreeMap::from([
            ("version".to_string(), VERSION.to_string()),
            ("swaths".to_string(), t.swaths.to_string()),
            ("soundings".to_string(), t.soundings.to_string()),
            ("accepted".to_string(), t.accepted.to_string()),
            ("utm_zone".to_string(), t.utm_zone.map_or(String::new(), |z| z.to_string())),
            ("bounds".to_string(), bounds_text(&t.bounds)),
            ("accepted_bounds".to_string(), bounds_text(&t.accepted_bounds)),
            ("corrections".to_string(), corrections),
        ]);
        Some(mcap::records::Metadata { name: TOTALS_METADATA.to_string(), metadata })
    }
}

fn bounds_text(b: &Bounds) -> String {
    if b.points == 0 {
        return String::new();
    }
    let v: Vec<String> =
        b.lo.iter().chain(&b.hi).map(|v| format!("{:016x}", v.to_bits())).collect();
    v.join(" ")
}

fn bounds_of(text: &str, points: u64) -> Option<Bounds> {
    if text.is_empty() {
        return (points == 0).then(Bounds::default);
    }
    let v: Vec<f64> = text
        .split(' ')
        .map(|h| u64::from_str_radix(h, 16).ok().filter(|_| h.len() == 16).map(f64::from_bits))
        .collect::<Option<_>>()?;
    let [l0, l1, l2, h0, h1, h2] = v.as_slice() else {
        return None;
    };
    (points > 0).then_some(Bounds { lo: [*l0, *l1, *l2], hi: [*h0, *h1, *h2], points })
}

impl FileTotals {
    /// The totals of a `seafuse.totals` record's keys; `what` is wrong
    /// when a key is missing or does not parse.
    pub fn from_metadata(m: &BTreeMap<String, String>) -> Result<Self, String> {
        let get = |k: &str| m.get(k).ok_or_else(|| format!("no key {k}"));
        if get("version")? != VERSION {
            return Err(format!("version {} (this reader knows {VERSION})", get("version")?));
        }
        let count = |k: &str| -> Result<u64, String> {
            get(k)?.parse().map_err(|_| format!("{k} is not a count"))
        };
        let (soundings, accepted) = (count("soundings")?, count("accepted")?);
        let zone = get("utm_zone")?;
        let utm_zone = if zone.is_empty() {
            None
        } else {
            Some(zone.parse().map_err(|_| "utm_zone is not a zone".to_string())?)
        };
        let bounds = bounds_of(get("bounds")?, soundings).ok_or("bounds do not parse")?;
        let accepted_bounds =
            bounds_of(get("accepted_bounds")?, accepted).ok_or("accepted_bounds do not parse")?;
        let corrections = updates_of(get("corrections")?)
            .map_err(|e| format!("corrections are not an array of corrections: {e}"))?;
        Ok(FileTotals {
            swaths: count("swaths")?,
            soundings,
            accepted,
            utm_zone,
            bounds,
            accepted_bounds,
            corrections,
        })
    }
}

/// The most one correction's JSON may be: the tracker writes about 1 kB.
const MAX_CORRECTION_BYTES: usize = 64 << 10;

/// The corrections' JSON array, read element by element into updates:
/// the text is never a tree of JSON values all at once, and no element
/// larger than [`MAX_CORRECTION_BYTES`] is parsed, so what it takes in
/// memory is bounded by the updates' own size, whatever the text holds.
fn updates_of(text: &str) -> Result<Vec<Update>, serde_json::Error> {
    struct Updates;
    impl<'de> Visitor<'de> for Updates {
        type Value = Vec<Update>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an array of /registration/correction messages")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<Update>, A::Error> {
            let mut updates = Vec::new();
            while let Some(raw) = seq.next_element::<&RawValue>()? {
                let n = updates.len();
                if raw.get().len() > MAX_CORRECTION_BYTES {
                    let len = raw.get().len();
                    return Err(Error::custom(format!(
                        "correction {n} is {len} bytes, more than {MAX_CORRECTION_BYTES}"
                    )));
                }
                let json: serde_json::Value =
                    serde_json::from_str(raw.get()).map_err(Error::custom)?;
                let update = Update::from_json(&json)
                    .map_err(|e| Error::custom(format!("correction {n}: {e}")))?;
                updates.push(update);
            }
            Ok(updates)
        }
    }
    let mut de = serde_json::Deserializer::from_str(text);
    let updates = (&mut de).deserialize_seq(Updates)?;
    de.end()?;
    Ok(updates)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn totals_come_back_from_their_record() {
        let mut b = TotalsBuilder::default();
        let mut bounds = Bounds::default();
        bounds.add([500_000.123_456_789, 6_000_000.1, -30.000_000_000_1]);
        bounds.add([500_010.0, 6_000_001.0, -29.0]);
        b.totals.bounds = bounds;
        b.totals.soundings = 2;
        b.totals.swaths = 1;
        b.totals.utm_zone = Some(-33);
        // As the reader of the messages takes them: the same text, so the
        // same numbers, whatever rounding the JSON parser does.
        let messages = [update(1, true), update(2, false)].map(|u| serde_json::to_vec(&u).unwrap());
        let read = |m: &[u8]| Update::from_json(&serde_json::from_slice(m).unwrap()).unwrap();
        for m in &messages {
            b.add_correction("json", m);
        }
        let m = b.metadata().unwrap();
        let t = FileTotals::from_metadata(&m.metadata).unwrap();
        assert_eq!(t.bounds, bounds);
        assert_eq!(t.accepted_bounds, Bounds::default());
        assert_eq!((t.swaths, t.soundings, t.accepted, t.utm_zone), (1, 2, 0, Some(-33)));
        assert_eq!(t.corrections, messages.map(|m| read(&m)));
    }

    /// An update as the tracker writes one, with every number set.
    fn update(t: i64, accepted: bool) -> Update {
        let mut u: Update =
            serde_json::from_value(serde_json::json!({"time_utc_ns": t, "state": "tracking"}))
                .unwrap();
        u.accepted = accepted;
        u.transform[0][3] = 0.123_456_789_012_345_67;
        u.covariance = (0..36).map(|i| f64::from(i) * 1e-7 / 3.0).collect();
        u.centre_utm = [500_000.1, 6_000_000.2, -30.3];
        u.drift_mps = [1e-3 / 7.0, 0.0, 0.0];
        u.max_extrapolation_s = 30.0;
        u
    }

    #[test]
    fn unknown_messages_leave_a_file_without_totals() {
        let mut b = TotalsBuilder::default();
        b.add_correction("cbor", b"\x01");
        assert!(b.metadata().is_none());
        let mut b = TotalsBuilder::default();
        b.add_swath(None);
        assert!(b.metadata().is_none());
    }

    #[test]
    fn a_file_with_too_many_corrections_gets_no_totals() {
        let mut b = TotalsBuilder::default();
        let one = format!(r#"{{"note":"{}"}}"#, "x".repeat(1000));
        for _ in 0..MAX_CORRECTIONS_TEXT / (one.len() + 1) - 1 {
            b.add_correction("json", one.as_bytes());
        }
        let m = b.metadata().expect("just under the cap");
        assert!(m.metadata["corrections"].len() as u64 <= MAX_TOTALS_BYTES);
        b.add_correction("json", one.as_bytes());
        b.add_correction("json", one.as_bytes());
        assert!(b.metadata().is_none());
        assert_eq!(b.corrections.capacity(), 0, "what was kept for them is freed");
    }

    #[test]
    fn damaged_totals_are_refused() {
        let m = TotalsBuilder::default().metadata().unwrap().metadata;
        assert!(FileTotals::from_metadata(&m).is_ok());
        // One correction far larger than the tracker writes: refused
        // before it is parsed.
        let huge = format!(
            r#"[{{"time_utc_ns":0,"state":"lost","degenerate":[{}""]}}]"#,
            r#""","#.repeat(30_000)
        );
        for (k, v) in [
            ("soundings", "x"),
            ("bounds", "00 11"),
            ("corrections", "{}"),
            ("corrections", "[{}]"),
            ("corrections", "[] []"),
            ("corrections", huge.as_str()),
            ("version", "2"),
        ] {
            let mut bad = m.clone();
            bad.insert(k.to_string(), v.to_string());
            let e = FileTotals::from_metadata(&bad);
            assert!(e.is_err(), "{k} = {}", v.get(..40).unwrap_or(v));
        }
        let mut bad = m.clone();
        bad.remove("accepted");
        assert!(FileTotals::from_metadata(&bad).is_err());
    }
}
