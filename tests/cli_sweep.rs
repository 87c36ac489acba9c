//! `beatforce sweep` as a user runs it (issue: performance and Monte-Carlo
//! robustness at scale): a small sweep of the shipped paper-fig7 study, its
//! CSV, resuming, determinism across threads, refusing other sweeps' files
//! and bad sweep files.

use beatforce_integration_tests::{beatforce, stderr, stdout};
use serde_json::Value;
use std::path::Path;

const CONFIG: &str = "config/sweeps/paper-fig7-mismatch.toml";
const COLUMNS: usize = 26;

fn sweep(args: &[&str]) -> std::process::Output {
    let mut all = vec!["sweep"];
    all.extend_from_slice(args);
    beatforce(&all)
}

/// Runs a sweep that must succeed and returns its JSON summary.
fn sweep_json(args: &[&str]) -> Value {
    let mut all = args.to_vec();
    all.push("--json");
    let out = sweep(&all);
    assert!(out.status.success(), "{all:?}: {}", stderr(&out));
    serde_json::from_str(&stdout(&out)).expect("stdout is exactly one JSON object")
}

/// A sweep that must fail: exit 2, one line on stderr, nothing on stdout.
fn sweep_error(args: &[&str]) -> String {
    let out = sweep(args);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
    assert!(stdout(&out).is_empty(), "{}", stdout(&out));
    let err = stderr(&out);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    err
}

fn rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let first = lines.next().unwrap();
    assert!(
        first.starts_with("# beatforce-sweep v1 name=paper-fig7-mismatch plant=reduced hash="),
        "{first}"
    );
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), COLUMNS);
    for key in [
        "run",
        "controller",
        "heart",
        "gamma_ratio",
        "beta_ratio",
        "alpha_ratio",
        "noise_n",
        "latency_s",
        "status",
        "phase2_rms_n",
        "phase3_rms_n",
        "peak_force_n",
    ] {
        assert!(header.contains(&key), "{key} in {header:?}");
    }
    lines
        .map(|l| l.split(',').map(str::to_owned).collect::<Vec<_>>())
        .inspect(|r| assert_eq!(r.len(), COLUMNS, "{r:?}"))
        .collect()
}

