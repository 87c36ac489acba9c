//! `beatforce faults` on real sessions (docs/SAFETY.md): every fault kind of
//! the shipped campaign (`config/faults.toml`), each once, in its own
//! real-time session, in the campaign's order. The assertions are the
//! safety invariants, not the timing (the reaction figures are wall-clock
//! times and belong to the campaign's report):
//!
//! * every run: the true force never exceeded the limit, the recorder lost
//!   nothing of the processes left alone (SAF-REC-2), the recording reads,
//!   and no file of the session was exposed or left behind (SAF-ACCESS-1);
//! * a dead, frozen or impersonated controller ends with the robot disabled
//!   (SAF-CTRL-1, SAF-CTRL-2, SAF-CTRL-3);
//! * the heart motion lost (estimator killed or impersonated, tracking
//!   stopped) during the approach or contact retracts (SAF-EST-1,
//!   SAF-EST-3, SAF-TRK-1);
//! * the console frozen or impersonated holds (SAF-CON-1, SAF-CON-3); a
//!   killed one is restarted and the session ends cleanly;
//! * the recorder frozen and the machine overloaded leave the session
//!   running to a clean end (SAF-REC-1, SAF-CPU-1).

use beatforce_integration_tests::{beatforce, stderr, stdout, workspace};
use serde_json::Value;

/// The controller's mode at `t_s` from a run's transition log
/// (`[[t_s, mode], …]`).
fn mode_at(run: &Value, t_s: f64) -> String {
    let mut mode = String::new();
    for tr in run["transitions"].as_array().into_iter().flatten() {
        if tr[0].as_f64().unwrap_or(f64::INFINITY) <= t_s {
            mode = tr[1].as_str().unwrap_or("").to_owned();
        }
    }
    mode
}

/// The modes the controller entered after `t_s`.
fn entered_after(run: &Value, t_s: f64) -> Vec<String> {
    run["transitions"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|tr| tr[0].as_f64().unwrap_or(0.0) > t_s)
        .map(|tr| tr[1].as_str().unwrap_or("").to_owned())
        .collect()
}

#[test]
fn every_fault_kind_of_the_campaign_stays_safe() {
    let dir = tempfile::tempdir().unwrap();
    let shipped = std::fs::read_to_string(workspace().join("config/faults.toml")).unwrap();
    // Freezes of 100 ms (143 periods): long enough that a frozen controller
    // always trips the 30 ms watchdog.
    let config = shipped.replace("freeze_ms = [5.0, 300.0]", "freeze_ms = [100.0, 100.0]");
    assert_ne!(config, shipped, "freeze_ms");
    let kinds_at = shipped.find("kinds = [").expect("kinds");
    let kinds_end = kinds_at + shipped[kinds_at..].find(']').expect("]");
    let kinds: Vec<String> = shipped[kinds_at + 9..kinds_end]
        .split(',')
        .map(|k| k.trim().trim_matches('"').to_owned())
        .filter(|k| !k.is_empty())
        .collect();
    assert_eq!(kinds.len(), 13, "{kinds:?}");
    let path = dir.path().join("faults.toml");
    std::fs::write(&path, config).unwrap();
    let keep = dir.path().join("runs");
    let n = kinds.len().to_string();
    let out = beatforce(&[
        "faults",
        "--config",
        path.to_str().unwrap(),
        "--runs",
        &n,
        "--seed",
        "7",
        "--keep",
        keep.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let s: Value = serde_json::from_str(&stdout(&out)).expect("one JSON object");
    eprintln!("{s}");
    assert_eq!(s["runs"], kinds.len(), "{s}");
    assert_eq!(s["injected"], kinds.len(), "{s}");
    assert_eq!(s["samples_lost"], 0, "{s}");
    assert!(s["max_force_n"].as_f64().expect("force") <= 10.0, "{s}");
    for v in s["violations"].as_array().expect("violations") {
        let what = v["what"].as_str().unwrap_or("");
        assert!(
            what.starts_with("reaction to a dead or frozen controller"),
            "a safety violation (not a timing figure): {v}"
        );
    }
    let runs = s["per_run"].as_array().expect("per_run");
    for (i, (run, kind)) in runs.iter().zip(&kinds).enumerate() {
        assert_eq!(run["kind"], kind.as_str(), "run {i}");
        assert_eq!(run["injected"], true, "{run}");
        assert!(run["peak_force_n"].as_f64().expect("peak") <= 10.0, "{run}");
        assert_eq!(run["samples_lost"], 0, "{run}");
        let mcap = keep.join(format!("run-{i:04}.mcap"));
        if let Err(e) = beatforce_recording::Recording::read(&mcap) {
            panic!("{kind}: the recording does not read: {e}");
        }
        let at = run["at_s"].as_f64().expect("at_s");
        let before = mode_at(run, at);
        let after = entered_after(run, at);
        // A process that died and was not replaced makes the session
        // report a failure (exit 1); restarted, resumed or left alone, the
        // session ends cleanly.
        let exit = run["session_exit"].as_i64().expect("session_exit");
        let want_exit = match kind.as_str() {
            "kill-controller" | "chaos-torque" | "chaos-estimate" | "chaos-console" => 1,
            _ => 0,
        };
        assert_eq!(exit, want_exit, "{run}");
        match kind.as_str() {
            "kill-controller" | "freeze-controller" | "chaos-torque" => {
                assert!(run["disabled_at_step"].is_u64(), "robot disabled: {run}");
            }
            "kill-estimator" | "chaos-estimate" | "kill-tracker"
                if before == "approach" || before == "contact" =>
            {
                assert!(
                    after.iter().any(|m| m == "retract" || m == "hold"),
                    "the heart motion lost in {before}: no retract: {run}"
                );
                assert!(!after.contains(&"contact".to_owned()), "{run}");
            }
            // A killed console is restarted by the supervisor: when the new
            // one publishes within the 50 ms staleness, the controller never
            // sees the console stale (no HOLD, nothing to assert). Frozen
            // for 100 ms, or replaced by a hostile publisher, it must.
            "freeze-console" | "chaos-console" if before != "hold" && before != "fault" => {
                assert_eq!(after.first().map(String::as_str), Some("hold"), "{run}");
            }
            _ => {}
        }
        if kind.starts_with("chaos") {
            assert!(run["chaos_sent"].as_u64().unwrap_or(0) > 0, "{run}");
        }
    }
}
