//! Helpers for the integration tests in `tests/*.rs`: they run the real
//! binaries, as a user does.
//!
//! The binaries are the workspace's own, built by the same `cargo test
//! --workspace` invocation into the same target directory as the test
//! executables.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Path of the workspace binary `name` (for instance `beatforce`). Each app
/// package has an integration test of its own, which makes `cargo test
/// --workspace` build its binary before any test runs.
///
/// # Panics
/// If the binary was not built: run the tests with `cargo test --workspace`.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("test executable lives in target/<profile>/deps");
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.exists(),
        "{} not built: run the tests with `cargo test --workspace`",
        path.display()
    );
    path
}

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace root")
        .to_path_buf()
}

/// Runs `beatforce` with `args` from the workspace root.
pub fn beatforce(args: &[&str]) -> Output {
    Command::new(bin("beatforce"))
        .args(args)
        .current_dir(workspace())
        .output()
        .expect("run beatforce")
}

/// The shared data folder next to the workspace (`../shared`), if present.
/// Tests that need it print why they were skipped when it is absent.
pub fn shared_dir() -> Option<PathBuf> {
    let dir = workspace().parent()?.join("shared");
    dir.is_dir().then_some(dir)
}

/// The real in vivo heart-motion recording, or `None` with a notice naming
/// the skipped test. The notice is written to the process's stderr directly,
/// not through `eprintln!`, so that the test harness does not capture it: a
/// skip shows in CI's log even though the test passes.
pub fn invivo_recording(test: &str) -> Option<PathBuf> {
    let path = shared_dir().map(|d| d.join("datasets/heart-motion-invivo/invivo-poi-25fps.csv"));
    match path {
        Some(p) if p.is_file() => Some(p),
        _ => {
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr(),
                "SKIPPED {test}: ../shared/datasets/heart-motion-invivo/ is absent"
            );
            None
        }
    }
}

/// stdout as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub use beatforce_testkit::TestPrefix;

/// The per-axis force metrics `beatforce simulate --json` and the driver
/// report (`axes.{x,y,z}.<metric>`).
pub const AXIS_METRICS: [&str; 4] = [
    "phase2_rms_n",
    "phase2_max_abs_n",
    "phase3_rms_n",
    "peak_force_n",
];

/// The largest difference of any per-axis metric between two `axes`
/// objects, N.
pub fn largest_axis_difference(a: &serde_json::Value, b: &serde_json::Value) -> f64 {
    let mut worst = 0.0f64;
    for axis in ["x", "y", "z"] {
        for key in AXIS_METRICS {
            let x = a[axis][key].as_f64().expect("metric");
            let y = b[axis][key].as_f64().expect("metric");
            worst = worst.max((x - y).abs());
        }
    }
    worst
}
