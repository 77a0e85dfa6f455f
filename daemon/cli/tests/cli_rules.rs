//! The command line's rules, for every subcommand: the exit codes are in
//! `--help`; a usage error exits 2; a missing input file exits 3 (health:
//! a missing socket, 5); under `--json` every error is one JSON object on
//! stdout and nothing else is there; without it, stdout carries data only
//! (summaries on stderr), and no progress bar is drawn when stderr is not a
//! terminal.

use serde_json::Value;
use std::process::Command;

const SUBCOMMANDS: [&str; 11] = [
    "demo", "decode", "process", "register", "health", "export", "report", "recover", "grid",
    "colour", "convert",
];

struct Out {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn seafuse(args: &[&str]) -> Out {
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(args).output().unwrap();
    Out {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// stdout is exactly one JSON object, an error with `code`.
fn one_json_error(o: &Out, code: i32, what: &str) -> Value {
    assert_eq!(o.code, Some(code), "{what}: {}\n{}", o.stdout, o.stderr);
    let lines: Vec<&str> = o.stdout.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{what}: one line on stdout: {}", o.stdout);
    let v: Value =
        serde_json::from_str(lines[0]).unwrap_or_else(|e| panic!("{what}: {e}: {}", lines[0]));
    assert_eq!(v["ok"], false, "{what}: {v}");
    assert_eq!(v["exit_code"], code, "{what}: {v}");
    assert!(v["error"].as_str().is_some_and(|e| !e.is_empty()), "{what}: {v}");
    v
}

fn no_drawing(o: &Out, what: &str) {
    assert!(!o.stderr.contains('\r') && !o.stderr.contains('\u{1b}'), "{what}: {:?}", o.stderr);
}

#[test]
fn help_lists_the_exit_codes_for_every_subcommand() {
    let top = seafuse(&["--help"]);
    assert_eq!(top.code, Some(0));
    for sub in SUBCOMMANDS {
        assert!(top.stdout.contains(sub), "{sub} in --help");
        let o = seafuse(&[sub, "--help"]);
        assert_eq!(o.code, Some(0), "{sub}");
        for line in [
            "Exit codes:",
            "0  done",
            "1  failed",
            "2  usage",
            "3  bad file",
            "4  no result",
            "5  unreachable",
        ] {
            assert!(o.stdout.contains(line), "{sub} --help lacks {line:?}: {}", o.stdout);
        }
    }
}

#[test]
fn usage_errors_exit_2_and_are_json_under_json() {
    for sub in SUBCOMMANDS {
        let o = seafuse(&[sub, "--no-such-option"]);
        assert_eq!(o.code, Some(2), "{sub}: {}", o.stderr);
        assert!(o.stdout.is_empty(), "{sub}: usage goes to stderr: {}", o.stdout);
        assert!(o.stderr.contains("--no-such-option"), "{sub}: {}", o.stderr);
        let o = seafuse(&[sub, "--no-such-option", "--json"]);
        let v = one_json_error(&o, 2, sub);
        assert!(v["error"].as_str().unwrap().contains("--no-such-option"), "{sub}: {v}");
    }
    let o = seafuse(&["no-such-command", "--json"]);
    one_json_error(&o, 2, "unknown subcommand");
}

#[test]
fn a_missing_input_exits_3_and_is_one_json_object() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let missing = |name: &str| d.join(name).to_str().unwrap().to_string();
    let out = |name: &str| d.join(name).to_str().unwrap().to_string();
    let cases: Vec<(&str, Vec<String>, &str)> = vec![
        (
            "demo",
            vec!["--scenario".into(), missing("gone.toml"), "--out".into(), out("demo")],
            "gone.toml",
        ),
        ("decode", vec!["--format".into(), "nmea".into(), missing("gone.log")], "gone.log"),
        (
            "process",
            vec!["--sonar".into(), missing("gone.s7k"), "--out".into(), out("x.xyz")],
            "gone.s7k",
        ),
        (
            "register",
            vec!["--model".into(), missing("gone.ply"), "--soundings".into(), missing("gone.xyz")],
            "gone",
        ),
        ("export", vec![missing("gone.mcap"), "--out".into(), out("x.las")], "gone.mcap"),
        ("report", vec![missing("gone.mcap"), "--out".into(), out("report")], "gone.mcap"),
        ("recover", vec![missing("gone.mcap")], "gone.mcap"),
        ("grid", vec![missing("gone.mcap"), "--out".into(), out("x.tif")], "gone.mcap"),
        (
            "colour",
            vec![
                "--cameras".into(),
                missing("gone.xml"),
                "--images".into(),
                missing("photos"),
                "--model".into(),
                missing("pg.ply"),
                "--soundings".into(),
                missing("s.ply"),
                "--out".into(),
                out("c.ply"),
            ],
            "gone.xml",
        ),
        (
            "convert",
            vec![missing("gone.mcap"), "--ros2".into(), "--out".into(), out("r.mcap")],
            "gone.mcap",
        ),
    ];
    for (sub, args, named) in &cases {
        let mut a: Vec<&str> = vec![sub];
        a.extend(args.iter().map(String::as_str));
        let o = seafuse(&a);
        assert_eq!(o.code, Some(3), "{sub}: {}", o.stderr);
        assert!(o.stdout.is_empty(), "{sub}: nothing on stdout: {}", o.stdout);
        assert!(o.stderr.contains(named), "{sub}: names {named}: {}", o.stderr);
        a.push("--json");
        let o = seafuse(&a);
        let v = one_json_error(&o, 3, sub);
        assert!(v["error"].as_str().unwrap().contains(named), "{sub}: {v}");
        no_drawing(&o, sub);
    }
    let sock = missing("nobody.sock");
    let o = seafuse(&["health", "--socket", &sock]);
    assert_eq!(o.code, Some(5), "{}", o.stderr);
    let o = seafuse(&["health", "--socket", &sock, "--json"]);
    one_json_error(&o, 5, "health");
}

#[test]
fn summaries_go_to_stderr_and_data_to_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let xyz = dir.path().join("s.ply");
    let mut c = seafuse_core::cloud::PointCloud::from_positions(
        (0..400)
            .map(|i| {
                [
                    456_000.05 + f64::from(i % 20) * 0.1,
                    3_987_000.05 + f64::from(i / 20) * 0.1,
                    -40.0,
                ]
            })
            .collect(),
    );
    c.set_attribute("uncertainty", seafuse_core::cloud::ScalarKind::F32, vec![0.05; 400]).unwrap();
    seafuse_core::cloud::write_cloud(&xyz, &c, None).unwrap();
    let tif = dir.path().join("s.tif");
    let args = [
        "grid",
        xyz.to_str().unwrap(),
        "--out",
        tif.to_str().unwrap(),
        "--epsg",
        "32633",
        "--cell",
        "0.1",
    ];
    let o = seafuse(&args);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert!(o.stdout.is_empty(), "grid's summary is for a person: {}", o.stdout);
    assert!(o.stderr.contains("seafuse grid:") && o.stderr.contains("S-44"), "{}", o.stderr);
    no_drawing(&o, "grid");
    let mut json = args.to_vec();
    json.push("--json");
    let o = seafuse(&json);
    let v: Value = serde_json::from_str(o.stdout.trim()).unwrap();
    assert_eq!((v["ok"].as_bool(), v["cells"].as_u64()), (Some(true), Some(400)), "{v}");
    assert!(o.stderr.is_empty(), "nothing for a person under --json: {}", o.stderr);

    // Recover's summary is on stderr too.
    let cut = seafuse_fixtures::fixture("mcap/chunk_not_closed.mcap");
    let fixed = dir.path().join("fixed.mcap");
    let o = seafuse(&["recover", cut.to_str().unwrap(), "--out", fixed.to_str().unwrap()]);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert!(o.stdout.is_empty() && o.stderr.contains("->"), "{}\n{}", o.stdout, o.stderr);

    // Decode's answer is the data: on stdout.
    let nmea = seafuse_fixtures::fixture("nmea/gpsd/hemi.log");
    let o = seafuse(&["decode", "--format", "nmea", nmea.to_str().unwrap()]);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert!(o.stdout.contains("GGA"), "{}", o.stdout);
}
