//! `beatforce bench loop`: the full real-time session's achieved control
//! period, deadline misses and CPU per process, at several control rates.
//!
//! # Method
//!
//! For each rate `R` (default: 1428.6 Hz, the paper's 0.7 ms, then 2 kHz and
//! 4 kHz) this command runs `beatforce session` (this executable, as a child
//! process) for `--duration` seconds on a copy of the session file
//! (`--config`) whose scenario is a copy of its scenario with
//! `control_period_s = 1/R` (everything else unchanged: the six processes,
//! the recorder writing every channel, the heart, the estimator, the
//! controller, the console script), written with the session file to a
//! temporary directory that is removed afterwards. From the session's JSON
//! summary it takes the driver's figures — period between consecutive
//! sensing instants (p50, p99, max), deadline misses (ticks whose command
//! had not arrived by the next deadline), slips (ticks that started more
//! than half a period late, after which the schedule was re-anchored),
//! latency from the joint state's publication to its command's arrival —
//! and every process's CPU time (user + system, read by the supervisor from
//! `/proc/<pid>/stat` as it reaps the process), plus the supervisor's own.
//! CPU percentages are of one core over the session's wall time
//! (`wall_s`: start-up and shutdown included).
//!
//! The figures depend on the machine and on what else runs on it: the
//! 1-minute load average before each run is reported beside them.
//!
//! With `--json`, exactly one JSON object: `{"duration_s", "config",
//! "cores", "rates": [{"rate_hz", "period_us", "expected_steps", "steps",
//! "period_us_p50", "period_us_p99", "period_us_max", "deadline_misses",
//! "deadline_miss_pct", "held_steps", "slips", "slipped_s",
//! "disabled_at_step", "latency_us": {"p50", "p99", "max"}, "wall_s",
//! "load_average_1m", "processes": [{"name", "cpu_s", "cpu_pct"}],
//! "cpu_s_total", "cpu_pct_total"}]}`; the supervisor is the process named
//! `session`.

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::Ordering;

/// The paper's control rate: 1/0.7 ms.
const PAPER_RATE_HZ: f64 = 1.0 / 0.0007;
/// The rates measured when `--rate-hz` is not given.
const DEFAULT_RATES_HZ: [f64; 3] = [PAPER_RATE_HZ, 2000.0, 4000.0];

#[derive(clap::Args)]
pub struct Args {
    /// Measure only this control rate, Hz, [100, 20000] (default: 1428.6
    /// (0.7 ms, the paper's), 2000 and 4000 in turn).
    #[arg(long, value_name = "R")]
    pub rate_hz: Option<f64>,
    /// Seconds of session per rate, (0, 3600].
    #[arg(long, default_value_t = 20.0, value_name = "S")]
    pub duration: f64,
    /// The session settings the runs copy (TOML, as `beatforce session
    /// --config`); only the scenario's control period and the recording's
    /// path are changed.
    #[arg(long, default_value = "config/session.toml", value_name = "PATH")]
    pub config: PathBuf,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// A temporary directory, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Result<Self> {
        let dir = std::env::temp_dir().join(format!("beatforce-bench-loop-{}", std::process::id()));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        Ok(Self(dir))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The TOML text of the scenario `name_or_path` names: a bundled one, or
/// the file.
fn scenario_text(name_or_path: &str) -> Result<String> {
    // Loading first gives the scenario loader's own error for a bad name.
    beatforce_sim::Scenario::load(name_or_path)
        .with_context(|| format!("scenario {name_or_path}"))?;
    match beatforce_sim::scenario::BUNDLED
        .iter()
        .find(|(n, _)| *n == name_or_path)
    {
        Some((_, text)) => Ok((*text).to_owned()),
        None => std::fs::read_to_string(name_or_path)
            .with_context(|| format!("cannot read scenario {name_or_path}")),
    }
}

/// The session file and the scenario of one rate, written to `dir`; the
/// session file's path.
fn write_run_files(
    session: &toml::Table,
    scenario: &toml::Table,
    period_s: f64,
    dir: &Path,
    tag: &str,
) -> Result<PathBuf> {
    let mut scenario = scenario.clone();
    scenario.insert("control_period_s".into(), toml::Value::Float(period_s));
    let scenario_path = dir.join(format!("scenario-{tag}.toml"));
    std::fs::write(&scenario_path, toml::to_string(&scenario)?)
        .with_context(|| format!("cannot write {}", scenario_path.display()))?;
    // The copy must load as the processes will load it.
    let path_s = scenario_path.display().to_string();
    beatforce_sim::Scenario::load(&path_s)
        .with_context(|| format!("the scenario at {period_s} s per tick"))?;
    let mut session = session.clone();
    session.insert("scenario".into(), toml::Value::String(path_s));
    session.insert(
        "out".into(),
        toml::Value::String(
            dir.join(format!("session-{tag}.mcap"))
                .display()
                .to_string(),
        ),
    );
    let session_path = dir.join(format!("session-{tag}.toml"));
    std::fs::write(&session_path, toml::to_string(&session)?)
        .with_context(|| format!("cannot write {}", session_path.display()))?;
    Ok(session_path)
}

/// The 1-minute load average, if the system says.
fn load_average_1m() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// CPU time (user + system) of process `pid`, s, from `/proc/<pid>/stat`.
fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let mut fields = stat.get(stat.rfind(')')? + 2..)?.split_whitespace();
    let utime: f64 = fields.nth(11)?.parse().ok()?;
    let stime: f64 = fields.next()?.parse().ok()?;
    // SAFETY: sysconf(3) reads a system constant; no memory is involved.
    let ticks_per_s = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (ticks_per_s > 0).then(|| (utime + stime) / ticks_per_s as f64)
}

