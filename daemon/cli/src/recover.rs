//! `seafuse recover IN.mcap [--out OUT.mcap] [--json]`: rewrite a log cut
//! off by a crash or power loss into a finished MCAP (every complete chunk,
//! a fresh summary and index), so indexed readers and Foxglove open it fast.

use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The cut-off (or any) MCAP file.
    pub input: PathBuf,
    /// Where to write the finished file (must not exist). Default:
    /// `IN.recovered.mcap` next to the input (`X.recovered.ros2.mcap`
    /// for a ROS 2 file `X.ros2.mcap`, which stays out of log listings).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the report as one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let progress = crate::progress::Progress::new(args.json, "recover: reading the log", None);
    let out = args.out.clone().unwrap_or_else(|| recovered_name(&args.input));
    let report = seafuse_log::recover(&args.input, &out)
        .with_context(|| format!("recovering {}", args.input.display()))?;
    progress.finish();
    if args.json {
        let mut v = serde_json::to_value(&report)?;
        if let Some(o) = v.as_object_mut() {
            o.insert("input".into(), args.input.display().to_string().into());
            o.insert("output".into(), out.display().to_string().into());
        }
        println!("{v}");
    } else {
        eprintln!("{} -> {}", args.input.display(), out.display());
        eprintln!(
            "  {} messages, {} metadata, {} attachments recovered",
            report.messages, report.metadata, report.attachments
        );
        for (topic, n) in &report.topics {
            eprintln!("  {topic:<24} {n}");
        }
        if let (Some(a), Some(b)) = (report.first_log_time, report.last_log_time) {
            eprintln!("  log time {a} .. {b} ns ({:.1} s)", (b - a) as f64 * 1e-9);
        }
        if let Some(first) = &report.first_skipped {
            eprintln!(
                "  {} messages on undeclared channels left out; the first: {first}",
                report.skipped
            );
        }
        match (&report.stopped, report.input_finished, report.skipped) {
            (None, true, 0) => eprintln!("  the input was already finished; nothing was lost"),
            (None, true, _) => {
                eprintln!("  the input was finished; only the messages above were left out")
            }
            (Some(why), _, _) => eprintln!("  input stopped: {why}"),
            (None, false, _) => eprintln!("  the input had no footer"),
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `X.recovered.mcap` beside `X.mcap`; `X.recovered.ros2.mcap` beside a
/// ROS 2 file `X.ros2.mcap` (`log.ros2`), so that it stays out of the log
/// directory's list of seafuse logs (`log_files_in`), as its input is.
fn recovered_name(input: &std::path::Path) -> PathBuf {
    let name = input.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let out = match name.strip_suffix(".ros2.mcap") {
        Some(stem) => format!("{stem}.recovered.ros2.mcap"),
        None => {
            let stem = input.file_stem().map(|s| s.to_string_lossy().into_owned());
            format!("{}.recovered.mcap", stem.unwrap_or_default())
        }
    };
    input.with_file_name(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn recovers_the_unclosed_chunk_fixture_and_refuses_to_overwrite() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out.mcap");
        let args = |json| Args {
            input: seafuse_fixtures::fixture("mcap/chunk_not_closed.mcap"),
            out: Some(out.clone()),
            json,
        };
        assert_eq!(run(args(true)).unwrap(), ExitCode::SUCCESS);
        let bytes = std::fs::read(&out).unwrap();
        assert!(bytes.ends_with(b"\x89MCAP0\r\n"), "finished file ends with the magic");
        let err = run(args(false)).unwrap_err();
        assert!(format!("{err:#}").contains("out.mcap"), "{err:#}");
    }

    #[test]
    fn a_recovered_ros2_file_stays_a_ros2_file_by_name() {
        let r = |p: &str| recovered_name(Path::new(p)).display().to_string();
        assert_eq!(r("/l/a_1.mcap"), "/l/a_1.recovered.mcap");
        assert_eq!(r("/l/a_1.ros2.mcap"), "/l/a_1.recovered.ros2.mcap");
        let dir = tempfile::tempdir().unwrap();
        let out = recovered_name(&dir.path().join("a_1.ros2.mcap"));
        std::fs::write(&out, b"").unwrap();
        assert!(seafuse_log::log_files_in(dir.path()).unwrap().is_empty());
    }
}
