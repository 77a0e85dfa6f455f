//! `seafuse decode`: what a sensor file holds, as a surveyor would look for it.

use anyhow::Context;
use seafuse_drivers::DecodeSummary;
use seafuse_drivers::summary::{Summarise, summarise_reader};
use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

/// Bytes read at a time: memory stays this plus what a decoder must
/// buffer for one record, whatever the recording's length.
pub const CHUNK_LEN: usize = 1 << 20;

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Format {
    S7k,
    Nmea,
    Pd0,
    Pd6,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Wire format of the file.
    #[arg(long, value_enum)]
    format: Format,
    /// The recording to read.
    file: PathBuf,
    /// One JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// Decodes a whole recording held in memory and tallies it.
pub fn summarize(format: Format, bytes: &[u8]) -> DecodeSummary {
    let mut s = Summariser::new(format);
    s.push(bytes);
    s.finish()
}

/// Decodes a recording read from `reader` in chunks and tallies it.
pub fn summarize_reader(format: Format, reader: impl Read) -> std::io::Result<DecodeSummary> {
    summarise_reader(Summariser::new(format), reader, CHUNK_LEN)
}

/// The drivers' summariser for each format.
enum Summariser {
    // Two decoders with their buffers' bookkeeping: boxed to keep the enum small.
    S7k(Box<seafuse_drivers::s7k::S7kSummariser>),
    Nmea(seafuse_drivers::nmea::NmeaSummariser),
    Pd0(seafuse_drivers::pd0::Pd0Summariser),
    Pd6(seafuse_drivers::pd6::Pd6Summariser),
}

impl Summariser {
    fn new(format: Format) -> Self {
        match format {
            // A recording of a 7k socket holds network frames; a .s7k file does not.
            Format::S7k => Self::S7k(Box::new(seafuse_drivers::s7k::S7kSummariser::recording())),
            Format::Nmea => Self::Nmea(seafuse_drivers::nmea::NmeaSummariser::new()),
            Format::Pd0 => Self::Pd0(seafuse_drivers::pd0::Pd0Summariser::new()),
            Format::Pd6 => Self::Pd6(seafuse_drivers::pd6::Pd6Summariser::new()),
        }
    }
}

impl Summarise for Summariser {
    fn push(&mut self, chunk: &[u8]) {
        match self {
            Self::S7k(s) => s.push(chunk),
            Self::Nmea(s) => s.push(chunk),
            Self::Pd0(s) => s.push(chunk),
            Self::Pd6(s) => s.push(chunk),
        }
    }

    fn finish(self) -> DecodeSummary {
        match self {
            Self::S7k(s) => (*s).finish(),
            Self::Nmea(s) => s.finish(),
            Self::Pd0(s) => s.finish(),
            Self::Pd6(s) => s.finish(),
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let cannot_read = || format!("cannot read {}", args.file.display());
    let file = std::fs::File::open(&args.file).with_context(cannot_read)?;
    let summary = summarize_reader(args.format, file).with_context(cannot_read)?;
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        print!("{}", table(&args.file.display().to_string(), &summary));
    }
    Ok(ExitCode::SUCCESS)
}

fn table(name: &str, s: &DecodeSummary) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(out, "{name} ({})", s.format);
    let _ = writeln!(out, "  bytes read      {:>12}", s.bytes);
    let _ = writeln!(out, "  bytes skipped   {:>12}", s.skipped_bytes);
    let _ = writeln!(out, "  bad checksums   {:>12}", s.bad_checksum);
    let _ = writeln!(out, "  records         {:>12}", s.total_records());
    for (kind, n) in &s.records {
        let _ = writeln!(out, "    {kind:<14}{n:>12}");
    }
    if s.errors_total > 0 {
        let _ = writeln!(out, "  errors          {:>12}", s.errors_total);
        for e in &s.errors {
            let _ = writeln!(out, "    at byte {:>10}: {}", e.offset, e.reason);
        }
        if s.errors_total > s.errors.len() as u64 {
            let _ = writeln!(out, "    ... {} more", s.errors_total - s.errors.len() as u64);
        }
    }
    out
}
