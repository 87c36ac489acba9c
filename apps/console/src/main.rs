//! `console`: the surgeon's master console process. It follows the driver's
//! servo tick (`d2m2/measured_js`, with `beatforce_app::TickFollower`:
//! lockstep every tick in order, real time the newest) and publishes, for
//! tick `n`, one `console/setpoint_cp` `ConsoleCommand` stamped `s_n` (the
//! tick's stamp): the desired force, mode request, deadman, clutch and tip
//! setpoint that its input gives at science time `t_n = tick_time_s(n)`.
//!
//! The input (`--input`) is a [`script::ConsoleInput`]: `script` (default)
//! or `keyboard`.
//!
//! `--input script`:
//!
//! * `--script scenario` (default): the scenario's contact task — desired
//!   force `scenario.force_desired_n(t_n)`, mode `force`, deadman held,
//!   clutch off, tip setpoint at the contact origin (the tip at the robot's
//!   home posture);
//! * `--script FILE.toml`: a timeline of `[[event]]`s, piecewise constant from
//!   each event's `t_s` (see `config/console/paper-contact-task.toml`, the
//!   paper-fig7 command as a script).
//!
//! `--input keyboard`: the interactive terminal console ([`keyboard`]:
//! ratatui + crossterm, alternate screen and raw mode, restored on every
//! exit path; keys, motion scaling, clutch, deadman, workspace limits and
//! jerk-limited smoothing with rsruckig, settings in `config/console.toml`
//! `[keyboard]`). It subscribes to `controller/operating_state` and
//! `heart/estimate` for the screen, and shows `--recording PATH`. `q` ends
//! it (exit 0, details `quit: true`). It needs a terminal on stdout, and
//! its ProcessReport then goes to `--report FILE` (stdout is the screen).
//!
//! `gamepad`: not built. gilrs needs libudev (`libudev-dev`), a system
//! package this machine does not have; the [`script::ConsoleInput`] trait
//! is what a gamepad input would implement (one `ConsoleFrame` per tick
//! from shared atomics, like the keyboard).
//!
//! Ends when the driver leaves (exit 0) or on SIGINT/SIGTERM (exit 0,
//! `interrupted: true`), printing one `ProcessReport` JSON line on stdout
//! (published `console/setpoint_cp` and heartbeat, received joint state;
//! details `ticks`, `script`, `input`), or into `--report FILE` when given. No tick within `startup_timeout_s` (before the
//! first) or `tick_timeout_s` (after it) from `--config` (default
//! `config/console.toml`'s values) is an error: exit 2, one line on stderr.

mod keyboard;
mod script;
mod settings;

use anyhow::{Context, Result, bail};
use beatforce_app::{Beat, ProcessReport, SessionArgs, Tick, TickFollower};
use beatforce_d2m2::D2m2;
use beatforce_ipc::{
    Channel, ConsoleCommand, ControllerState, HeartEstimate, HeartbeatMonitor, ProcessKind,
    ProcessState, Subscriber, SubscriberOptions,
};
use beatforce_sim::{contact_origin_m, tick_ns, tick_time_s};
use clap::Parser;
use keyboard::{Keyboard, ScreenInfo, Shared};
use script::{ConsoleInput, ScenarioScript, Timeline};
use settings::ConsoleSettings;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// console: the surgeon console (scripted or keyboard input), one command
/// per driver tick over iceoryx2.
///
/// Exit status: 0 on success, 2 on any failure (one line on stderr).
#[derive(Parser)]
#[command(name = "console", version, about, long_about = None)]
struct Cli {
    #[command(flatten)]
    session: SessionArgs,
    /// The surgeon's input: `scenario` (the scenario's contact task) or a
    /// TOML timeline of [[event]]s (see config/console/paper-contact-task.toml).
    #[arg(long, default_value = "scenario", value_name = "scenario|FILE.toml")]
    script: String,
    /// Console settings (TOML, see config/console.toml); default: the
    /// built-in values, equal to that file's.
    #[arg(long, value_name = "PATH")]
    config: Option<PathBuf>,
    /// The input: `script` (see --script) or `keyboard` (an interactive
    /// terminal console; needs a terminal). `gamepad` is not built (gilrs
    /// needs libudev, absent here).
    #[arg(long, default_value = "script", value_name = "script|keyboard")]
    input: String,
    /// The session's recording file, shown by the keyboard console.
    #[arg(long, value_name = "PATH")]
    recording: Option<String>,
    /// Write the ProcessReport line into FILE instead of stdout (the
    /// keyboard console's stdout is its screen).
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
}

