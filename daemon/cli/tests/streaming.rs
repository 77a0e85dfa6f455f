//! `seafuse export` streams: on the nominal demo (the README's `seafuse
//! demo`, with the on-board tracker's corrections) its files are those of
//! the whole survey held in memory and written at once (the library's
//! `read_survey` + `fused_soundings` + `write_cloud`): byte for byte for
//! PLY and XYZ, point for point for LAS and LAZ. And it runs under an
//! address-space limit far below what holding a long dive needs: the demo
//! log given four times over (a 20-minute dive's soundings, 15 million
//! with the model, about 3.5 GB held at the old 240 bytes a sounding).

use seafuse_cli::survey::{self, ModelArgs, SoundingsKind};
use seafuse_core::cloud::{read_las, write_cloud};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

struct Demo {
    _dir: tempfile::TempDir,
    out: PathBuf,
    log: PathBuf,
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// One nominal demo for the tests of this file.
fn demo() -> &'static Demo {
    static DEMO: OnceLock<Demo> = OnceLock::new();
    DEMO.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("demo");
        let demo = Command::new(env!("CARGO_BIN_EXE_seafuse"))
            .args(["demo", "--json", "--out", s(&out)])
            .output()
            .unwrap();
        let r: Value = serde_json::from_slice(&demo.stdout)
            .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&demo.stderr)));
        let log = PathBuf::from(r["processed_log"].as_str().unwrap());
        Demo { _dir: dir, out, log }
    })
}

fn model_args(d: &Demo) -> Vec<String> {
    let m = d.out.join("photogrammetry.ply");
    let p = d.out.join("model_to_utm.txt");
    vec!["--model".into(), s(&m).into(), "--model-to-utm".into(), s(&p).into()]
}

#[test]
fn streamed_export_equals_the_survey_written_whole() {
    let d = demo();
    let dir = tempfile::tempdir().unwrap();
    let new = |ext: &str| dir.path().join(format!("streamed.{ext}"));
    let old = |ext: &str| dir.path().join(format!("whole.{ext}"));
    let exts = ["ply", "xyz", "las", "laz"];
    let mut args: Vec<String> = vec!["export".into(), s(&d.log).into(), "--json".into()];
    args.extend(model_args(d));
    for e in exts {
        args.extend(["--out".into(), s(&new(e)).into()]);
    }
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(&args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["corrections_accepted"].as_u64().unwrap() > 0, "{summary}");

    // The whole survey in memory, as the commands did before they streamed.
    let survey = survey::read_survey(std::slice::from_ref(&d.log)).unwrap();
    let margs = ModelArgs {
        model: Some(d.out.join("photogrammetry.ply")),
        model_to_utm: Some(d.out.join("model_to_utm.txt")),
        config: d.out.join("no-such-config.toml"),
    };
    let model = survey::load_model(&margs, &survey).unwrap().unwrap();
    let fusion = survey::fusion_model(&model).unwrap();
    let soundings =
        survey::fused_soundings(&survey, Some((&model, &fusion)), SoundingsKind::Corrected, false);
    let pg = survey::model_points(&model, &soundings);
    let whole = survey::concat(soundings, pg);
    drop(survey);
    assert_eq!(summary["points"].as_u64(), Some(whole.len() as u64));
    let epsg = summary["epsg"].as_u64().map(|e| e as u32);
    assert!(epsg.is_some(), "{summary}");
    // One format at a time, each pair removed once compared: the demo's
    // clouds run to hundreds of MB, and a CI machine's disk once filled.
    for e in ["ply", "xyz"] {
        write_cloud(&old(e), &whole, epsg).unwrap();
        same_bytes(&new(e), &old(e));
    }
    for e in ["las", "laz"] {
        write_cloud(&old(e), &whole, epsg).unwrap();
        let (a, b) = (read_las(&new(e)).unwrap(), read_las(&old(e)).unwrap());
        remove(&[new(e), old(e)]);
        assert_eq!(a.len(), b.len(), "{e}");
        assert!(a.positions == b.positions && a.colours == b.colours, "{e}: points differ");
        assert_eq!(a.attributes.len(), b.attributes.len(), "{e}");
        for (x, y) in a.attributes.iter().zip(&b.attributes) {
            // Bit for bit: NaN (no model point near) is a value here.
            let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert!(x.name == y.name && x.kind == y.kind, "{e}: {} {}", x.name, y.name);
            assert!(bits(&x.values) == bits(&y.values), "{e}: {} differs", x.name);
        }
    }
}

