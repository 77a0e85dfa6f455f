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

/// Runs the pipeline over a sonar recording and its navigation files.
/// Without navigation files the records inside the 7k stream navigate.
/// Returns the swaths in ping order and the processor's counters.
pub fn process_recorded(
    config: &Config,
    sonar: &[u8],
    nav: &[NavFile<'_>],
) -> Result<(Vec<Swath>, ProcessorCounters), ProcessorError> {
    let mut inputs: Vec<Input> = Vec::new();
    for (i, file) in nav.iter().enumerate() {
        // Two files of one name, or one named like the sonar, get an index.
        let stem = file.stem;
        let taken = stem.is_empty() || stem == "sonar" || inputs.iter().any(|i| i.name == stem);
        let name = if taken { format!("nav{i}") } else { stem.to_string() };
        inputs.push(Input::sniff(&name, file.bytes));
    }
    inputs.push(Input { name: "sonar".into(), format: StreamFormat::S7k, network: false });
    let contents: Vec<&[u8]> = nav.iter().map(|f| f.bytes).chain([sonar]).collect();

    // Whole files go in navigation first, so the navigation buffer must hold
    // the whole recording rather than the live service's recent window.
    let mut config = config.clone();
    config.georef.nav_history_s = f64::from(u32::MAX);
    let sonar_index = inputs.len() - 1;
    let mut processor = Processor::new(&config, inputs)?;
    if !nav.is_empty() {
        processor.ignore_navigation(sonar_index);
        // Nor may its sample cap drop the dive's first fixes before the
        // sonar comes. No stream gets more samples than its files have
        // bytes, so memory still follows the input.
        processor.hold_navigation_samples(nav.iter().map(|f| f.bytes.len()).sum());
    }
    let mut out = Vec::new();
    let mut swaths = Vec::new();
    let rx = RxTime::default();
    for (i, bytes) in contents.iter().enumerate() {
        for chunk in bytes.chunks(1 << 16) {
            processor.push(i, rx, chunk, &mut out);
            collect(&mut out, &mut swaths);
        }
    }
    processor.finish(&mut out);
    collect(&mut out, &mut swaths);
    Ok((swaths, processor.counters().clone()))
}

fn collect(out: &mut Vec<Output>, swaths: &mut Vec<Swath>) {
    for o in out.drain(..) {
        if let Output::Swath(s) = o {
            swaths.push(s);
        }
    }
}