/// The keyboard console's extra ports: what its screen shows.
struct ScreenFeeds {
    state: Subscriber<ControllerState>,
    estimate: Subscriber<HeartEstimate>,
    /// The driver's heartbeats: whether the robot is enabled.
    driver: HeartbeatMonitor,
}

fn run(cli: &Cli) -> Result<()> {
    let cfg = ConsoleSettings::load(cli.config.as_deref())?;
    let scenario = cli.session.scenario()?;
    let robot = D2m2::default_model().context("robot model")?;
    let origin_m: [f64; 3] = contact_origin_m(&robot).into();
    match cli.input.as_str() {
        "script" => {
            let mut input: Box<dyn ConsoleInput> = if cli.script == "scenario" {
                Box::new(ScenarioScript::new(&scenario, origin_m))
            } else {
                Box::new(Timeline::load(Path::new(&cli.script), origin_m).context("--script")?)
            };
            let r = serve(cli, &cfg, &scenario, input.as_mut(), None, None)?;
            finish(cli, r, false)
        }
        "keyboard" => {
            if !std::io::stdout().is_terminal() {
                bail!("--input keyboard: stdout is not a terminal");
            }
            let mut settings = cfg.keyboard.clone();
            settings.normal_axis = match scenario.tissue.unilateral_axis.as_str() {
                "x" => 0,
                "y" => 1,
                _ => 2,
            };
            let shared = Shared::new();
            let period_s = tick_ns(&scenario, 1) as f64 * 1e-9;
            let mut input = Keyboard::new(&shared, origin_m, &settings, period_s);
            let info = ScreenInfo {
                prefix: cli.session.prefix.clone(),
                recording: cli.recording.clone(),
                settings,
            };
            // The terminal thread owns the terminal; the tick loop below
            // never waits on it (atomics only, see keyboard.rs).
            let (served, screen) = std::thread::scope(|s| {
                let screen = s.spawn(|| keyboard::run_terminal(&shared, &info));
                let served = serve(
                    cli,
                    &cfg,
                    &scenario,
                    &mut input,
                    Some(&shared),
                    Some(&screen),
                );
                shared.done.store(true, Ordering::Relaxed);
                (served, screen.join())
            });
            // The terminal is restored here, before any error is printed.
            let quit = shared.quit.load(Ordering::Relaxed);
            let r = served?;
            match screen {
                Ok(Ok(())) => {}
                Ok(Err(e)) => bail!("terminal: {e}"),
                Err(_) => bail!("terminal thread panicked"),
            }
            finish(cli, r, quit)
        }
        "gamepad" => bail!(
            "--input gamepad: not built (gilrs needs libudev, a system package this machine lacks)"
        ),
        other => bail!("--input {other}: allowed script, keyboard"),
    }
}

/// What the tick loop counted.
struct Served {
    sent: u64,
    interrupted: bool,
    published: [(Channel, u64); 2],
    received: beatforce_ipc::ReceiveStats,
}

