//! `console`: the surgeon's master console process. It follows the driver's
//! servo tick (`d2m2/measured_js`, with `beatforce_app::TickFollower`:
//! lockstep every tick in order, real time the newest) and publishes, for
//! tick `n`, one `console/setpoint_cp` `ConsoleCommand` stamped `s_n` (the
//! tick's stamp): the desired force, mode request, deadman, clutch and tip
//! setpoint that its input gives at science time `t_n = tick_time_s(n)`.
//!
//! The input is a [`script::ConsoleInput`]; for now a script:
//!
//! * `--script scenario` (default): the scenario's contact task — desired
//!   force `scenario.force_desired_n(t_n)`, mode `force`, deadman held,
//!   clutch off, tip setpoint at the contact origin (the tip at the robot's
//!   home posture);
//! * `--script FILE.toml`: a timeline of `[[event]]`s, piecewise constant from
//!   each event's `t_s` (see `config/console/paper-contact-task.toml`, the
//!   paper-fig7 command as a script).
//!
//! Keyboard and gamepad inputs will implement the same trait.
//!
//! Ends when the driver leaves (exit 0) or on SIGINT/SIGTERM (exit 0,
//! `interrupted: true`), printing one `ProcessReport` JSON line on stdout
//! (published `console/setpoint_cp` and heartbeat, received joint state;
//! details `ticks`, `script`). No tick within `startup_timeout_s` (before the
//! first) or `tick_timeout_s` (after it) from `--config` (default
//! `config/console.toml`'s values) is an error: exit 2, one line on stderr.

mod script;

use anyhow::{Context, Result};
use beatforce_app::{Beat, ProcessReport, SessionArgs, Tick, TickFollower, Timeouts};
use beatforce_d2m2::D2m2;
use beatforce_ipc::{Channel, ConsoleCommand, ProcessKind, ProcessState};
use beatforce_sim::{contact_origin_m, tick_ns, tick_time_s};
use clap::Parser;
use script::{ConsoleInput, ScenarioScript, Timeline};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// console: the surgeon console (scripted input), one command per driver
/// tick over iceoryx2.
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
}

fn run(cli: &Cli) -> Result<()> {
    let cfg = Timeouts::load(cli.config.as_deref())?;
    let scenario = cli.session.scenario()?;
    let robot = D2m2::default_model().context("robot model")?;
    let origin_m: [f64; 3] = contact_origin_m(&robot).into();
    let mut input: Box<dyn ConsoleInput> = if cli.script == "scenario" {
        Box::new(ScenarioScript::new(&scenario, origin_m))
    } else {
        Box::new(Timeline::load(Path::new(&cli.script), origin_m).context("--script")?)
    };
    let stop = beatforce_app::stop_on_signal()?;
    let session =
        beatforce_app::open_session(&cli.session.prefix, "console", cli.session.lockstep)?;
    let mut beat = Beat::new(&session, ProcessKind::Console)?;
    let lockstep = cli.session.lockstep;
    let mut ticks = TickFollower::new(&session, lockstep, tick_ns(&scenario, 1))?;
    let mut publisher = session.publisher::<ConsoleCommand>(Channel::ConsoleSetpointCp)?;
    beat.now(ProcessState::Running)?;
    tracing::info!(prefix = %cli.session.prefix, scenario = %scenario.name, script = %cli.script, lockstep, "waiting for the driver");

    let mut deadline = Instant::now() + Duration::from_secs_f64(cfg.startup_timeout_s);
    let mut timeout_s = cfg.startup_timeout_s;
    let mut sent = 0u64;
    let mut interrupted = false;
    let result = loop {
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
                let t = tick_time_s(&scenario, js.step as usize);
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
    tracing::info!(ticks = sent, interrupted, "done");
    let mut report = ProcessReport::new("console");
    report
        .published(Channel::ConsoleSetpointCp, publisher.sent())
        .published(beat.channel(), beat.sent())
        .received(Channel::D2m2MeasuredJs, ticks.stats());
    report.interrupted = interrupted;
    report.details = serde_json::json!({ "ticks": sent, "script": cli.script });
    report.print()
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
            beatforce_app::Timeouts::from_toml(text, "console.toml").unwrap(),
            beatforce_app::Timeouts::default()
        );
    }
}