#[test]
fn a_small_sweep_writes_every_run_and_resumes_without_rerunning() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results.csv");
    let plot = dir.path().join("heatmap.png");
    let out_s = out.to_str().unwrap();
    let plot_s = plot.to_str().unwrap();
    let s = sweep_json(&[
        "--config", CONFIG, "--out", out_s, "--runs", "20", "--plot", plot_s,
    ]);
    assert_eq!(s["runs"], 20);
    assert_eq!(s["done"], 20);
    assert_eq!(s["skipped"], 0);
    assert_eq!(s["plant"], "reduced");
    assert!(s["elapsed_s"].as_f64().unwrap() > 0.0);
    for law in ["kb-dob", "paper"] {
        let c = &s["controllers"][law];
        assert_eq!(c["runs"], 10, "{s}");
        let f = c["stable_fraction"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&f), "{s}");
        assert!(c["worst"]["run"].is_u64(), "{s}");
    }
    // kb-dob holds every draw (the product's law; issue 3's robustness).
    assert_eq!(s["controllers"]["kb-dob"]["stable_fraction"], 1.0, "{s}");
    let p50 = s["controllers"]["kb-dob"]["phase2_rms_n"]["p50"]
        .as_f64()
        .unwrap();
    assert!(p50 > 0.0 && p50 < 0.2, "{s}");
    let png = std::fs::read(&plot).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");

    let first = rows(&out);
    assert_eq!(first.len(), 20);
    for (i, r) in first.iter().enumerate() {
        assert_eq!(r[0], i.to_string(), "rows in run order");
        assert_eq!(r[2], if i % 2 == 0 { "kb-dob" } else { "paper" });
        assert!(
            ["ok", "guard", "diverged"].contains(&r[13].as_str()),
            "{r:?}"
        );
    }
    // The two controllers of a draw meet the same parameters.
    for pair in first.chunks(2) {
        assert_eq!(pair[0][1], pair[1][1]);
        assert_eq!(pair[0][3..13], pair[1][3..13]);
    }
    let bytes = std::fs::read(&out).unwrap();

    // Again: nothing re-run, the same file.
    let again = sweep_json(&["--config", CONFIG, "--out", out_s, "--runs", "20"]);
    assert_eq!(
        (again["done"].as_u64(), again["skipped"].as_u64()),
        (Some(0), Some(20))
    );
    assert_eq!(std::fs::read(&out).unwrap(), bytes);
    assert_eq!(again["controllers"], s["controllers"]);

    // Interrupted: a row lost and the last line cut mid-way. Only those
    // two runs are run again, and the file is the same as before.
    let text = String::from_utf8(bytes.clone()).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines.remove(7);
    let mut damaged = lines.join("\n");
    damaged.truncate(damaged.len() - 25);
    std::fs::write(&out, damaged).unwrap();
    let resumed = sweep_json(&["--config", CONFIG, "--out", out_s, "--runs", "20"]);
    assert_eq!(
        (resumed["done"].as_u64(), resumed["skipped"].as_u64()),
        (Some(2), Some(18))
    );
    assert_eq!(std::fs::read(&out).unwrap(), bytes);

    // More runs extend the sweep: the first 20 rows stay as they were.
    let more = sweep_json(&["--config", CONFIG, "--out", out_s, "--runs", "24"]);
    assert_eq!(
        (more["done"].as_u64(), more["skipped"].as_u64()),
        (Some(4), Some(20))
    );
    let extended = rows(&out);
    assert_eq!(extended.len(), 24);
    assert_eq!(extended[..20], first[..]);
}