/// Waits until child `pid` has exited without reaping it (its `/proc`
/// entry, and so its CPU totals, stay readable until `wait`).
fn wait_exited_unreaped(pid: u32) -> Result<()> {
    loop {
        // SAFETY: a zeroed siginfo_t is a valid out-parameter for waitid(2).
        let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
        // SAFETY: waitid(2) on our own child, writing only into `info`.
        let r = unsafe {
            libc::waitid(
                libc::P_PID,
                pid as libc::id_t,
                &mut info,
                libc::WEXITED | libc::WNOWAIT,
            )
        };
        if r == 0 {
            return Ok(());
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(e).context("waitid on the session");
        }
    }
}

/// One session at `period_s`: its JSON summary and the supervisor's CPU
/// time.
fn run_session(session_file: &Path, duration_s: f64, prefix: &str) -> Result<(Value, Option<f64>)> {
    let exe = std::env::current_exe().context("cannot locate the beatforce executable")?;
    let mut cmd = Command::new(exe);
    cmd.arg("session")
        .arg("--config")
        .arg(session_file)
        .args([
            "--duration",
            &duration_s.to_string(),
            "--prefix",
            prefix,
            "--json",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    if std::env::var_os("RUST_LOG").is_none() {
        cmd.env("RUST_LOG", "warn");
    }
    let mut child = cmd.spawn().context("cannot start beatforce session")?;
    let mut out = String::new();
    if let Some(mut stdout) = child.stdout.take() {
        stdout
            .read_to_string(&mut out)
            .context("reading the session's summary")?;
    }
    wait_exited_unreaped(child.id())?;
    let supervisor_cpu_s = cpu_seconds(child.id());
    let status = child.wait().context("waiting for the session")?;
    if !status.success() {
        bail!("the session failed ({status}); its error is above");
    }
    let summary: Value =
        serde_json::from_str(&out).context("the session's output is not one JSON object")?;
    Ok((summary, supervisor_cpu_s))
}

/// The figures of one rate from the session's summary.
fn rate_figures(
    rate_hz: f64,
    duration_s: f64,
    summary: &Value,
    supervisor_cpu_s: Option<f64>,
    load_average_1m: Option<f64>,
) -> Result<Value> {
    let control = &summary["control"];
    let steps = control["steps"]
        .as_u64()
        .context("the session's summary has no control.steps")?;
    let misses = control["deadline_misses"]
        .as_u64()
        .context("the session's summary has no control.deadline_misses")?;
    let wall_s = summary["wall_s"].as_f64().unwrap_or(f64::NAN);
    let pct = |cpu_s: f64| 100.0 * cpu_s / wall_s;
    let mut processes: Vec<Value> = summary["processes"]
        .as_array()
        .context("the session's summary has no processes")?
        .iter()
        .map(|p| {
            let cpu_s = p["cpu_s"].as_f64();
            json!({
                "name": p["name"],
                "cpu_s": cpu_s,
                "cpu_pct": cpu_s.map(pct),
            })
        })
        .collect();
    processes.push(json!({
        "name": "session",
        "cpu_s": supervisor_cpu_s,
        "cpu_pct": supervisor_cpu_s.map(pct),
    }));
    let cpu_s_total: f64 = processes.iter().filter_map(|p| p["cpu_s"].as_f64()).sum();
    let period_s = 1.0 / rate_hz;
    Ok(json!({
        "rate_hz": rate_hz,
        "period_us": period_s * 1e6,
        "expected_steps": (duration_s / period_s).round() as u64,
        "steps": steps,
        "period_us_p50": control["period_us_p50"],
        "period_us_p99": control["period_us_p99"],
        "period_us_max": control["period_us_max"],
        "deadline_misses": misses,
        "deadline_miss_pct": if steps > 0 { 100.0 * misses as f64 / steps as f64 } else { 0.0 },
        "held_steps": control["held_steps"],
        "slips": control["slips"],
        "slipped_s": control["slipped_s"],
        "disabled_at_step": control["disabled_at_step"],
        "latency_us": summary["latency_us"],
        "wall_s": wall_s,
        "load_average_1m": load_average_1m,
        "processes": processes,
        "cpu_s_total": cpu_s_total,
        "cpu_pct_total": pct(cpu_s_total),
    }))
}

pub fn run(args: Args) -> Result<()> {
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 3600.0) {
        bail!("--duration {}: out of range (0, 3600]", args.duration);
    }
    let rates: Vec<f64> = match args.rate_hz {
        Some(r) if r.is_finite() && (100.0..=20_000.0).contains(&r) => vec![r],
        Some(r) => bail!("--rate-hz {r}: out of range [100, 20000]"),
        None => DEFAULT_RATES_HZ.to_vec(),
    };
    let config_shown = args.config.display().to_string();
    let session_text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("--config {config_shown}: cannot read"))?;
    let session: toml::Table = toml::from_str(&session_text).map_err(|e| {
        anyhow::anyhow!(
            "{config_shown}: {}",
            e.to_string()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ")
        )
    })?;
    let scenario_name = session
        .get("scenario")
        .and_then(toml::Value::as_str)
        .with_context(|| format!("{config_shown}: no `scenario`"))?
        .to_owned();
    let scenario: toml::Table = toml::from_str(&scenario_text(&scenario_name)?)
        .with_context(|| format!("scenario {scenario_name}"))?;
    let stop = beatforce_app::stop_on_signal()?;
    let dir = TempDir::new()?;

    let mut results = Vec::new();
    for (k, &rate_hz) in rates.iter().enumerate() {
        let tag = format!("{k}");
        let session_file = write_run_files(&session, &scenario, 1.0 / rate_hz, &dir.0, &tag)?;
        let prefix = format!("bl{}r{k}", std::process::id());
        if !args.json {
            eprintln!(
                "bench loop: {rate_hz:.1} Hz ({:.1} µs), {} s ...",
                1e6 / rate_hz,
                args.duration
            );
        }
        let load = load_average_1m();
        let (summary, supervisor_cpu_s) = run_session(&session_file, args.duration, &prefix)
            .with_context(|| format!("at {rate_hz:.1} Hz"))?;
        if stop.load(Ordering::SeqCst) || summary["interrupted"].as_bool() == Some(true) {
            bail!("interrupted");
        }
        results.push(rate_figures(
            rate_hz,
            args.duration,
            &summary,
            supervisor_cpu_s,
            load,
        )?);
    }
    let report = json!({
        "duration_s": args.duration,
        "config": config_shown,
        "scenario": scenario_name,
        "cores": std::thread::available_parallelism().map_or(0, usize::from),
        "rates": results,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report);
    }
    Ok(())
}

