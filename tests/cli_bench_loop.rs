//! `beatforce bench loop`: one short run at 2 kHz through the whole real-time
//! session, checked for the shape of its one JSON object and the
//! consistency of its counts. No timing figure is asserted (they depend on
//! the machine: see docs/PERFORMANCE.md).

use beatforce_integration_tests::{beatforce, stderr, stdout};
use serde_json::Value;

const PROCESSES: [&str; 7] = [
    "recorder",
    "force-controller",
    "heart-estimator",
    "davinci-tracker",
    "console",
    "d2m2-driver",
    "session",
];

#[test]
fn one_rate_for_one_second_reports_every_figure() {
    let o = beatforce(&[
        "bench",
        "loop",
        "--rate-hz",
        "2000",
        "--duration",
        "1",
        "--json",
    ]);
    assert!(o.status.success(), "bench loop failed: {}", stderr(&o));
    let r: Value = serde_json::from_str(&stdout(&o)).unwrap_or_else(|e| {
        panic!("stdout is not one JSON object ({e}): {}", stdout(&o));
    });
    assert_eq!(r["duration_s"], 1.0);
    assert!(r["cores"].as_u64().unwrap() >= 1);
    let rates = r["rates"].as_array().expect("rates");
    assert_eq!(rates.len(), 1, "only --rate-hz");
    let x = &rates[0];
    assert_eq!(x["rate_hz"], 2000.0);
    assert!((x["period_us"].as_f64().unwrap() - 500.0).abs() < 1e-9);
    assert_eq!(x["expected_steps"], 2000);
    // The driver ticks every step of the scenario, late or not.
    let steps = x["steps"].as_u64().expect("steps");
    assert_eq!(steps, 2000, "{x}");
    let misses = x["deadline_misses"].as_u64().expect("deadline_misses");
    assert!(misses <= steps);
    let pct = x["deadline_miss_pct"].as_f64().unwrap();
    assert!((pct - 100.0 * misses as f64 / steps as f64).abs() < 1e-9);
    assert!(x["slips"].as_u64().is_some());
    assert!(x["held_steps"].as_u64().unwrap() <= misses);
    for k in ["period_us_p50", "period_us_p99", "period_us_max"] {
        assert!(x[k].as_f64().unwrap() > 0.0, "{k}: {x}");
    }
    assert!(x["period_us_p50"].as_f64() <= x["period_us_p99"].as_f64());
    assert!(x["period_us_p99"].as_f64() <= x["period_us_max"].as_f64());
    for k in ["p50", "p99", "max"] {
        assert!(x["latency_us"][k].as_f64().is_some(), "latency {k}: {x}");
    }
    let wall_s = x["wall_s"].as_f64().unwrap();
    assert!(wall_s >= 1.0, "a real-time second at least: {wall_s}");

    // The six processes and the supervisor, each with its CPU time.
    let processes = x["processes"].as_array().expect("processes");
    let names: Vec<&str> = processes
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    for name in PROCESSES {
        assert!(names.contains(&name), "{name} in {names:?}");
    }
    let mut total = 0.0;
    for p in processes {
        let cpu_s = p["cpu_s"].as_f64().unwrap_or_else(|| panic!("cpu_s: {p}"));
        assert!(cpu_s >= 0.0, "{p}");
        let pct = p["cpu_pct"].as_f64().unwrap();
        assert!((pct - 100.0 * cpu_s / wall_s).abs() < 1e-9, "{p}");
        total += cpu_s;
    }
    assert!((x["cpu_s_total"].as_f64().unwrap() - total).abs() < 1e-9);
    // Something ran: the driver's plant and the recorder cost CPU.
    assert!(total > 0.0);
}

#[test]
fn bad_flags_are_one_line_errors() {
    for (args, needle) in [
        (&["--rate-hz", "50"][..], "--rate-hz 50"),
        (&["--duration", "0"][..], "--duration 0"),
        (
            &["--config", "no/such/session.toml"][..],
            "no/such/session.toml",
        ),
    ] {
        let o = beatforce(&[&["bench", "loop"][..], args].concat());
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(stdout(&o).is_empty(), "{args:?}");
        let e = stderr(&o);
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
        assert!(e.contains(needle), "{e}");
    }
}
