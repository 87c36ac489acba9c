//! Hostile files given to the real binaries (issue 7, item 4): every file a
//! user can pass — relaxation and heart-motion CSV, heart and session MCAP,
//! scenarios, console scripts, the processes' and the session's settings —
//! empty, binary garbage, truncated, with NaN, infinity or huge numbers,
//! unknown keys and wrong types. Each run must fail as ARCHITECTURE.md
//! promises: exit status 2, exactly one line on stderr (no panic message),
//! nothing on stdout, and no output file written. The parsers themselves
//! are fuzzed in `fuzz/` (docs/FUZZING.md); this test checks what a user
//! sees at the command line.

use beatforce_integration_tests::{TestPrefix, bin, stderr, stdout, workspace};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A hostile file: a name for the report and its bytes.
type Case = (&'static str, Vec<u8>);

/// Bytes that are not text of any format (not UTF-8 either).
fn garbage() -> Vec<u8> {
    (0u32..512)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .chain([0xff, 0xfe, 0x00, 0x89])
        .collect()
}

fn shipped(path: &str) -> Vec<u8> {
    std::fs::read(workspace().join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// `csv` cut in the middle, right after the first cell of a row: a row
/// with too few cells (a cut elsewhere may leave a shorter valid file).
fn truncated_csv(csv: &[u8]) -> Vec<u8> {
    let text = std::str::from_utf8(csv).expect("UTF-8");
    let row = text[text.len() / 2..].find('\n').expect("rows") + text.len() / 2 + 1;
    let comma = text[row..].find(',').expect("cells") + row;
    csv[..=comma].to_vec()
}

/// CSV time series with header `header` (`t,x,f` or `t,x,y,z`).
fn hostile_csv(header: &str, valid: &[u8]) -> Vec<Case> {
    let n = header.split(',').count();
    let row = |t: f64, v: &str| {
        let cells: Vec<String> = std::iter::once(format!("{t}"))
            .chain((1..n).map(|_| v.to_owned()))
            .collect();
        cells.join(",")
    };
    let table = |v: &str| -> Vec<u8> {
        let mut s = format!("{header}\n");
        for i in 0..100 {
            s.push_str(&row(f64::from(i) * 0.01, if i == 60 { v } else { "0.001" }));
            s.push('\n');
        }
        s.into_bytes()
    };
    vec![
        ("empty", Vec::new()),
        ("garbage", garbage()),
        ("header only", format!("{header}\n").into_bytes()),
        ("wrong header", b"time,a,b\n0,0,0\n".to_vec()),
        ("truncated", truncated_csv(valid)),
        ("NaN", table("NaN")),
        ("infinity", table("inf")),
        ("overflowing number", table("1e999")),
        ("not a number", table("0x10")),
        ("short row", {
            let mut t = table("0");
            t.extend_from_slice(b"2.0,1\n");
            t
        }),
        ("time going back", {
            let mut t = table("0");
            t.extend_from_slice(row(0.5, "0").as_bytes());
            t.push(b'\n');
            t
        }),
        (
            "quoted newline",
            format!("\"{}\r\nx\",1\n", header).into_bytes(),
        ),
    ]
}

/// `toml` cut right after the `=` of its last assignment: a key without a
/// value, whatever came before.
fn truncated_toml(toml: &[u8]) -> Vec<u8> {
    let text = std::str::from_utf8(toml).expect("UTF-8");
    let at = text.rfind(" = ").expect("an assignment");
    toml[..at + 2].to_vec()
}

/// TOML settings: the same hostile shapes for every settings file. `key`
/// is a numeric key of the file, `valid` the shipped file.
fn hostile_toml(key: &str, valid: &[u8]) -> Vec<Case> {
    let with = |value: &str| format!("{key} = {value}\n").into_bytes();
    vec![
        ("garbage", garbage()),
        ("not TOML", b"[[[ = =\n".to_vec()),
        ("truncated", truncated_toml(valid)),
        ("NaN", with("nan")),
        ("infinity", with("inf")),
        ("huge number", with("1e308")),
        ("overflowing number", with("1e999")),
        ("negative", with("-1")),
        ("wrong type", with("\"twenty\"")),
        ("unknown key", b"no_such_key_anywhere = 1\n".to_vec()),
        (
            "duplicate key",
            format!("{key} = 1\n{key} = 2\n").into_bytes(),
        ),
    ]
}

/// Runs `program` with `args` in the workspace root.
fn run(program: &str, args: &[&str]) -> Output {
    Command::new(bin(program))
        .args(args)
        .current_dir(workspace())
        .env_remove("RUST_LOG")
        .output()
        .expect("run the binary")
}

/// Why `out` is not a clean failure, if it is not.
fn unclean(out: &Output) -> Option<String> {
    let err = stderr(out);
    let problem = if out.status.code() != Some(2) {
        format!("exit status {:?}, expected 2", out.status.code())
    } else if !out.stdout.is_empty() {
        format!("stdout not empty: {:?}", stdout(out))
    } else if err.contains("panicked") {
        "panicked".to_owned()
    } else if !(err.ends_with('\n') && err.matches('\n').count() == 1) {
        "stderr is not exactly one line".to_owned()
    } else if err.trim_end().chars().any(char::is_control) {
        "stderr holds control characters".to_owned()
    } else {
        return None;
    };
    Some(format!("{problem}; stderr: {err:?}"))
}

/// Writes each case to `dir/<i>.<ext>`, runs `args_for(path)` and collects
/// every case that is not a clean failure (or that wrote `output`).
fn check_all(
    program: &str,
    ext: &str,
    cases: &[Case],
    output: Option<&Path>,
    args_for: impl Fn(&str) -> Vec<String>,
) -> Vec<String> {
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (i, (name, bytes)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("{i}.{ext}"));
        std::fs::write(&path, bytes).unwrap();
        let args = args_for(path.to_str().unwrap());
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = run(program, &args);
        if let Some(why) = unclean(&out) {
            failures.push(format!("{program} {ext} {name}: {why}"));
        }
        if let Some(o) = output
            && o.exists()
        {
            failures.push(format!("{program} {ext} {name}: wrote {}", o.display()));
            let _ = std::fs::remove_file(o);
        }
    }
    failures
}

fn assert_none(failures: Vec<String>) {
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| (*s).to_owned()).collect()
}

const TRAIN: &str = "recordings/relaxation-synthetic-wiechert-step-train.csv";
const HEART_MCAP: &str = "recordings/heart-synthetic-72bpm.mcap";

#[test]
fn identify_refuses_hostile_relaxation_files() {
    let cases = hostile_csv("t,x,f", &shipped(TRAIN));
    let mut failures = check_all("beatforce", "csv", &cases, None, |p| {
        strings(&["identify", "--train", p, "--validate", TRAIN, "--json"])
    });
    failures.extend(check_all("beatforce", "csv", &cases, None, |p| {
        strings(&["identify", "--train", TRAIN, "--validate", p])
    }));
    assert_none(failures);
}

#[test]
fn heart_import_and_export_refuse_hostile_tracks_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mcap_out = dir.path().join("out.mcap");
    let csv_out = dir.path().join("out.csv");
    let valid_csv = {
        let out = dir.path().join("valid.csv");
        let o = run(
            "beatforce",
            &["heart", "export", HEART_MCAP, out.to_str().unwrap()],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read(&out).unwrap()
    };
    let mut failures = check_all(
        "beatforce",
        "csv",
        &hostile_csv("t,x,y,z", &valid_csv),
        Some(&mcap_out),
        |p| strings(&["heart", "import", p, mcap_out.to_str().unwrap()]),
    );
    let mcap = shipped(HEART_MCAP);
    let mut flipped = mcap.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 0x5a;
    let mcap_cases: Vec<Case> = vec![
        ("empty", Vec::new()),
        ("garbage", garbage()),
        ("magic only", b"\x89MCAP0\r\n".to_vec()),
        ("truncated", mcap[..mcap.len() / 2].to_vec()),
        ("end magic cut", mcap[..mcap.len() - 3].to_vec()),
        ("flipped byte", flipped),
        ("bytes after the end", [mcap.as_slice(), b"x"].concat()),
        ("CSV named .mcap", valid_csv.clone()),
    ];
    failures.extend(check_all(
        "beatforce",
        "mcap",
        &mcap_cases,
        Some(&csv_out),
        |p| strings(&["heart", "export", p, csv_out.to_str().unwrap()]),
    ));
    // The heart source of the simulator and of every process: the same files.
    failures.extend(check_all("beatforce", "mcap", &mcap_cases, None, |p| {
        strings(&["simulate", "--scenario", "paper-fig7", "--heart", p])
    }));
    assert_none(failures);
}

#[test]
fn simulate_refuses_hostile_scenarios() {
    let valid = shipped("config/scenarios/paper-fig7.toml");
    let text = String::from_utf8(valid.clone()).unwrap();
    let replace = |from: &str, to: &str| {
        assert!(text.contains(from), "{from}");
        text.replacen(from, to, 1).into_bytes()
    };
    let mut cases = hostile_toml("duration_s", &valid);
    cases.extend([
        ("empty", Vec::new()),
        ("NaN in a table", replace("alpha_s = ", "alpha_s = nan #")),
        (
            "infinite duration",
            replace("duration_s = ", "duration_s = inf #"),
        ),
        (
            "huge plant substeps",
            replace(
                "plant_substeps = ",
                "plant_substeps = 99999999999999999999 #",
            ),
        ),
        ("wrong type in a table", replace("law = ", "law = 3 #")),
        (
            "unknown key in a table",
            replace("[sensor]", "[sensor]\nbogus = 1"),
        ),
        // A pulse train far finer than the control period.
        ("tiny pulse period", {
            let t = text.replacen("pulse_period_s = 2.0", "pulse_period_s = 1e-300", 1);
            t.replacen("pulse_width_s = 1.0", "pulse_width_s = 1e-300", 1)
                .into_bytes()
        }),
    ]);
    assert_none(check_all("beatforce", "toml", &cases, None, |p| {
        strings(&["simulate", "--scenario", p, "--json"])
    }));
}

/// A session recording made by the product (the fuzz corpus seed: a 28-tick
/// lockstep session).
const SESSION_MCAP: &str = "fuzz/corpus/recording_mcap/session-lockstep-28-ticks.mcap";

#[test]
fn replay_refuses_hostile_recordings() {
    let rec = shipped(SESSION_MCAP);
    let mut flipped = rec.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 0x5a;
    let cases: Vec<Case> = vec![
        ("empty", Vec::new()),
        ("garbage", garbage()),
        ("magic only", b"\x89MCAP0\r\n".to_vec()),
        ("truncated", rec[..rec.len() / 2].to_vec()),
        ("end magic cut", rec[..rec.len() - 1].to_vec()),
        ("flipped byte", flipped),
        ("a heart track, not a session", shipped(HEART_MCAP)),
    ];
    assert_none(check_all("beatforce", "mcap", &cases, None, |p| {
        strings(&["replay", p, "--json"])
    }));
}

#[test]
fn console_refuses_hostile_scripts() {
    let valid = shipped("config/console/paper-contact-task.toml");
    let text = String::from_utf8(valid.clone()).unwrap();
    let mut cases = hostile_toml("t_s", &valid);
    cases.extend([
        ("empty", Vec::new()),
        ("no event", b"event = []\n".to_vec()),
        (
            "huge force",
            text.replacen(
                "desired_force_n = [",
                "desired_force_n = [1e300, 0, 0] #",
                1,
            )
            .into_bytes(),
        ),
        (
            "NaN time",
            text.replacen("t_s = ", "t_s = nan #", 1).into_bytes(),
        ),
        (
            "unknown mode",
            text.replacen("mode = \"", "mode = \"warp", 1).into_bytes(),
        ),
        (
            "wrong type",
            text.replacen("deadman = ", "deadman = 1 #", 1).into_bytes(),
        ),
    ]);
    let prefix = TestPrefix::new("hc");
    assert_none(check_all("console", "toml", &cases, None, |p| {
        strings(&[
            "--scenario",
            "paper-fig7",
            "--lockstep",
            "--prefix",
            &prefix.0,
            "--script",
            p,
        ])
    }));
}

#[test]
fn every_process_refuses_hostile_settings_files() {
    let prefix = TestPrefix::new("hp");
    let mut failures = Vec::new();
    for (program, file, key) in [
        (
            "d2m2-driver",
            "config/d2m2-driver.toml",
            "command_timeout_s",
        ),
        (
            "force-controller",
            "config/force-controller.toml",
            "tick_timeout_s",
        ),
        (
            "heart-estimator",
            "config/heart-estimator.toml",
            "tick_timeout_s",
        ),
        (
            "davinci-tracker",
            "config/davinci-tracker.toml",
            "tick_timeout_s",
        ),
        ("console", "config/console.toml", "startup_timeout_s"),
        ("recorder", "config/recorder.toml", "drain_period_s"),
    ] {
        let out = std::env::temp_dir().join(format!("{}-{program}.mcap", prefix.0));
        let cases = hostile_toml(key, &shipped(file));
        failures.extend(check_all(program, "toml", &cases, Some(&out), |p| {
            let mut args = strings(&[
                "--scenario",
                "paper-fig7",
                "--lockstep",
                "--prefix",
                &prefix.0,
                "--config",
                p,
            ]);
            if program == "recorder" {
                args.extend(strings(&["--out", out.to_str().unwrap()]));
            }
            args
        }));
    }
    // Every process reads the scenario the same way.
    let scenario_cases = hostile_toml("duration_s", &shipped("config/scenarios/paper-fig7.toml"));
    failures.extend(check_all(
        "force-controller",
        "toml",
        &scenario_cases,
        None,
        |p| strings(&["--scenario", p, "--lockstep", "--prefix", &prefix.0]),
    ));
    assert_none(failures);
}

#[test]
fn session_refuses_hostile_session_files() {
    let valid = shipped("config/session.toml");
    let text = String::from_utf8(valid.clone()).unwrap();
    let mut cases = hostile_toml("duration_s", &valid);
    cases.extend([
        ("empty", Vec::new()),
        (
            "NaN duration",
            text.replacen("duration_s = ", "duration_s = nan #", 1)
                .into_bytes(),
        ),
        (
            "unknown controller",
            text.replacen("controller = \"", "controller = \"warp", 1)
                .into_bytes(),
        ),
        (
            "wrong type in a table",
            text.replacen("rate_hz = ", "rate_hz = \"fast\" #", 1)
                .into_bytes(),
        ),
        (
            "a process's settings file missing",
            text.replacen(
                "d2m2-driver = \"config/d2m2-driver.toml\"",
                "d2m2-driver = \"config/no-such-driver.toml\"",
                1,
            )
            .into_bytes(),
        ),
        (
            "settings for a process the session does not have",
            text.replacen("[configs]", "[configs]\nplanner = \"config/d2m2.toml\"", 1)
                .into_bytes(),
        ),
    ]);
    let prefix = TestPrefix::new("hs");
    let out: PathBuf = std::env::temp_dir().join(format!("{}-session.mcap", prefix.0));
    assert_none(check_all("beatforce", "toml", &cases, Some(&out), |p| {
        strings(&[
            "session",
            "--config",
            p,
            "--lockstep",
            "--prefix",
            &prefix.0,
            "--out",
            out.to_str().unwrap(),
        ])
    }));
}

/// The session hands each process the settings file its `[configs]` table
/// names: a driver file with an out-of-range watchdog stops the session,
/// and the driver's error names that file and key.
#[test]
fn a_session_hands_each_process_its_settings_file() {
    let dir = tempfile::tempdir().unwrap();
    let driver = dir.path().join("driver.toml");
    let shipped_driver = String::from_utf8(shipped("config/d2m2-driver.toml")).unwrap();
    std::fs::write(
        &driver,
        shipped_driver.replacen("command_timeout_s = 0.03", "command_timeout_s = 99", 1),
    )
    .unwrap();
    let session = dir.path().join("session.toml");
    let text = String::from_utf8(shipped("config/session.toml")).unwrap();
    let entry = "d2m2-driver = \"config/d2m2-driver.toml\"";
    assert!(text.contains(entry));
    std::fs::write(
        &session,
        text.replacen(
            entry,
            &format!("d2m2-driver = {:?}", driver.display().to_string()),
            1,
        ),
    )
    .unwrap();
    let prefix = TestPrefix::new("hc");
    let out = dir.path().join("session.mcap");
    let run = run(
        "beatforce",
        &[
            "session",
            "--config",
            session.to_str().unwrap(),
            "--lockstep",
            "--duration",
            "2",
            "--prefix",
            &prefix.0,
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let err = stderr(&run);
    assert_eq!(run.status.code(), Some(1), "{err}");
    let want = format!(
        "d2m2-driver: error: {}: command_timeout_s = 99 is out of range [0.001, 10]",
        driver.display()
    );
    assert!(err.contains(&want), "{err}");
}
