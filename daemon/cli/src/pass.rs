//! Passes over a processed log (one or many files, in the order written)
//! that hold one message at a time, so `export` and `report` take a dive of
//! any length in the same memory.
//!
//! A finished log's correction for a ping looks ahead of it
//! (`CorrectionTrack::smoothed_at`), so the small correction track is read
//! first, in a pass of its own ([`read_corrections`]); the swaths then
//! stream past once or twice ([`for_each_batch`]): a cheap pass for what
//! the files' headers need before their first point (counts, bounds), and
//! the pass that fuses and writes. A log whose files carry their totals
//! (`totals.rs`) gives all that without a pass, and the one pass that
//! writes checks them ([`for_each_batch_checked`]).

use crate::totals::Tally;
use anyhow::Context;
use seafuse_core::modem::ModemStatus;
use seafuse_core::onboard::Update;
use seafuse_core::onboard::timeline::CorrectionTrack;
use seafuse_core::onsite::MODEM_TOPIC;
use seafuse_core::sounding::Swath;
use seafuse_log::{Decoded, FileTotals, LogReader, SWATH_TOPIC};
use std::path::{Path, PathBuf};

pub const CORRECTION_TOPIC: &str = "/registration/correction";

/// Soundings per batch of the swath passes: enough to spread the fusion
/// over the cores, few enough to stay a few megabytes.
pub const BATCH_SOUNDINGS: usize = 1 << 16;

/// The log's corrections and what the operator saw at the end.
#[derive(Default)]
pub struct Corrections {
    /// Every correction message, accepted or not, in log order.
    pub corrections: Vec<Update>,
    pub track: CorrectionTrack,
    /// The last `/health/modem` summary, decoded from the bytes as sent.
    pub last_modem: Option<ModemStatus>,
}

/// Reads the corrections and the last modem summary of every file.
pub fn read_corrections(logs: &[PathBuf]) -> anyhow::Result<Corrections> {
    let (c, _) = read(logs, true, None)?;
    Ok(c)
}

/// Hands every swath of the files to `f`, in the order written, in batches
/// of at least [`BATCH_SOUNDINGS`] soundings (the last may be smaller).
/// All swaths must be in one UTM zone: the first one found in another stops
/// the pass. Returns that zone (none: no swath).
pub fn for_each_batch(
    logs: &[PathBuf],
    mut f: impl FnMut(&[Swath]) -> anyhow::Result<()>,
) -> anyhow::Result<Option<i8>> {
    let (_, zone) = read(logs, false, Some(&mut f))?;
    Ok(zone)
}

/// [`for_each_batch`], checking each file against its totals
/// (`totals.rs`) as it streams, and reading its corrections only for
/// that check.
pub fn for_each_batch_checked(
    logs: &[PathBuf],
    check: Check<'_>,
    mut f: impl FnMut(&[Swath]) -> anyhow::Result<()>,
) -> anyhow::Result<Option<i8>> {
    let (_, zone) = read_with(logs, true, Some(&mut f), Some(check))?;
    Ok(zone)
}

/// What a checked pass checks each file against.
#[derive(Debug, Clone, Copy)]
pub struct Check<'a> {
    /// Each file's totals, in the order of the files.
    pub files: &'a [FileTotals],
    /// Their corrections, all files' in log order, and how many each holds.
    pub corrections: &'a [Update],
    pub per_file: &'a [usize],
    /// Also their bounds.
    pub bounds: bool,
}

/// The corrections of a log whose totals are known.
pub fn corrections_of(updates: Vec<Update>) -> Corrections {
    let track = CorrectionTrack::new(&updates);
    Corrections { corrections: updates, track, last_modem: None }
}

/// [`read_corrections`] and [`for_each_batch`] in one pass, for a command
/// that needs nothing from the swaths that depends on the corrections
/// before it writes.
pub fn read_corrections_and_batches(
    logs: &[PathBuf],
    mut f: impl FnMut(&[Swath]) -> anyhow::Result<()>,
) -> anyhow::Result<(Corrections, Option<i8>)> {
    read(logs, true, Some(&mut f))
}

