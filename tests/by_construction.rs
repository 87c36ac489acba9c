//! The hazard-table rows that hold by construction (docs/SAFETY.md), checked
//! so that a change cannot quietly break them: no deadline reads the wall
//! clock (SAF-CLK-1), and iceoryx2's `dev_permissions` feature, which makes
//! every resource world-accessible, is not enabled anywhere in the
//! dependency graph (SAF-ACCESS-2).

use beatforce_integration_tests::workspace;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// Every `.rs` file under `dir` (build output excluded).
fn sources(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n != "target") {
                sources(&p, out);
            }
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// SAF-CLK-1: the product's code measures time with `CLOCK_MONOTONIC`
/// only (`beatforce_ipc::monotonic_now_ns`, `std::time::Instant`): a jump of
/// the wall clock moves no deadline, no staleness check and no timestamp.
#[test]
fn saf_clk_1_no_code_reads_the_wall_clock() {
    let root = workspace();
    let mut files = Vec::new();
    for dir in ["apps", "libs", "ipc"] {
        sources(&root.join(dir), &mut files);
    }
    assert!(files.len() > 50, "the sources: {}", files.len());
    let wall = [
        "SystemTime",
        "UNIX_EPOCH",
        "CLOCK_REALTIME",
        "chrono::",
        "gettimeofday",
    ];
    let mut found = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            for w in wall {
                if code.contains(w) {
                    found.push(format!("{}:{}: {w}", f.display(), n + 1));
                }
            }
        }
    }
    assert!(found.is_empty(), "wall-clock reads:\n{}", found.join("\n"));
    // And the product's clock is the monotonic one.
    let clock = std::fs::read_to_string(root.join("ipc/src/clock.rs")).unwrap();
    assert!(clock.contains("CLOCK_MONOTONIC"), "ipc/src/clock.rs");
}

/// SAF-ACCESS-2: `cargo metadata` resolves the workspace's features; no
/// iceoryx2 crate has `dev_permissions` on.
#[test]
fn saf_access_2_iceoryx2_dev_permissions_is_never_enabled() {
    // The host's graph only (the other platforms' crates are not in the
    // offline registry cache, and are not built here).
    let rustc = Command::new("rustc")
        .arg("-vV")
        .output()
        .expect("rustc -vV");
    let host = String::from_utf8_lossy(&rustc.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_owned))
        .expect("rustc -vV: host");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--offline", "--locked"])
        .args(["--filter-platform", &host])
        .current_dir(workspace())
        .output()
        .expect("cargo metadata");
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata JSON");
    let nodes = meta["resolve"]["nodes"].as_array().expect("resolve.nodes");
    let iceoryx: Vec<&Value> = nodes
        .iter()
        .filter(|n| n["id"].as_str().is_some_and(|id| id.contains("iceoryx2")))
        .collect();
    assert!(!iceoryx.is_empty(), "iceoryx2 is in the graph");
    for n in iceoryx {
        let features: Vec<&str> = n["features"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(Value::as_str)
            .collect();
        assert!(
            !features.contains(&"dev_permissions"),
            "{}: {features:?}",
            n["id"]
        );
    }
}