/// The tick loop: one command per driver tick from `input`. With `shared`
/// (the keyboard), it also feeds the screen and ends when the surgeon quits
/// (or the terminal thread has ended).
fn serve(
    cli: &Cli,
    cfg: &ConsoleSettings,
    scenario: &beatforce_sim::Scenario,
    input: &mut dyn ConsoleInput,
    shared: Option<&Shared>,
    screen: Option<&std::thread::ScopedJoinHandle<'_, std::io::Result<()>>>,
) -> Result<Served> {
    let cfg = cfg.timeouts();
    let stop = beatforce_app::stop_on_signal()?;
    let session =
        beatforce_app::open_session(&cli.session.prefix, "console", cli.session.lockstep)?;
    let mut beat = Beat::new(&session, ProcessKind::Console)?;
    let lockstep = cli.session.lockstep;
    let mut ticks = TickFollower::new(&session, lockstep, tick_ns(scenario, 1))?;
    let mut publisher = session.publisher::<ConsoleCommand>(Channel::ConsoleSetpointCp)?;
    let mut feeds = match shared {
        Some(_) => Some(ScreenFeeds {
            state: session
                .subscriber(Channel::ControllerOperatingState, SubscriberOptions::new())?,
            estimate: session.subscriber(Channel::HeartEstimate, SubscriberOptions::new())?,
            driver: session.heartbeat_monitor(
                ProcessKind::D2m2Driver,
                beatforce_ipc::LIVENESS_DEADLINE_NS,
                beatforce_ipc::monotonic_now_ns(),
            )?,
        }),
        None => None,
    };
    beat.now(ProcessState::Running)?;
    if shared.is_none() {
        tracing::info!(prefix = %cli.session.prefix, scenario = %scenario.name, script = %cli.script, lockstep, "waiting for the driver");
    }

    let mut deadline = Instant::now() + Duration::from_secs_f64(cfg.startup_timeout_s);
    let mut timeout_s = cfg.startup_timeout_s;
    let mut sent = 0u64;
    let mut interrupted = false;
    let result = loop {
        if let Some(sh) = shared
            && (sh.quit.load(Ordering::Relaxed) || screen.is_some_and(|h| h.is_finished()))
        {
            break Ok(());
        }
        let slice = deadline
            .saturating_duration_since(Instant::now())
            .min(Duration::from_millis(50));
        match ticks.next(&stop, slice) {
            Err(e) => break Err(e),
            Ok(Tick::Ended) => break Ok(()),
            Ok(Tick::Stopped) => {
                interrupted = true;
                break Ok(());
            }
            Ok(Tick::Idle) => {
                if Instant::now() >= deadline {
                    break Err(anyhow::anyhow!(
                        "no driver tick within {timeout_s} s (session `{}`)",
                        cli.session.prefix
                    ));
                }
            }
            Ok(Tick::State(js)) => {
                deadline = Instant::now() + Duration::from_secs_f64(cfg.tick_timeout_s);
                timeout_s = cfg.tick_timeout_s;
                if let (Some(sh), Some(f)) = (shared, feeds.as_mut()) {
                    let now = beatforce_ipc::monotonic_now_ns();
                    match f.state.receive_latest(now) {
                        Ok(Some(c)) => {
                            // Sensing instant → here (meaningless in
                            // lockstep, whose stamps are simulated time).
                            let age_ns = (!cli.session.lockstep)
                                .then(|| now.saturating_sub(c.stamp.capture_ns));
                            sh.store_controller(&c, age_ns);
                        }
                        Ok(None) => {}
                        Err(e) => break Err(e.into()),
                    }
                    match f.estimate.receive_latest(now) {
                        Ok(Some(e)) => sh.store_estimate(&e),
                        Ok(None) => {}
                        Err(e) => break Err(e.into()),
                    }
                    match f.driver.poll(now) {
                        Ok(l) => sh.store_robot(l, f.driver.reported_state()),
                        Err(e) => break Err(e.into()),
                    }
                }
                let t = tick_time_s(scenario, js.step as usize);
                let f = input.command(t);
                let cmd = ConsoleCommand::new(
                    js.stamp.capture_ns,
                    f.tip_setpoint_m,
                    f.desired_force_n,
                    script::to_wire(f.mode),
                    f.deadman,
                    f.clutch,
                );
                if let Err(e) = publisher
                    .send(&cmd)
                    .with_context(|| format!("tick {}", js.step))
                {
                    break Err(e);
                }
                sent += 1;
            }
        }
        if let Err(e) = beat.tick(ProcessState::Running) {
            break Err(e);
        }
    };
    beat.goodbye();
    result?;
    Ok(Served {
        sent,
        interrupted,
        published: [
            (Channel::ConsoleSetpointCp, publisher.sent()),
            (beat.channel(), beat.sent()),
        ],
        received: ticks.stats(),
    })
}

/// The ProcessReport: on stdout, or into `--report FILE`.
fn finish(cli: &Cli, r: Served, quit: bool) -> Result<()> {
    tracing::info!(ticks = r.sent, interrupted = r.interrupted, quit, "done");
    let mut report = ProcessReport::new("console");
    for (ch, n) in r.published {
        report.published(ch, n);
    }
    report.received(Channel::D2m2MeasuredJs, r.received);
    report.interrupted = r.interrupted;
    report.details = serde_json::json!({
        "ticks": r.sent,
        "script": cli.script,
        "input": cli.input,
        "quit": quit,
    });
    match &cli.report {
        None => report.print(),
        Some(path) => {
            let line = serde_json::to_string(&report)?;
            std::fs::write(path, format!("{line}\n"))
                .with_context(|| format!("--report {}", path.display()))
        }
    }
}

fn main() -> ExitCode {
    beatforce_app::main::<Cli>("console", run)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_shipped_config_is_the_default() {
        let text = include_str!("../../../config/console.toml");
        assert_eq!(
            crate::settings::ConsoleSettings::from_toml(text, "console.toml").unwrap(),
            crate::settings::ConsoleSettings::default()
        );
    }
}
