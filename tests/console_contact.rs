//! The console scenario in lockstep: `d2m2-driver` + `force-controller` +
//! `console` (replaying the contact task) over real iceoryx2 shared memory
//! reproduce `beatforce simulate --scenario console-contact`: the controller
//! process runs the simulator's mode machine and blended controller.

use beatforce_integration_tests::{
    TestPrefix, beatforce, bin, largest_axis_difference, stderr, stdout, workspace,
};
use serde_json::Value;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SCENARIO: &str = "console-contact";
const SCRIPT: &str = "config/console/contact-task.toml";

/// Waits for `child` (at most 30 s, then kills it) and returns its output.
fn finish(mut child: Child, name: &str) -> std::process::Output {
    let end = Instant::now() + Duration::from_secs(30);
    loop {
        if child.try_wait().expect("wait").is_some() {
            break;
        }
        if Instant::now() > end {
            let _ = child.kill();
            panic!("{name} did not exit");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().expect("output")
}

/// The one-line JSON report of a process.
fn report(out: &std::process::Output, name: &str) -> Value {
    assert!(out.status.success(), "{name}: {}", stderr(out));
    let text = stdout(out);
    assert_eq!(text.lines().count(), 1, "{name} prints one line: {text}");
    let report: Value = serde_json::from_str(&text).expect("one JSON report");
    assert_eq!(report["process"], name, "{report}");
    assert_eq!(report["interrupted"], false, "{report}");
    report
}

/// Runs controller, console and driver in lockstep; the three reports.
fn lockstep(duration: &str) -> (Value, Value, Value) {
    let prefix = TestPrefix::new("cc");
    let prefix = &prefix.0;
    let spawn = |name: &str, extra: &[&str]| {
        Command::new(bin(name))
            .args(["--scenario", SCENARIO, "--duration", duration])
            .args(["--prefix", prefix, "--lockstep"])
            .args(extra)
            .current_dir(workspace())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"))
    };
    let controller = spawn(
        "force-controller",
        &["--heart-input", "truth", "--desired-force", "console"],
    );
    let console = spawn("console", &["--script", SCRIPT]);
    // Both subscribe to d2m2/measured_js before the driver's tick 0.
    std::thread::sleep(Duration::from_millis(1000));
    let driver = spawn("d2m2-driver", &[]);
    let driver = finish(driver, "d2m2-driver");
    let controller = finish(controller, "force-controller");
    let console = finish(console, "console");
    (
        report(&driver, "d2m2-driver"),
        report(&controller, "force-controller"),
        report(&console, "console"),
    )
}

fn simulate(duration: &str) -> Value {
    let out = beatforce(&[
        "simulate",
        "--scenario",
        SCENARIO,
        "--duration",
        duration,
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_str(&stdout(&out)).expect("one JSON object")
}

#[test]
fn console_contact_in_lockstep_reproduces_simulate() {
    let duration = "24";
    let (driver, controller, console) = lockstep(duration);
    let sim = simulate(duration);
    let d = &driver["details"];
    assert_eq!(d["mode"], "lockstep", "{d}");
    assert_eq!(d["deadline_misses"], 0, "{d}");
    assert_eq!(d["steps"], sim["steps"], "{d}\n{sim}");
    assert_eq!(d["stopped"], Value::Null, "{d}");
    let ticks = sim["steps"].as_u64().expect("steps");
    assert_eq!(controller["details"]["ticks"], ticks, "{controller}");
    assert_eq!(console["details"]["ticks"], ticks, "{console}");
    assert_eq!(controller["details"]["guard_tripped_at_step"], Value::Null);
    // The task reached contact (it pushes 2 N, then 4 N, on z).
    let peak = d["axes"]["z"]["peak_force_n"].as_f64().expect("peak");
    assert!(peak > 3.0, "{d}");
    let diff = largest_axis_difference(&d["axes"], &sim["axes"]);
    eprintln!("console-contact --duration {duration}: largest metric difference {diff:e} N");
    assert!(diff < 1e-6, "{diff}: {d}\n{sim}");
    // The task metrics the driver computes from its plant's truth and the
    // controller's states equal the simulator's, tick for tick.
    let (c, s) = (&d["contact"], &sim["contact"]);
    assert_eq!(c["contact_ticks"], s["contact_ticks"], "{c}\n{s}");
    assert_eq!(c["observed_ticks"], ticks, "{c}");
    assert_eq!(d["controller_states_unmatched"], 0, "{d}");
    assert_eq!(c["transitions"], s["transitions"], "{c}\n{s}");
    for key in [
        "normal_force_rms_n",
        "tangential_tracking_rms_mm",
        "peak_force_n",
        "peak_force_rate_n_s",
        "max_torque_step_nm",
    ] {
        let (a, b) = (c[key].as_f64().expect(key), s[key].as_f64().expect(key));
        assert!(
            (a - b).abs() <= 1e-9 * b.abs().max(1.0),
            "{key}: {a} vs {b}"
        );
    }
}