#[test]
fn streamed_multibeam_ply_and_xyz_equal_the_survey_written_whole() {
    // No LAS and no model: the header's count comes from the swaths'
    // lengths, without their points decoded, and the points once.
    let d = demo();
    let dir = tempfile::tempdir().unwrap();
    let new = |ext: &str| dir.path().join(format!("streamed.{ext}"));
    let old = |ext: &str| dir.path().join(format!("whole.{ext}"));
    let mut args: Vec<String> =
        ["export", s(&d.log), "--source", "multibeam", "--json"].map(String::from).to_vec();
    for e in ["ply", "xyz"] {
        args.extend(["--out".into(), s(&new(e)).into()]);
    }
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(&args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["corrected"].as_u64().unwrap() > 0, "{summary}");
    let survey = survey::read_survey(std::slice::from_ref(&d.log)).unwrap();
    let whole = survey::fused_soundings(&survey, None, SoundingsKind::Corrected, false);
    drop(survey);
    assert_eq!(summary["points"].as_u64(), Some(whole.len() as u64));
    let epsg = summary["epsg"].as_u64().map(|e| e as u32);
    for e in ["ply", "xyz"] {
        write_cloud(&old(e), &whole, epsg).unwrap();
        same_bytes(&new(e), &old(e));
    }
}

/// The two files are equal byte for byte; both are removed after.
fn same_bytes(new: &Path, old: &Path) {
    let (a, b) = (std::fs::read(new).unwrap(), std::fs::read(old).unwrap());
    remove(&[new.to_path_buf(), old.to_path_buf()]);
    assert!(
        a == b,
        "{}: the streamed file differs ({} and {} bytes)",
        new.display(),
        a.len(),
        b.len()
    );
}

fn remove(files: &[PathBuf]) {
    for f in files {
        std::fs::remove_file(f).unwrap();
    }
}

#[test]
fn export_of_a_long_dive_runs_in_bounded_address_space() {
    let d = demo();
    let dir = tempfile::tempdir().unwrap();
    let laz = dir.path().join("long.laz");
    // Four times over: every swath, correction and model point comes four
    // times, as a rotated log of four files would bring them.
    let log = s(&d.log);
    let m = model_args(d);
    let cmd = format!(
        "ulimit -v {}; exec '{}' export '{log}' '{log}' '{log}' '{log}' {} --out '{}' --json",
        1_200 * 1024,
        env!("CARGO_BIN_EXE_seafuse"),
        m.iter().map(|a| format!("'{a}'")).collect::<Vec<_>>().join(" "),
        s(&laz),
    );
    let out = Command::new("sh").args(["-c", &cmd]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    let once = summary["multibeam"].as_u64().unwrap() / 4;
    assert!(once > 2_000_000, "{summary}");
    assert_eq!(
        seafuse_core::cloud::las_point_count(&laz).unwrap(),
        summary["points"].as_u64().unwrap()
    );
}

/// Runs `seafuse export LOG --source multibeam --out …` and returns its summary.
fn export_multibeam(log: &Path, outs: &[PathBuf]) -> Value {
    export_multibeam_with(log, outs, &[])
}

fn export_multibeam_with(log: &Path, outs: &[PathBuf], more: &[&str]) -> Value {
    let mut args: Vec<String> =
        ["export", s(log), "--source", "multibeam", "--json"].map(String::from).to_vec();
    args.extend(more.iter().map(|a| a.to_string()));
    for o in outs {
        args.extend(["--out".into(), s(o).into()]);
    }
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(&args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The value of `key` in the log's `seafuse.totals` record, in place.
fn totals_value<'a>(bytes: &'a mut [u8], key: &str) -> &'a mut [u8] {
    let at = totals_record_at(bytes);
    let mut k = (key.len() as u32).to_le_bytes().to_vec();
    k.extend_from_slice(key.as_bytes());
    let i = (at..bytes.len()).find(|&i| bytes[i..].starts_with(&k)).unwrap() + k.len();
    let len = u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
    &mut bytes[i + 4..i + 4 + len]
}

/// Byte offset of the log's `seafuse.totals` metadata record.
fn totals_record_at(bytes: &[u8]) -> usize {
    let name = b"\x0e\x00\x00\x00seafuse.totals";
    // Opcode, then the record's length, then its name.
    let at = (9..bytes.len() - name.len())
        .find(|&i| bytes[i..].starts_with(name) && bytes[i - 9] == 0x0c)
        .expect("the demo log has its totals");
    at - 9
}

#[test]
fn a_log_read_in_one_pass_gives_the_files_of_one_read_without_totals() {
    // The demo's log carries its totals; the same log cut off before them
    // and recovered has none, and is read in the passes of an older log.
    let d = demo();
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(&d.log).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..totals_record_at(&bytes)]).unwrap();
    let recovered = dir.path().join("recovered.mcap");
    let r = Command::new(env!("CARGO_BIN_EXE_seafuse"))
        .args(["recover", s(&cut), "--out", s(&recovered)])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(seafuse_log::read_totals(&d.log).unwrap().is_some());
    assert!(seafuse_log::read_totals(&recovered).unwrap().is_none());
    let files = |tag: &str| -> Vec<PathBuf> {
        ["ply", "laz"].iter().map(|e| dir.path().join(format!("{tag}.{e}"))).collect()
    };
    let one = export_multibeam(&d.log, &files("one"));
    // Read in one pass, not started again: the notes would say so.
    assert!(!one["notes"].to_string().contains("totals"), "{}", one["notes"]);
    let passes = export_multibeam(&recovered, &files("passes"));
    assert_eq!(one["points"], passes["points"]);
    for (a, b) in files("one").iter().zip(files("passes")) {
        let (a, b) = (std::fs::read(a).unwrap(), std::fs::read(&b).unwrap());
        assert!(a == b, "{}: the files differ", b.len());
    }
}

