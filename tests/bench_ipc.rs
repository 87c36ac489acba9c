//! `beatforce bench ipc`: the shape of its one JSON object, run with tiny
//! sample counts (no figure is asserted: latencies depend on the machine and
//! its load; `docs/PERFORMANCE.md` has the measured ones), its clean-up of
//! the run's iceoryx2 files, and its refusal of bad flags.

use beatforce_integration_tests::{TestPrefix, beatforce, stderr, stdout};
use serde_json::Value;

const TRANSPORTS: [&str; 3] = ["iceoryx2", "uds", "udp"];
const FIGURES: [&str; 4] = ["p50_us", "p99_us", "p999_us", "max_us"];

/// The four figures of `v` exist, are finite and positive, and ordered.
fn check_figures(v: &Value, what: &str) {
    let f: Vec<f64> = FIGURES
        .iter()
        .map(|k| {
            v[k].as_f64()
                .unwrap_or_else(|| panic!("{what}: {k} missing in {v}"))
        })
        .collect();
    for (k, x) in FIGURES.iter().zip(&f) {
        assert!(x.is_finite() && *x > 0.0, "{what}: {k} = {x}");
    }
    assert!(
        f[0] <= f[1] && f[1] <= f[2] && f[2] <= f[3],
        "{what}: percentiles out of order {f:?}"
    );
}

/// A case: figures, and `samples + lost` equal to the messages sent
/// (nothing lost but over UDP).
fn check_case(v: &Value, transport: &str, expected: u64, what: &str) {
    check_figures(v, what);
    let samples = v["samples"].as_u64().expect("samples");
    let lost = v["lost"].as_u64().expect("lost");
    assert_eq!(samples + lost, expected, "{what}: samples + lost");
    if transport != "udp" {
        assert_eq!(lost, 0, "{what}: a lossless transport lost messages");
    }
    assert!(samples > 0, "{what}: no sample");
}

#[test]
fn json_shape_and_clean_up() {
    let prefix = TestPrefix::new("bipc");
    let out = beatforce(&[
        "bench",
        "ipc",
        "--json",
        "--samples",
        "40",
        "--large-samples",
        "6",
        "--warmup",
        "3",
        "--payloads",
        "64,1K,1M",
        "--fanout-payloads",
        "64,1M",
        "--prefix",
        &prefix.0,
    ]);
    assert!(out.status.success(), "bench ipc failed: {}", stderr(&out));
    // The command removed its own files (the guard would hide a leak).
    assert!(
        beatforce_ipc::session_files(&prefix.0, None).is_empty(),
        "iceoryx2 files left behind: {:?}",
        beatforce_ipc::session_files(&prefix.0, None)
    );
    let text = stdout(&out);
    let v: Value = serde_json::from_str(&text).expect("stdout is exactly one JSON object");

    let cores = v["machine"]["cores"].as_u64().expect("machine.cores");
    assert!(cores >= 1);
    assert!(!v["machine"]["kernel"].as_str().expect("kernel").is_empty());
    let polled = cores >= 2;

    let transports = v["transports"].as_object().expect("transports");
    let mut names: Vec<&str> = transports.keys().map(String::as_str).collect();
    names.sort_unstable();
    assert_eq!(names, ["iceoryx2", "udp", "uds"]);
    let payloads = [("64", 40), ("1024", 40), ("1048576", 6)];
    for t in TRANSPORTS {
        let tv = &v["transports"][t];
        if polled {
            // The 64-byte polling case, directly under the transport.
            check_figures(tv, &format!("transports.{t}"));
            assert_eq!(tv["p50_us"], tv["polling"]["64"]["p50_us"]);
        }
        for d in ["polling", "blocking"] {
            if d == "polling" && !polled {
                assert!(
                    tv[d]["skipped"].is_string(),
                    "{t}.{d}: neither run nor skipped"
                );
                continue;
            }
            for (p, n) in payloads {
                let what = format!("transports.{t}.{d}.{p}");
                let c = &tv[d][p];
                check_case(c, t, n, &what);
                if t == "iceoryx2" {
                    check_case(&c["copy_in"], t, n, &format!("{what}.copy_in"));
                } else {
                    let r = c["ratio_to_iceoryx2"]["p50"].as_f64().expect("ratio");
                    assert!(r.is_finite() && r > 0.0, "{what}: ratio {r}");
                }
            }
        }
    }

    let fan = &v["fanout"];
    assert_eq!(fan["subscribers"].as_u64(), Some(3));
    for t in TRANSPORTS {
        let what = format!("fanout.{t}.polling");
        if cores >= 4 {
            check_case(&fan[t]["polling"]["64"], t, 40, &what);
        } else {
            assert!(
                fan[t]["polling"]["skipped"].is_string(),
                "{what}: not skipped"
            );
        }
        for (p, n) in [("64", 40), ("1048576", 6)] {
            let what = format!("fanout.{t}.blocking.{p}");
            let c = &fan[t]["blocking"][p];
            check_case(c, t, n, &what);
            let per = c["per_subscriber"].as_array().expect("per_subscriber");
            assert_eq!(per.len(), 3, "{what}");
            for (i, s) in per.iter().enumerate() {
                check_figures(s, &format!("{what}.per_subscriber[{i}]"));
            }
            let r = c["ratio_to_single_subscriber"]["p50"]
                .as_f64()
                .expect("ratio to one subscriber");
            assert!(r.is_finite() && r > 0.0, "{what}: ratio {r}");
        }
    }

    let targets = v["targets"].as_array().expect("targets");
    assert!(!targets.is_empty());
    for t in targets {
        assert!(t["name"].is_string() && t["met"].is_boolean() && t["value"].is_number());
    }
}

#[test]
fn bad_flags_are_one_line_and_exit_2() {
    for args in [
        &["bench", "ipc", "--payloads", "5M"][..],
        &["bench", "ipc", "--payloads", "64,abc"],
        &["bench", "ipc", "--samples", "0"],
        &[
            "bench",
            "ipc",
            "--payloads",
            "64",
            "--fanout-payloads",
            "1K",
        ],
        &["bench", "ipc", "--prefix", "Bad-Prefix"],
    ] {
        let out = beatforce(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stdout(&out).is_empty(), "{args:?}: wrote to stdout");
        let err = stderr(&out);
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        assert!(!lines.is_empty(), "{args:?}: no message");
        assert!(
            lines[0].contains("error"),
            "{args:?}: first line is not the error: {err}"
        );
    }
}
