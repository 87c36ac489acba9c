//! The keyboard console driven through tmux: `beatforce session --console
//! keyboard` in a detached tmux pane (120×40), keys sent with `tmux
//! send-keys`, the screen read with `tmux capture-pane -p`.

use beatforce_integration_tests::{bin, workspace};
use std::process::Command;
use std::time::{Duration, Instant};

/// The tmux session; killed whatever happens.
struct Tmux(String);

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["kill-session", "-t", &self.0])
            .output();
    }
}

impl Tmux {
    fn screen(&self) -> String {
        let out = Command::new("tmux")
            .args(["capture-pane", "-p", "-t", &self.0])
            .output()
            .expect("tmux capture-pane");
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    fn keys(&self, keys: &[&str]) {
        for k in keys {
            let ok = Command::new("tmux")
                .args(["send-keys", "-t", &self.0, k])
                .status()
                .expect("tmux send-keys")
                .success();
            assert!(ok, "send-keys {k}");
            std::thread::sleep(Duration::from_millis(150));
        }
    }

    /// Waits until the screen satisfies `pred`: (whether it did, the last screen).
    fn wait_for(&self, what: &str, timeout_s: u64, pred: impl Fn(&str) -> bool) -> (bool, String) {
        let end = Instant::now() + Duration::from_secs(timeout_s);
        loop {
            let s = self.screen();
            if pred(&s) {
                return (true, s);
            }
            if Instant::now() >= end {
                eprintln!("timed out waiting for {what}");
                return (false, s);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

#[test]
fn the_keyboard_console_engages_contact_changes_the_force_and_retracts() {
    if Command::new("tmux").arg("-V").output().is_err() {
        eprintln!(
            "SKIPPED the_keyboard_console_engages_contact_changes_the_force_and_retracts: tmux is not installed"
        );
        return;
    }
    let id = std::process::id();
    let prefix = format!("tui{id}");
    // Removes the prefix's files even when an assertion fails first.
    let _files = beatforce_integration_tests::TestPrefix(prefix.clone());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tui.mcap");
    let status = dir.path().join("status");
    // The console-contact session (the controller runs the mode machine),
    // on the heart estimator's output so that the screen shows its heart
    // rate.
    let config = dir.path().join("session.toml");
    let shipped = std::fs::read_to_string(workspace().join("config/session-console-contact.toml"))
        .expect("config/session-console-contact.toml");
    assert!(shipped.contains("heart_input = \"truth\""), "{shipped}");
    // The driver's watchdog is the faults tests' subject, not this one's:
    // on a loaded two-core machine, the driver's own loop can stall past
    // the shipped 30 ms, which disables the robot for good and leaves the
    // approach without a tool that moves. A 2 s watchdog keeps this test
    // about the console.
    let driver = dir.path().join("d2m2-driver.toml");
    let shipped_driver = std::fs::read_to_string(workspace().join("config/d2m2-driver.toml"))
        .expect("config/d2m2-driver.toml");
    assert!(shipped_driver.contains("command_timeout_s = 0.03"));
    std::fs::write(
        &driver,
        shipped_driver.replace("command_timeout_s = 0.03", "command_timeout_s = 2.0"),
    )
    .unwrap();
    let shipped_driver_entry = "d2m2-driver = \"config/d2m2-driver.toml\"";
    assert!(shipped.contains(shipped_driver_entry), "{shipped}");
    std::fs::write(
        &config,
        shipped
            .replace("heart_input = \"truth\"", "heart_input = \"estimate\"")
            .replace(
                shipped_driver_entry,
                &format!("d2m2-driver = {:?}", driver.display().to_string()),
            ),
    )
    .unwrap();
    // The session keeps the terminal (the console's screen, then the
    // summary); its exit status goes to a file; the pane stays open after.
    let cmd = format!(
        "cd {} && {} session --config {} --console keyboard --duration 120 --prefix {prefix} --out {}; echo \"exit=$?\" > {}; sleep 60",
        workspace().display(),
        bin("beatforce").display(),
        config.display(),
        out.display(),
        status.display()
    );
    let name = format!("beatforce-tui-{id}");
    let ok = Command::new("tmux")
        .args(["new-session", "-d", "-s", &name, "-x", "120", "-y", "40"])
        .arg(&cmd)
        .status()
        .expect("tmux new-session")
        .success();
    assert!(ok, "tmux new-session");
    let tmux = Tmux(name);

    let (ok, s) = tmux.wait_for("the console", 60, |s| {
        s.contains("beatforce console") && s.contains("DEADMAN OFF")
    });
    assert!(ok, "the console never showed:\n{s}");
    let (ok, s) = tmux.wait_for("ticks", 30, |s| {
        !s.contains("ticks 0\n") && s.contains("ticks ")
    });
    assert!(ok, "no ticks:\n{s}");
    let (ok, s) = tmux.wait_for("the robot enabled", 30, |s| s.contains("robot: ENABLED"));
    assert!(ok, "the driver's state:\n{s}");

    tmux.keys(&["d"]);
    let (ok, s) = tmux.wait_for("deadman on", 5, |s| s.contains("DEADMAN ON"));
    assert!(ok, "deadman:\n{s}");

    tmux.keys(&["c", "+", "+", "+", "+"]);
    let (ok, s) = tmux.wait_for("force 2.0 N and the FORCE request", 5, |s| {
        s.contains("requested force 2.0 N") && s.contains("requested mode: FORCE")
    });
    assert!(ok, "requested force / mode:\n{s}");
    // The bounds below only stop a hung run: each condition holds within
    // seconds on a working one.
    let (ok, s) = tmux.wait_for("the controller's desired force", 60, |s| {
        s.contains("desired   +2.00 N")
    });
    assert!(ok, "the controller's desired force 2 N on the normal:\n{s}");
    // The approach at 5 mm/s over the 10 mm gap: contact within ~3 s.
    let (ok, s) = tmux.wait_for("CONTACT", 60, |s| s.contains("controller mode: CONTACT"));
    assert!(ok, "the controller never reported CONTACT:\n{s}");
    // The live figures: the estimator's heart rate (the shipped recording
    // beats at 72 bpm), the controller state's latency, the tracking age.
    let (ok, s) = tmux.wait_for("heart rate and latency", 30, |s| {
        s.contains(" bpm") && s.contains("converged") && s.contains("ms after sensing")
    });
    assert!(ok, "heart rate / latency:\n{s}");
    let bpm = s
        .split("heart rate ")
        .nth(1)
        .and_then(|r| r.split(" bpm").next())
        .and_then(|v| v.trim().parse::<f64>().ok())
        .expect("heart rate NN bpm");
    assert!((60.0..=85.0).contains(&bpm), "heart rate {bpm} bpm:\n{s}");

    // Change the force in contact: 2 N → 3 N.
    tmux.keys(&["+", "+"]);
    let (ok, s) = tmux.wait_for("the 3 N request", 5, |s| {
        s.contains("requested force 3.0 N")
    });
    assert!(ok, "requested 3 N:\n{s}");
    let (ok, s) = tmux.wait_for("the controller's 3 N", 60, |s| {
        s.contains("desired   +3.00 N") && s.contains("controller mode: CONTACT")
    });
    assert!(ok, "the controller's desired force 3 N in contact:\n{s}");

    tmux.keys(&["x"]);
    let (ok, s) = tmux.wait_for("the POSITION request", 5, |s| {
        s.contains("requested mode: POSITION")
    });
    assert!(ok, "leave-contact request:\n{s}");
    let (left, s) = tmux.wait_for("RETRACT or FREE", 60, |s| {
        s.contains("controller mode: RETRACT") || s.contains("controller mode: FREE")
    });
    assert!(left, "the controller never left contact:\n{s}");

    tmux.keys(&["q"]);
    let end = Instant::now() + Duration::from_secs(40);
    while !status.exists() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(200));
    }
    let st = std::fs::read_to_string(&status).unwrap_or_default();
    let screen = tmux.screen();
    assert!(
        st.contains("exit=0"),
        "session status {st:?}; screen:\n{screen}"
    );
    assert!(
        screen.contains(&format!("session {prefix}")) && screen.contains("recording:"),
        "the summary after the console:\n{screen}"
    );
    drop(tmux);
    let ps = Command::new("pgrep")
        .args(["-f", "--", &format!("prefix {prefix}")])
        .output()
        .unwrap();
    assert!(
        ps.stdout.is_empty(),
        "left over: {}",
        String::from_utf8_lossy(&ps.stdout)
    );
    let left = beatforce_ipc::session_files(&prefix, None);
    assert!(left.is_empty(), "iceoryx2 files left: {left:?}");
}