#[test]
fn results_do_not_depend_on_the_threads() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("one.csv"), dir.path().join("two.csv"));
    for (path, threads) in [(&a, "1"), (&b, "2")] {
        sweep_json(&[
            "--config",
            CONFIG,
            "--out",
            path.to_str().unwrap(),
            "--runs",
            "16",
            "--threads",
            threads,
        ]);
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn another_sweep_s_or_a_corrupted_file_is_refused_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results.csv");
    let out_s = out.to_str().unwrap();
    sweep_json(&["--config", CONFIG, "--out", out_s, "--runs", "6"]);
    let good = std::fs::read_to_string(&out).unwrap();

    // Another seed is another sweep.
    let other = dir.path().join("other.toml");
    let text =
        std::fs::read_to_string(beatforce_integration_tests::workspace().join(CONFIG)).unwrap();
    assert!(text.contains("seed = 2024"));
    std::fs::write(&other, text.replace("seed = 2024", "seed = 7")).unwrap();
    let e = sweep_error(&[
        "--config",
        other.to_str().unwrap(),
        "--out",
        out_s,
        "--runs",
        "6",
    ]);
    assert!(
        e.contains("results.csv") && e.contains("another sweep"),
        "{e}"
    );
    // So is the same sweep on the other plant.
    let e = sweep_error(&[
        "--config", CONFIG, "--out", out_s, "--plant", "full", "--runs", "6",
    ]);
    assert!(e.contains("another sweep or plant"), "{e}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), good);

    // An edited row.
    let mut lines: Vec<String> = good.lines().map(str::to_owned).collect();
    lines[4] = lines[4].replacen(",kb-dob,", ",paper,", 1);
    std::fs::write(&out, lines.join("\n") + "\n").unwrap();
    let e = sweep_error(&["--config", CONFIG, "--out", out_s, "--runs", "6"]);
    assert!(
        e.contains("line 5") && e.contains("not this sweep's"),
        "{e}"
    );

    // Not a sweep file at all.
    std::fs::write(&out, "t,x,y,z\n0,0,0,0\n").unwrap();
    let e = sweep_error(&["--config", CONFIG, "--out", out_s, "--runs", "6"]);
    assert!(e.contains("not a beatforce sweep results file"), "{e}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "t,x,y,z\n0,0,0,0\n");
}

#[test]
fn bad_sweep_files_and_flags_name_the_file_the_key_and_the_range() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results.csv");
    let out_s = out.to_str().unwrap();
    let base =
        std::fs::read_to_string(beatforce_integration_tests::workspace().join(CONFIG)).unwrap();
    let cases = [
        ("bins = 20", "bins = 20\ncolour = \"red\"", "colour"),
        (
            "gamma_ratio = { min = 0.5, max = 1.5 }",
            "gamma_ratio = { min = -0.5, max = 1.5 }",
            "model.gamma_ratio.min = -0.5 is out of range (0, 10]",
        ),
        (
            "noise_n = { min = 0.6, max = 1.8 }",
            "noise_n = { min = 0.6, max = 12.0 }",
            "sensor.noise_n.max = 12 is out of range [0, 10]",
        ),
        (
            "controllers = [\"kb-dob\", \"paper\"]",
            "controllers = [\"kb-dob\", \"magic\"]",
            "controllers[1] = \"magic\" is out of range",
        ),
        ("runs = 10000", "runs = 0", "runs = 0 is out of range"),
    ];
    for (i, (from, to, want)) in cases.iter().enumerate() {
        assert!(base.contains(from), "{from}");
        let path = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, base.replacen(from, to, 1)).unwrap();
        let e = sweep_error(&["--config", path.to_str().unwrap(), "--out", out_s]);
        assert!(e.contains(&format!("bad{i}.toml: ")), "{e}");
        assert!(e.contains(want), "{want}: {e}");
    }
    let e = sweep_error(&["--config", "config/sweeps/none.toml", "--out", out_s]);
    assert!(e.contains("config/sweeps/none.toml: cannot read"), "{e}");
    let e = sweep_error(&["--config", CONFIG, "--out", out_s, "--runs", "0"]);
    assert!(e.contains("--runs 0"), "{e}");
    let e = sweep_error(&["--config", CONFIG, "--out", out_s, "--threads", "0"]);
    assert!(e.contains("--threads 0"), "{e}");
    assert!(!out.exists(), "no results file for a refused sweep");
}

#[test]
fn the_full_plant_runs_the_same_draws() {
    let dir = tempfile::tempdir().unwrap();
    let (reduced, full) = (dir.path().join("reduced.csv"), dir.path().join("full.csv"));
    sweep_json(&[
        "--config",
        CONFIG,
        "--out",
        reduced.to_str().unwrap(),
        "--runs",
        "2",
    ]);
    let s = sweep_json(&[
        "--config",
        CONFIG,
        "--out",
        full.to_str().unwrap(),
        "--runs",
        "2",
        "--plant",
        "full",
    ]);
    assert_eq!(s["plant"], "full");
    let text = std::fs::read_to_string(&full).unwrap();
    assert!(text.starts_with("# beatforce-sweep v1 name=paper-fig7-mismatch plant=full hash="));
    let r: Vec<Vec<String>> = rows(&reduced);
    let f: Vec<Vec<String>> = text
        .lines()
        .skip(2)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    assert_eq!(f.len(), 2);
    for (a, b) in r.iter().zip(&f) {
        // Same run, same parameters; metrics within the reduced plant's
        // tolerance (3 % + 2 mN, libs/sim reduced.rs).
        assert_eq!(a[..14], b[..14], "{a:?} vs {b:?}");
        for col in [16, 17, 18, 22, 23] {
            let (x, y): (f64, f64) = (a[col].parse().unwrap(), b[col].parse().unwrap());
            assert!(
                (x - y).abs() <= 0.03 * y.abs() + 2e-3,
                "column {col}: {x} vs {y}"
            );
        }
    }
}
