//! `seafuse process`: recorded sonar and navigation files through the same
//! pipeline the vehicle runs, into georeferenced, filtered soundings.

use anyhow::Context;
use seafuse_config::Config;
use seafuse_core::cloud::{Bounds, CloudFormat, CloudLayout, CloudWriter};
use seafuse_core::pipeline::{NavFile, ProcessorCounters, RecordedRun};
use seafuse_core::sounding::{Swath, soundings_cloud, utm_epsg};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration (mounting, filters, ...); MB2250-on-Gavia defaults without it.
    /// Recorded files carry no receive times, so every time stamp is taken
    /// as UTC; a sensor whose clock is known to be off gets
    /// `[time.offset_s] <name> = UTC minus its stamps` (the sonar is
    /// `sonar`, a navigation file is named by its file stem).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The sonar recording (.s7k).
    #[arg(long)]
    sonar: PathBuf,
    /// Navigation files (NMEA log, PD0, PD6); without any, the navigation
    /// records inside the 7k stream are used.
    #[arg(long, num_args = 1..)]
    nav: Vec<PathBuf>,
    /// Soundings out: .xyz (easting northing z, z negative down), .ply, .las or .laz.
    #[arg(long)]
    out: PathBuf,
    /// Write only accepted soundings.
    #[arg(long)]
    accepted_only: bool,
    /// Summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// What `process` did.
#[derive(Debug, serde::Serialize)]
pub struct Summary {
    pub pings: u64,
    pub soundings: u64,
    pub accepted: u64,
    pub no_nav_pings: u64,
    /// Navigation samples taken from the files (or the 7k stream).
    pub nav_samples: u64,
    pub first_ping_utc_ns: Option<i64>,
    pub last_ping_utc_ns: Option<i64>,
    pub span_s: f64,
    pub out: String,
}

/// Swaths handed to the caller at a time: a few megabytes of soundings.
const BATCH_SOUNDINGS: usize = crate::pass::BATCH_SOUNDINGS;

/// Bytes of the sonar file read at a time.
const READ_BYTES: usize = 1 << 20;

/// Runs the pipeline over the files (`seafuse_core::pipeline::RecordedRun`:
/// navigation whole first, then the sonar streamed from disk), handing `f`
/// the swaths in ping order, in batches of about [`BATCH_SOUNDINGS`]
/// soundings. Memory holds the navigation and one batch, never the sonar
/// file or the survey. The same files give the same swaths every pass.
pub fn for_each_batch(
    config: &Config,
    sonar: &Path,
    nav: &[PathBuf],
    mut f: impl FnMut(&[Swath]) -> anyhow::Result<()>,
) -> anyhow::Result<ProcessorCounters> {
    let mut contents = Vec::new();
    for path in nav {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        contents.push(bytes);
    }
    let files: Vec<NavFile> =
        nav.iter().zip(&contents).map(|(path, bytes)| NavFile::at(path, bytes)).collect();
    let mut run = RecordedRun::new(config, &files)?;
    let mut file =
        std::fs::File::open(sonar).with_context(|| format!("cannot read {}", sonar.display()))?;
    let mut buffer = vec![0u8; READ_BYTES];
    let mut batch: Vec<Swath> = Vec::new();
    let mut soundings = 0usize;
    // The first error of `f` (a full disk, say) stops the reading too: the
    // run itself cannot fail, and the rest of a long dive is not worth
    // processing for nothing.
    let failed: std::cell::RefCell<Option<anyhow::Error>> = Default::default();
    let mut take = |s: Swath| {
        if failed.borrow().is_some() {
            return;
        }
        soundings += s.soundings.len();
        batch.push(s);
        if soundings >= BATCH_SOUNDINGS {
            if let Err(e) = f(&batch) {
                *failed.borrow_mut() = Some(e);
            }
            batch.clear();
            soundings = 0;
        }
    };
    loop {
        let n = match file.read(&mut buffer) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e).with_context(|| format!("cannot read {}", sonar.display())),
        };
        run.push_sonar(buffer.get(..n).unwrap_or_default(), &mut take);
        if failed.borrow().is_some() {
            break;
        }
    }
    let counters = run.finish(&mut take);
    if let Some(e) = failed.into_inner() {
        return Err(e);
    }
    if !batch.is_empty() {
        f(&batch)?;
    }
    Ok(counters)
}

/// What the first pass learns for the output's header, and the summary.
#[derive(Default)]
struct Tally {
    swaths: u64,
    soundings: u64,
    accepted: u64,
    written: u64,
    bounds: Bounds,
    zone: Option<i8>,
    first: Option<i64>,
    last: Option<i64>,
}

impl Tally {
    fn add(&mut self, batch: &[Swath], accepted_only: bool) {
        for s in batch {
            self.swaths += 1;
            self.zone = self.zone.or(Some(s.utm_zone));
            self.first = Some(self.first.map_or(s.time_utc_ns, |t| t.min(s.time_utc_ns)));
            self.last = Some(self.last.map_or(s.time_utc_ns, |t| t.max(s.time_utc_ns)));
            for d in &s.soundings {
                let accepted = d.flags.accepted();
                self.soundings += 1;
                self.accepted += u64::from(accepted);
                if accepted || !accepted_only {
                    self.written += 1;
                    self.bounds.add([d.easting, d.northing, -d.depth]);
                }
            }
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let progress = crate::progress::Progress::new(args.json, "process: georeferencing", None);
    let config = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    CloudFormat::from_path(&args.out)?;
    // Two passes over the files, so the survey is never held: the first
    // learns what the header needs before its first point (the count, and
    // for LAS/LAZ the offsets from the bounds), the second writes.
    let mut tally = Tally::default();
    for_each_batch(&config, &args.sonar, &args.nav, |b| {
        tally.add(b, args.accepted_only);
        Ok(())
    })?;
    let epsg = tally.zone.and_then(utm_epsg);
    let mut layout = CloudLayout::of(&soundings_cloud(&[], args.accepted_only), epsg);
    (layout.points, layout.centre) = (tally.written, tally.bounds.centre());
    let mut writer = CloudWriter::create(&args.out, &layout)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let counters = for_each_batch(&config, &args.sonar, &args.nav, |b| {
        writer
            .write(&soundings_cloud(b, args.accepted_only))
            .with_context(|| format!("cannot write {}", args.out.display()))
    })?;
    writer.finish().with_context(|| format!("cannot write {}", args.out.display()))?;
    let no_nav = counters.no_nav;
    let (soundings, accepted, first, last) =
        (tally.soundings, tally.accepted, tally.first, tally.last);
    let summary = Summary {
        pings: tally.swaths + no_nav,
        soundings,
        accepted,
        no_nav_pings: no_nav,
        nav_samples: counters.nav_samples,
        first_ping_utc_ns: first,
        last_ping_utc_ns: last,
        span_s: match (first, last) {
            (Some(a), Some(b)) => (b - a) as f64 / 1e9,
            _ => 0.0,
        },
        out: args.out.display().to_string(),
    };
    progress.finish();
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        eprintln!(
            "{} pings ({} without navigation), {} soundings ({} accepted), {:.1} s -> {}",
            summary.pings,
            summary.no_nav_pings,
            summary.soundings,
            summary.accepted,
            summary.span_s,
            summary.out
        );
    }
    Ok(ExitCode::SUCCESS)
}