#[test]
fn totals_that_disagree_with_the_log_are_not_trusted() {
    let d = demo();
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(&d.log).unwrap();
    // One sounding fewer than the file holds, in the record's own digits.
    let digits = totals_value(&mut bytes, "soundings");
    let last = digits.len() - 1;
    digits[last] = if digits[last] == b'0' { b'1' } else { digits[last] - 1 };
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let (good_ply, bad_ply) = (dir.path().join("good.ply"), dir.path().join("bad.ply"));
    let good = export_multibeam(&d.log, std::slice::from_ref(&good_ply));
    let fallback = export_multibeam(&bad, std::slice::from_ref(&bad_ply));
    let notes = fallback["notes"].to_string();
    assert!(notes.contains("disagrees with its messages"), "{notes}");
    assert_eq!(good["points"], fallback["points"]);
    assert!(std::fs::read(&good_ply).unwrap() == std::fs::read(&bad_ply).unwrap());
}

#[test]
fn totals_with_lying_bounds_give_the_las_of_a_log_without_them() {
    // Written as logged, LAS offsets come from the claimed bounds. A box
    // too small shows at the first sounding outside it; a NaN one only as
    // the write fails. Both start again without the totals, and leave no
    // part of the first attempt behind.
    let d = demo();
    let dir = tempfile::tempdir().unwrap();
    let raw = ["--soundings", "raw"];
    let honest = dir.path().join("honest.las");
    let good = export_multibeam_with(&d.log, std::slice::from_ref(&honest), &raw);
    assert!(!good["notes"].to_string().contains("totals"), "{}", good["notes"]);
    let nan = format!("{:016x}", f64::NAN.to_bits());
    for (case, lie) in [("shrunk", None), ("nan", Some(nan.as_bytes()))] {
        let mut bytes = std::fs::read(&d.log).unwrap();
        let hex = totals_value(&mut bytes, "bounds");
        // Six 16-digit groups: lo easting first, hi easting fourth.
        let lo_easting = lie.map_or_else(|| hex[51..67].to_vec(), <[u8]>::to_vec);
        hex[..16].copy_from_slice(&lo_easting);
        let (log, out) = (dir.path().join(format!("{case}.mcap")), dir.path().join("lied.las"));
        std::fs::write(&log, &bytes).unwrap();
        let summary = export_multibeam_with(&log, std::slice::from_ref(&out), &raw);
        let notes = summary["notes"].to_string();
        assert!(notes.contains("exported without the files' totals"), "{case}: {notes}");
        let (a, b) = (read_las(&honest).unwrap(), read_las(&out).unwrap());
        assert!(a.positions == b.positions, "{case}: points differ");
        std::fs::remove_file(&log).unwrap();
        std::fs::remove_file(&out).unwrap();
        let left: Vec<_> =
            std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left, ["honest.las"], "{case}");
    }
}