fn print_text(r: &Value) {
    let f = |v: &Value| v.as_f64().map_or("-".to_owned(), |x| format!("{x:.0}"));
    println!(
        "bench loop: the whole session ({}, scenario {}), {} s per rate, {} cores",
        r["config"].as_str().unwrap_or(""),
        r["scenario"].as_str().unwrap_or(""),
        r["duration_s"],
        r["cores"]
    );
    println!(
        "{:>9} {:>8} {:>7} {:>22} {:>16} {:>6} {:>17} {:>6}",
        "rate Hz",
        "period",
        "steps",
        "period p50/p99/max µs",
        "deadline misses",
        "slips",
        "latency p50/p99 µs",
        "load"
    );
    let rates = r["rates"].as_array().cloned().unwrap_or_default();
    for x in &rates {
        println!(
            "{:>9.1} {:>5.0} µs {:>7} {:>22} {:>16} {:>6} {:>17} {:>6}",
            x["rate_hz"].as_f64().unwrap_or(0.0),
            x["period_us"].as_f64().unwrap_or(0.0),
            x["steps"],
            format!(
                "{} / {} / {}",
                f(&x["period_us_p50"]),
                f(&x["period_us_p99"]),
                f(&x["period_us_max"])
            ),
            format!(
                "{} ({:.3} %)",
                x["deadline_misses"],
                x["deadline_miss_pct"].as_f64().unwrap_or(0.0)
            ),
            x["slips"],
            format!(
                "{} / {}",
                f(&x["latency_us"]["p50"]),
                f(&x["latency_us"]["p99"])
            ),
            x["load_average_1m"]
                .as_f64()
                .map_or("-".to_owned(), |l| format!("{l:.1}")),
        );
    }
    println!("CPU per process, s (% of one core over the session's wall time):");
    let names: Vec<String> = rates
        .first()
        .and_then(|x| x["processes"].as_array())
        .map(|ps| {
            ps.iter()
                .filter_map(|p| p["name"].as_str().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default();
    let cpu = |p: &Value| match (p["cpu_s"].as_f64(), p["cpu_pct"].as_f64()) {
        (Some(s), Some(pct)) => format!("{s:.2} ({pct:.1} %)"),
        _ => "-".to_owned(),
    };
    print!("{:<18}", "");
    for x in &rates {
        print!(
            " {:>18}",
            format!("{:.1} Hz", x["rate_hz"].as_f64().unwrap_or(0.0))
        );
    }
    println!();
    for name in &names {
        print!("{name:<18}");
        for x in &rates {
            let p = x["processes"]
                .as_array()
                .and_then(|ps| ps.iter().find(|p| p["name"].as_str() == Some(name)));
            print!(" {:>18}", p.map_or("-".to_owned(), cpu));
        }
        println!();
    }
    print!("{:<18}", "total");
    for x in &rates {
        print!(
            " {:>18}",
            format!(
                "{:.2} ({:.1} %)",
                x["cpu_s_total"].as_f64().unwrap_or(0.0),
                x["cpu_pct_total"].as_f64().unwrap_or(0.0)
            )
        );
    }
    println!();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_of_a_summary() {
        let summary = json!({
            "wall_s": 10.0,
            "control": {"steps": 2000, "deadline_misses": 3, "period_us_p50": 500.0,
                        "period_us_p99": 520.0, "period_us_max": 900.0, "held_steps": 0,
                        "slips": 1, "slipped_s": 0.001, "disabled_at_step": null},
            "latency_us": {"p50": 40.0, "p99": 90.0, "max": 300.0},
            "processes": [{"name": "d2m2-driver", "cpu_s": 2.0},
                          {"name": "recorder", "cpu_s": null}],
        });
        let r = rate_figures(2000.0, 1.0, &summary, Some(0.5), Some(1.0)).unwrap();
        assert_eq!(r["expected_steps"], 2000);
        assert_eq!(r["steps"], 2000);
        assert!((r["deadline_miss_pct"].as_f64().unwrap() - 0.15).abs() < 1e-12);
        assert_eq!(r["period_us"], 500.0);
        let p = r["processes"].as_array().unwrap();
        assert_eq!(p.len(), 3, "the supervisor is added");
        assert_eq!(p[0]["cpu_pct"], 20.0);
        assert_eq!(p[1]["cpu_s"], Value::Null);
        assert_eq!(p[2]["name"], "session");
        assert_eq!(r["cpu_s_total"], 2.5);
        assert_eq!(r["cpu_pct_total"], 25.0);
        // A summary without the driver's figures is an error, not a panic.
        assert!(rate_figures(2000.0, 1.0, &json!({}), None, None).is_err());
    }

    #[test]
    fn the_copies_change_only_the_period_and_the_recording() {
        let dir = TempDir::new().unwrap();
        let session: toml::Table =
            toml::from_str(include_str!("../../../config/session.toml")).unwrap();
        let scenario: toml::Table = toml::from_str(&scenario_text("paper-fig7").unwrap()).unwrap();
        let path = write_run_files(&session, &scenario, 0.00025, &dir.0, "t").unwrap();
        let copy: toml::Table = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let sc = beatforce_sim::Scenario::load(copy["scenario"].as_str().unwrap()).unwrap();
        assert_eq!(sc.control_period_s, 0.00025);
        let bundled = beatforce_sim::Scenario::load("paper-fig7").unwrap();
        assert_eq!(
            beatforce_sim::Scenario {
                control_period_s: bundled.control_period_s,
                ..sc
            },
            bundled
        );
        assert_eq!(copy["heart"], session["heart"]);
        assert_ne!(copy["out"], session["out"]);
        assert!(scenario_text("no-such-scenario").is_err());
    }
}