/// [`read_corrections`] and the number of soundings, with the swaths'
/// points not decoded: for files whose headers need only the count.
pub fn read_corrections_and_counts(
    logs: &[PathBuf],
) -> anyhow::Result<(Corrections, Option<i8>, u64)> {
    let mut n = 0;
    let (c, zone) = produce(logs, true, Swaths::Count(&mut n), None)?;
    Ok((c, zone, n))
}

/// What a pass does with the swaths.
enum Swaths<'a> {
    /// Reads past them.
    Skip,
    /// Decodes them and sends them on in batches.
    Send(std::sync::mpsc::SyncSender<Vec<Swath>>),
    /// Counts their soundings, the points not decoded.
    Count(&'a mut u64),
}

type BatchFn<'a> = &'a mut dyn FnMut(&[Swath]) -> anyhow::Result<()>;

/// One pass: the files are read and their swaths decoded on a thread of
/// their own, a few batches ahead (in order), while `f` works on the
/// batch before.
fn read(
    logs: &[PathBuf],
    corrections: bool,
    f: Option<BatchFn<'_>>,
) -> anyhow::Result<(Corrections, Option<i8>)> {
    read_with(logs, corrections, f, None)
}

fn read_with(
    logs: &[PathBuf],
    corrections: bool,
    f: Option<BatchFn<'_>>,
    check: Option<Check<'_>>,
) -> anyhow::Result<(Corrections, Option<i8>)> {
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<Swath>>(2);
        let swaths = f.is_some();
        let out = if swaths { Swaths::Send(tx) } else { Swaths::Skip };
        let reader = scope.spawn(move || produce(logs, corrections, out, check));
        if let Some(f) = f {
            for batch in rx.iter() {
                // On an error the receiver goes, and the reader stops at its next send.
                f(&batch)?;
            }
        }
        drop(rx);
        reader.join().map_err(|_| anyhow::anyhow!("the log reader thread panicked"))?
    })
}

