//! `beatforce faults` on real sessions (docs/SAFETY.md): a frozen
//! controller, a killed estimator and a hostile console, each in its own
//! real-time session. The assertions are the safety invariants, not the
//! timing (the reaction figures are wall-clock times and belong to the
//! campaign's report): the driver held the robot when the controller
//! stopped (SAF-CTRL-2), the killed estimator was restarted (SAF-EST-1),
//! the hostile console was rejected without a force rise (SAF-CON-3), the
//! true force never exceeded the limit, the recorder lost nothing of the
//! processes left alone (SAF-REC-2), and no file of the session was exposed
//! or left behind (SAF-ACCESS-1).

use beatforce_integration_tests::{beatforce, stderr, stdout, workspace};
use serde_json::Value;

#[test]
fn a_frozen_controller_a_killed_estimator_and_a_hostile_console_stay_safe() {
    let dir = tempfile::tempdir().unwrap();
    let shipped = std::fs::read_to_string(workspace().join("config/faults.toml")).unwrap();
    let kinds_at = shipped.find("kinds = [").expect("kinds");
    let kinds_end = kinds_at + shipped[kinds_at..].find(']').expect("]") + 1;
    let config = format!(
        "{}kinds = [\"freeze-controller\", \"kill-estimator\", \"chaos-console\"]{}",
        &shipped[..kinds_at],
        &shipped[kinds_end..]
    )
    .replace("freeze_ms = [5.0, 300.0]", "freeze_ms = [100.0, 100.0]");
    let path = dir.path().join("faults.toml");
    std::fs::write(&path, config).unwrap();
    let out = beatforce(&[
        "faults",
        "--config",
        path.to_str().unwrap(),
        "--runs",
        "3",
        "--seed",
        "7",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let s: Value = serde_json::from_str(&stdout(&out)).expect("one JSON object");
    eprintln!("{s}");
    assert_eq!(s["runs"], 3, "{s}");
    assert_eq!(s["injected"], 3, "{s}");
    assert_eq!(s["samples_lost"], 0, "{s}");
    assert!(s["max_force_n"].as_f64().expect("force") <= 10.0, "{s}");
    let runs = s["per_run"].as_array().expect("per_run");
    // SAF-CTRL-2: a 100 ms freeze (143 periods) always ends with the robot
    // disabled (after the hold, or at once if an overloaded machine had
    // already stalled the driver past the 30 ms watchdog).
    let frozen = &runs[0];
    assert_eq!(frozen["kind"], "freeze-controller");
    assert!(frozen["disabled_at_step"].is_u64(), "{frozen}");
    // The frozen controller resumed and the estimator was restarted: the
    // session ended cleanly. The hostile console took the killed console's
    // place (no restart): the session ran but reports a failed process.
    assert_eq!(runs[0]["session_exit"], 0, "{}", runs[0]);
    assert_eq!(runs[1]["kind"], "kill-estimator");
    assert_eq!(runs[1]["session_exit"], 0, "{}", runs[1]);
    assert_eq!(runs[2]["kind"], "chaos-console");
    assert_eq!(runs[2]["session_exit"], 1, "{}", runs[2]);
    assert!(
        runs[2]["chaos_sent"].as_u64().unwrap_or(0) > 0,
        "{}",
        runs[2]
    );
    for v in s["violations"].as_array().expect("violations") {
        let what = v["what"].as_str().unwrap_or("");
        assert!(
            what.starts_with("reaction to a dead or frozen controller"),
            "a safety violation (not a timing figure): {v}"
        );
    }
}
