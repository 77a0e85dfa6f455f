//! `seafuse convert LOG.mcap --ros2 --out OUT.mcap [--json]`: the log as a
//! rosbag2-compatible MCAP (`cdr` messages with `ros2msg` schemas), for
//! `ros2 bag play` and ROS 2 tools. The topic → type table is in
//! `seafuse_log`'s `ros2` module.

use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// One file of a seafuse log.
    pub input: PathBuf,
    /// Write ROS 2 messages (the only target so far; required so that a
    /// later target is a new flag, not a changed default).
    #[arg(long, required = true)]
    pub ros2: bool,
    /// Where to write the converted file (must not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// Print the messages per topic as one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let report = seafuse_log::convert_to_ros2(&args.input, &args.out)
        .with_context(|| format!("converting {}", args.input.display()))?;
    if args.json {
        let mut v = serde_json::to_value(&report)?;
        if let Some(o) = v.as_object_mut() {
            o.insert("ok".into(), true.into());
        }
        println!("{v}");
    } else {
        // A summary for a person: stderr, as every command gives it.
        eprintln!("{} -> {} (ROS 2)", args.input.display(), args.out.display());
        for (topic, n) in &report.messages {
            let kind = report.types.get(topic).map(String::as_str).unwrap_or("?");
            eprintln!("  {topic:<28} {n:>8}  {kind}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