fn produce(
    logs: &[PathBuf],
    corrections: bool,
    mut out: Swaths<'_>,
    check: Option<Check<'_>>,
) -> anyhow::Result<(Corrections, Option<i8>)> {
    let (mut updates, mut last_modem, mut zone) = (Vec::new(), None, None);
    let mut batch: Vec<Swath> = Vec::new();
    let mut soundings = 0;
    let first = logs.first().map_or(Path::new("log"), PathBuf::as_path);
    let mut topics = Vec::new();
    if corrections {
        topics.extend([CORRECTION_TOPIC, MODEM_TOPIC]);
    }
    if !matches!(out, Swaths::Skip) {
        topics.push(SWATH_TOPIC);
    }
    let one_zone = |zone: &mut Option<i8>, utm_zone: i8, ping: u32| {
        let z = *zone.get_or_insert(utm_zone);
        anyhow::ensure!(
            utm_zone == z,
            "{}: swaths in UTM zones {z} and {utm_zone} (ping {ping}); export one zone at a time",
            first.display(),
        );
        Ok(())
    };
    if let Some(c) = check {
        anyhow::ensure!(
            c.files.len() == logs.len(),
            "totals for {} of {} files",
            c.files.len(),
            logs.len()
        );
    }
    let mut corrections_before = 0usize;
    for (i, log) in logs.iter().enumerate() {
        let mut tally = match check {
            Some(c) => {
                let n = c.per_file.get(i).copied().unwrap_or(usize::MAX);
                let end = corrections_before.saturating_add(n);
                let claimed = c.corrections.get(corrections_before..end);
                corrections_before = end;
                let tally = c
                    .files
                    .get(i)
                    .zip(claimed)
                    .map(|(claim, corrections)| Tally::new(log, claim, corrections, c.bounds));
                Some(tally.context("the files' totals do not add up")?)
            }
            None => None,
        };
        let reader = LogReader::open(log)
            .with_context(|| format!("cannot open {}", log.display()))?
            .with_topics(topics.iter().copied());
        for m in reader {
            let m = m.with_context(|| format!("reading {}", log.display()))?;
            if let Swaths::Count(n) = &mut out
                && let Some(c) = m.swath_count()
            {
                let c = c?;
                one_zone(&mut zone, c.utm_zone, c.ping)?;
                **n += c.soundings as u64;
                continue;
            }
            match m.decode()? {
                Decoded::Swath(s) => {
                    if let Some(t) = &mut tally {
                        t.swath(&s)?;
                    }
                    one_zone(&mut zone, s.utm_zone, s.ping)?;
                    soundings += s.soundings.len();
                    batch.push(s);
                    if soundings >= BATCH_SOUNDINGS {
                        let Swaths::Send(tx) = &out else { continue };
                        if tx.send(std::mem::take(&mut batch)).is_err() {
                            // The consumer stopped (its error is the one to report).
                            return Ok((Corrections::default(), zone));
                        }
                        soundings = 0;
                    }
                }
                Decoded::Json(v) if m.topic() == CORRECTION_TOPIC => {
                    if let Some(t) = &mut tally {
                        t.correction(&v)?;
                        continue;
                    }
                    let c = Update::from_json(&v).map_err(|e| {
                        anyhow::anyhow!(
                            "{}: {CORRECTION_TOPIC} message {}: {e}",
                            log.display(),
                            m.sequence
                        )
                    })?;
                    updates.push(c);
                }
                Decoded::Json(v) if m.topic() == MODEM_TOPIC => {
                    last_modem = modem_of(&v).or(last_modem);
                }
                _ => {}
            }
        }
        if let Some(t) = &tally {
            t.finish()?;
        }
    }
    if let Swaths::Send(tx) = &out
        && !batch.is_empty()
    {
        // A send fails only when the consumer stopped on its own error.
        let _ = tx.send(batch);
    }
    let track = CorrectionTrack::new(&updates);
    Ok((Corrections { corrections: updates, track, last_modem }, zone))
}

/// A `/health/modem` message's 48 bytes (its `hex` field), decoded; none
/// when they do not decode (the CRC catches a damaged one).
fn modem_of(v: &serde_json::Value) -> Option<ModemStatus> {
    let hex = v.get("hex").and_then(serde_json::Value::as_str)?;
    let bytes: Option<Vec<u8>> = (0..hex.len() / 2)
        .map(|i| hex.get(2 * i..2 * i + 2).and_then(|b| u8::from_str_radix(b, 16).ok()))
        .collect();
    ModemStatus::decode(&bytes?).ok()
}

/// Every `stride`-th accepted sounding up to `cap`, the stride doubling
/// (every other one kept) each time the cap is reached: a deterministic
/// sample of a survey of any length, all of it when it has fewer.
#[derive(Debug, Clone)]
pub struct Thinned {
    cap: usize,
    stride: u64,
    seen: u64,
    pub points: Vec<[f64; 3]>,
}

impl Thinned {
    pub fn new(cap: usize) -> Self {
        // Even, so halving keeps exactly the multiples of the doubled stride.
        Thinned { cap: (cap.max(2) + 1) & !1, stride: 1, seen: 0, points: Vec::new() }
    }

    pub fn add(&mut self, p: [f64; 3]) {
        if self.seen.is_multiple_of(self.stride) {
            self.points.push(p);
            if self.points.len() >= self.cap {
                let mut k = 0;
                self.points.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.stride *= 2;
            }
        }
        self.seen += 1;
    }

    /// True when every sounding offered was kept.
    pub fn is_whole(&self) -> bool {
        self.stride == 1
    }

    pub fn seen(&self) -> u64 {
        self.seen
    }
}
