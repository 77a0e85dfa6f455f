//! Whole recorded files through the [`Processor`], as `seafuse process` and
//! the Python package run them: navigation first (so every ping finds its
//! fixes), then the sonar. The caller reads the files; this only orders
//! and feeds their bytes, so both front ends give the same soundings.

use super::processor::{Input, Output, Processor, ProcessorCounters, ProcessorError};
use crate::sounding::Swath;
use seafuse_config::{Config, StreamFormat};
use seafuse_drivers::RxTime;

/// One navigation file: the stem of its file name (the sensor's name, so
/// `time.offset_s.ins` applies to `ins.nmea`) and its bytes.
pub struct NavFile<'a> {
    pub stem: &'a str,
    pub bytes: &'a [u8],
}

impl<'a> NavFile<'a> {
    /// The file at `path`, its `bytes` already read: named by its stem,
    /// empty when the stem is not UTF-8 (no sensor offset then applies).
    pub fn at(path: &'a std::path::Path, bytes: &'a [u8]) -> Self {
        NavFile { stem: path.file_stem().and_then(|s| s.to_str()).unwrap_or_default(), bytes }
    }
}

/// Bytes per push, whatever the caller reads at a time: the processor is
/// fed the same chunks whether a file comes whole or streamed.
pub const PUSH_BYTES: usize = 1 << 16;

/// A recording going through the pipeline: its navigation files in whole
/// at the start, then its sonar stream in pieces of any size, each swath
/// handed on as it is made. Holds the navigation and the processor's
/// bounded state, never the sonar stream.
pub struct RecordedRun {
    processor: Processor,
    sonar: usize,
    out: Vec<Output>,
    pending: Vec<u8>,
}

impl RecordedRun {
    /// Feeds the navigation files in; without any, the records inside the
    /// 7k stream navigate.
    pub fn new(config: &Config, nav: &[NavFile<'_>]) -> Result<Self, ProcessorError> {
        let mut inputs: Vec<Input> = Vec::new();
        for (i, file) in nav.iter().enumerate() {
            // Two files of one name, or one named like the sonar, get an index.
            let stem = file.stem;
            let taken = stem.is_empty() || stem == "sonar" || inputs.iter().any(|i| i.name == stem);
            let name = if taken { format!("nav{i}") } else { stem.to_string() };
            inputs.push(Input::sniff(&name, file.bytes));
        }
        inputs.push(Input { name: "sonar".into(), format: StreamFormat::S7k, network: false });

        // Whole files go in navigation first, so the navigation buffer must
        // hold the whole recording rather than the live service's recent window.
        let mut config = config.clone();
        config.georef.nav_history_s = f64::from(u32::MAX);
        let sonar = inputs.len() - 1;
        let mut processor = Processor::new(&config, inputs)?;
        if !nav.is_empty() {
            processor.ignore_navigation(sonar);
            // Nor may its sample cap drop the dive's first fixes before the
            // sonar comes. No stream gets more samples than its files have
            // bytes (a sample takes a sentence of tens of bytes, and holds
            // about as many), so memory follows the input, never a count in it.
            processor.hold_navigation_samples(nav.iter().map(|f| f.bytes.len()).sum());
        }
        let mut run = RecordedRun { processor, sonar, out: Vec::new(), pending: Vec::new() };
        for (i, file) in nav.iter().enumerate() {
            for chunk in file.bytes.chunks(PUSH_BYTES) {
                run.processor.push(i, RxTime::default(), chunk, &mut run.out);
                // Navigation makes no swaths; what it logs is not kept.
                run.out.clear();
            }
        }
        Ok(run)
    }

    /// The next bytes of the sonar stream; `swath` gets each swath made.
    pub fn push_sonar(&mut self, bytes: &[u8], swath: &mut impl FnMut(Swath)) {
        let mut rest = bytes;
        if !self.pending.is_empty() {
            let take = (PUSH_BYTES - self.pending.len()).min(rest.len());
            let (head, tail) = rest.split_at(take);
            self.pending.extend_from_slice(head);
            rest = tail;
            if self.pending.len() < PUSH_BYTES {
                return;
            }
            let chunk = std::mem::take(&mut self.pending);
            self.push(&chunk, swath);
        }
        let mut chunks = rest.chunks_exact(PUSH_BYTES);
        for chunk in &mut chunks {
            self.push(chunk, swath);
        }
        self.pending.extend_from_slice(chunks.remainder());
    }

    fn push(&mut self, chunk: &[u8], swath: &mut impl FnMut(Swath)) {
        self.processor.push(self.sonar, RxTime::default(), chunk, &mut self.out);
        hand_on(&mut self.out, swath);
    }

    /// The end of the sonar stream: the last swaths, and the counters.
    pub fn finish(mut self, swath: &mut impl FnMut(Swath)) -> ProcessorCounters {
        if !self.pending.is_empty() {
            let chunk = std::mem::take(&mut self.pending);
            self.push(&chunk, swath);
        }
        self.processor.finish(&mut self.out);
        hand_on(&mut self.out, swath);
        self.processor.counters().clone()
    }
}

/// Runs the pipeline over a whole sonar recording and its navigation files.
/// Returns the swaths in ping order and the processor's counters.
pub fn process_recorded(
    config: &Config,
    sonar: &[u8],
    nav: &[NavFile<'_>],
) -> Result<(Vec<Swath>, ProcessorCounters), ProcessorError> {
    let mut swaths = Vec::new();
    let mut keep = |s| swaths.push(s);
    let mut run = RecordedRun::new(config, nav)?;
    run.push_sonar(sonar, &mut keep);
    let counters = run.finish(&mut keep);
    Ok((swaths, counters))
}

fn hand_on(out: &mut Vec<Output>, swath: &mut impl FnMut(Swath)) {
    for o in out.drain(..) {
        if let Output::Swath(s) = o {
            swath(s);
        }
    }
}
