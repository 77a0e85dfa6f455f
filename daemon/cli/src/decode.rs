//! `seafuse decode`: what a sensor file holds, as a surveyor would look for it.

use anyhow::Context;
use seafuse_drivers::DecodeSummary;
use std::path::PathBuf;
use std::process::ExitCode;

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

/// Decodes a whole recording and tallies it.
pub fn summarize(format: Format, bytes: &[u8]) -> DecodeSummary {
    match format {
        // A recording of a 7k socket holds network frames; a .s7k file does not.
        Format::S7k => {
            let file = seafuse_drivers::s7k::decode_file_summary(bytes);
            if file.total_records() == 0 && !bytes.is_empty() {
                let network = seafuse_drivers::s7k::decode_network_summary(bytes);
                if network.total_records() > 0 {
                    return network;
                }
            }
            file
        }
        Format::Nmea => seafuse_drivers::nmea::decode_nmea_summary(bytes),
        Format::Pd0 => seafuse_drivers::pd0::decode_pd0_summary(bytes),
        Format::Pd6 => seafuse_drivers::pd6::decode_pd6_summary(bytes),
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let bytes = std::fs::read(&args.file)
        .with_context(|| format!("cannot read {}", args.file.display()))?;
    let summary = summarize(args.format, &bytes);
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
