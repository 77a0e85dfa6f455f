//! `seafuse health`: ask the running service how it is.
//!
//! Exit status: 0 healthy, 1 degraded or failed, 2 unreachable.

use crate::outcome::Code;
use anyhow::Context;
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The service's health socket.
    #[arg(long, default_value = "/run/seafuse/health.sock")]
    socket: PathBuf,
    /// Every answer as one JSON object instead of tables.
    #[arg(long)]
    json: bool,
}

const REQUESTS: [&str; 7] =
    ["status", "sensors", "time", "filters", "registration", "log", "coverage"];

/// Sends each request on one connection and collects the answers.
pub fn query(socket: &std::path::Path) -> anyhow::Result<serde_json::Map<String, Value>> {
    let stream = UnixStream::connect(socket)
        .with_context(|| format!("cannot reach seafused at {}", socket.display()))?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    stream.set_write_timeout(Some(Duration::from_secs(5)))?;
    let mut writer = stream.try_clone()?;
    let mut reader = BufReader::new(stream);
    let mut answers = serde_json::Map::new();
    for r in REQUESTS {
        writeln!(writer, "{{\"request\":\"{r}\"}}")?;
        let mut line = String::new();
        reader.read_line(&mut line).with_context(|| format!("no answer to {r}"))?;
        let v: Value = serde_json::from_str(&line).with_context(|| format!("bad answer to {r}"))?;
        answers.insert(r.to_string(), v);
    }
    Ok(answers)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let answers = match query(&args.socket) {
        Ok(a) => a,
        Err(e) => {
            if args.json {
                println!(
                    "{}",
                    serde_json::json!({"ok": false, "state": "unreachable", "error": format!("{e:#}"), "exit_code": Code::Unreachable as u8})
                );
            } else {
                eprintln!("seafuse health: {e:#}");
            }
            return Ok(Code::Unreachable.exit());
        }
    };
    let state = answers
        .get("status")
        .and_then(|s| s.get("state"))
        .and_then(Value::as_str)
        .unwrap_or("unknown");
    let healthy = state == "ok";
    if args.json {
        println!("{}", Value::Object(answers));
    } else {
        print!("{}", table(&answers));
    }
    Ok(if healthy { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

fn num(v: &Value, key: &str) -> String {
    match v.get(key) {
        Some(Value::Number(n)) => {
            if let Some(f) = n.as_f64().filter(|_| !n.is_i64() && !n.is_u64()) {
                format!("{f:.2}")
            } else {
                n.to_string()
            }
        }
        Some(Value::Bool(b)) => b.to_string(),
        Some(Value::String(s)) => s.clone(),
        Some(Value::Null) | None => "-".into(),
        Some(other) => other.to_string(),
    }
}

fn table(a: &serde_json::Map<String, Value>) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let empty = Value::Null;
    let status = a.get("status").unwrap_or(&empty);
    let _ = writeln!(
        out,
        "seafused: {}   uptime {} s",
        num(status, "state").to_uppercase(),
        num(status, "uptime_s")
    );
    if let Some(reasons) = status.get("reasons").and_then(Value::as_array) {
        for r in reasons {
            let _ = writeln!(out, "  ! {}", r.as_str().unwrap_or(""));
        }
    }
    if let Some(p) = status.get("pipeline") {
        let _ = writeln!(
            out,
            "pipeline: {} pings, {} soundings, {} without navigation, latency p50 {} ms p99 {} ms",
            num(p, "pings"),
            num(p, "soundings"),
            num(p, "no_nav_pings"),
            num(p, "latency_p50_ms"),
            num(p, "latency_p99_ms")
        );
    }
    let _ = writeln!(
        out,
        "{:<12} {:<6} {:>5} {:>8} {:>9} {:>8} {:>8} {:>9}",
        "sensor", "kind", "conn", "rate Hz", "age s", "errors", "skipped", "reconnect"
    );
    for s in a
        .get("sensors")
        .and_then(|s| s.get("sensors"))
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
    {
        let _ = writeln!(
            out,
            "{:<12} {:<6} {:>5} {:>8} {:>9} {:>8} {:>8} {:>9}",
            num(s, "name"),
            num(s, "kind"),
            num(s, "connected"),
            num(s, "message_rate_hz"),
            num(s, "last_message_age_s"),
            num(s, "decode_errors"),
            num(s, "skipped_bytes"),
            num(s, "reconnects")
        );
    }
    if let Some(t) = a.get("time").and_then(|t| t.get("time")) {
        let _ = writeln!(out, "time: PPS {}", num(t, "pps_state"));
        for c in t.get("clocks").and_then(Value::as_array).into_iter().flatten() {
            let _ = writeln!(
                out,
                "  {:<10} {:<9} {:<13} offset {} s, drift {} ppm, ±{} s",
                num(c, "sensor"),
                num(c, "state"),
                num(c, "quality"),
                num(c, "offset_s"),
                num(c, "drift_ppm"),
                num(c, "uncertainty_s")
            );
        }
    }
    let _ = write!(out, "filters:");
    for f in a
        .get("filters")
        .and_then(|f| f.get("filters"))
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
    {
        let _ = write!(out, " {} {}/{}", num(f, "filter"), num(f, "flagged"), num(f, "seen"));
    }
    let _ = writeln!(out);
    if let Some(r) = a.get("registration").and_then(|r| r.get("registration")) {
        let _ = writeln!(
            out,
            "registration: {} (fitness {}, inlier RMSE {})",
            num(r, "state"),
            num(r, "fitness"),
            num(r, "inlier_rmse")
        );
    }
    if let Some(c) = a.get("coverage").and_then(|c| c.get("coverage")) {
        let pct = c.get("covered_fraction").and_then(Value::as_f64).unwrap_or(0.0) * 100.0;
        let gap = match (
            c.get("largest_gap_area_m2").and_then(Value::as_f64),
            c.get("largest_gap_centre").and_then(Value::as_array),
        ) {
            (Some(a), Some(p)) => format!(
                "largest gap {a:.1} m² at ({}, {}) m",
                p.first().and_then(Value::as_f64).map_or("?".into(), |v| format!("{v:.1}")),
                p.get(1).and_then(Value::as_f64).map_or("?".into(), |v| format!("{v:.1}"))
            ),
            _ => "no gap".to_string(),
        };
        let _ = writeln!(
            out,
            "coverage: {} {pct:.1} % of {} m² at >= {} soundings per {} m cell, {gap} (model frame, {})",
            num(c, "state"),
            num(c, "footprint_area_m2"),
            num(c, "min_soundings"),
            num(c, "cell_m"),
            num(c, "frame")
        );
        for line in c.get("map").and_then(Value::as_array).into_iter().flatten() {
            let _ = writeln!(out, "  |{}", line.as_str().unwrap_or(""));
        }
        let _ = writeln!(out, "change: {}", change_line(c.get("change")));
    }
    if let Some(l) = a.get("log").and_then(|l| l.get("log")) {
        let _ = writeln!(
            out,
            "log: {} {} ({} bytes, {} chunks, {} bytes free){}",
            num(l, "state"),
            num(l, "file"),
            num(l, "bytes"),
            num(l, "chunks"),
            num(l, "disk_free_bytes"),
            l.get("error")
                .and_then(Value::as_str)
                .map(|e| format!(" ERROR: {e}"))
                .unwrap_or_default()
        );
        let _ = writeln!(
            out,
            "     queue {} KiB, {} processed dropped, {} stops, {} messages lost{}",
            num(l, "queued_kib"),
            num(l, "dropped_processed"),
            num(l, "failures"),
            num(l, "lost_messages"),
            l.get("last_error")
                .and_then(Value::as_str)
                .map(|e| format!("; last error: {e}"))
                .unwrap_or_default()
        );
    }
    out
}

/// The live change summary in one line (see `seafuse_core::change::ChangeView`).
fn change_line(c: Option<&Value>) -> String {
    let Some(c) = c else { return "not reported".into() };
    let f = |v: Option<&Value>| v.and_then(Value::as_f64);
    let (Some(mean), Some(s)) =
        (f(c.get("mean_distance_m")), c.get("summary").filter(|s| !s.is_null()))
    else {
        return "unknown until the on-board registration corrects and fuses soundings".into();
    };
    let largest = match (
        f(s.get("largest_change_m")),
        s.get("largest_change_at").and_then(Value::as_array),
    ) {
        (Some(d), Some(p)) => format!(
            ", largest {d:+.3} m at ({}, {}) m",
            f(p.first()).map_or("?".into(), |v| format!("{v:.1}")),
            f(p.get(1)).map_or("?".into(), |v| format!("{v:.1}"))
        ),
        _ => String::new(),
    };
    format!(
        "mean distance to the model {mean:+.3} m over {} soundings; {} of {} cells ({} m) changed beyond {}x the combined uncertainty ({} above, {} below){largest}",
        num(c, "soundings"),
        num(s, "changed_cells"),
        num(s, "cells"),
        num(s, "cell_m"),
        num(s, "k"),
        num(s, "changed_above"),
        num(s, "changed_below"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn change_line_says_unknown_then_the_numbers() {
        let view = seafuse_core::change::ChangeView::default();
        let v = serde_json::to_value(&view).unwrap();
        assert!(change_line(Some(&v)).starts_with("unknown until"), "{}", change_line(Some(&v)));
        let mut g = seafuse_core::change::ChangeGrid::new(Default::default()).unwrap();
        for k in 0..20 {
            g.add(0.1 + f64::from(k) * 0.01, 0.1, 0.4, 0.05, 0.01);
        }
        let line = change_line(Some(&serde_json::to_value(g.view()).unwrap()));
        assert!(line.contains("mean distance to the model +0.400 m over 20 soundings"), "{line}");
        assert!(line.contains("1 of 1 cells"), "{line}");
        assert!(line.contains("largest +0.400 m at (0.2, 0.2) m"), "{line}");
    }
}
