//! `force-controller`: the force-control process. For each driver tick `n`
//! it takes the joint state (`d2m2/measured_js`, the tick), the measured tip
//! force of the same step (`d2m2/measured_cf`), the heart motion and the
//! desired force, runs one step of `beatforce_app::ControlLoop` (the
//! scenario's `ForceController` from `beatforce_sim::build_controller`, the
//! same code `beatforce simulate` and `beatforce replay` run) and publishes
//! `d2m2/servo_jf` (`JointTorqueCommand::new(s_n, n, τ).with_inputs(estimate
//! seq, console seq)`, τ clamped to the torque limits) then
//! `controller/operating_state` (`ControllerState`, stamped `s_n`).
//!
//! A scenario with a `[console]` table (`console-contact`) runs, inside
//! `ControlLoop`, the simulator's mode machine and blended position /
//! contact-force controller (`beatforce_sim::build_hybrid_controller`) on
//! the console commands, as `beatforce simulate` does in process; the
//! published state then carries the machine's mode (`position` for Free,
//! `approach`, `contact`, `retract`, `hold`, `fault`, or the guard's).
//! `--heart-input truth --lockstep` with the console replaying the
//! scenario's script reproduces `beatforce simulate --scenario
//! console-contact` (tests/console_contact.rs).
//!
//! # Inputs
//!
//! * `--heart-input estimate` (default): `heart/estimate` from the
//!   heart-estimator, extrapolated to `s_n` when older, faded in and out over
//!   `--blend-s` while usable (converged, tracking not stale); `truth`: the
//!   simulated plant's `heart/measured_cp` as is (as `beatforce simulate`
//!   without `--heart-estimated`); `none`: no heart feed-forward.
//! * `--desired-force console` (default): `console/setpoint_cp`'s desired
//!   force (zero while the deadman is released or without a console
//!   command); `scenario`: the scenario's command profile at `t_n`.
//!
//! # Lockstep (`--lockstep`)
//!
//! Tick `n` (stamps are the simulated instant `s_n = tick_ns(n)`): waits, in
//! this order, for the joint state of step `n`, the tip force of step `n`,
//! then (per input) the heart truth stamped `s_n`, the estimate stamped
//! `s_n`, the console command stamped `s_n`. Older messages are skipped, a
//! later one first is an error, and so is any wait longer than
//! `tick_timeout_s` (`startup_timeout_s` for the first joint state). With
//! `--heart-input truth --desired-force scenario` this reproduces
//! `beatforce simulate` exactly. Ends after the scenario's ticks or when the
//! driver leaves.
//!
//! # Real time (default)
//!
//! Each tick takes the newest joint state, and the tip force of the same
//! step (waiting at most 200 µs for it; otherwise the tick is skipped and
//! counted in `skipped_ticks`). It then takes the newest valid heart
//! message and console command that arrived, if any; the last valid ones are
//! kept across ticks (the subscribers reject messages older than their
//! channel's deadline on arrival).
//!
//! **Input-age policy** (both modes, applied inside `ControlLoop` against
//! the joint state's stamp, so a replay applies the same rule): an estimate
//! older than 5 ms (the `heart/estimate` deadline) is absent (not usable: its
//! feed-forward fades out over `--blend-s`, fault bit `HEART_ESTIMATE`); a
//! console command older than 50 ms (the `console/setpoint_cp` deadline) is
//! absent (desired force zero, fault bit `CONSOLE`). The run ends when the
//! driver leaves; no joint state within `tick_timeout_s` (after the first,
//! `startup_timeout_s` before it) is an error.
//!
//! # Exit
//!
//! On SIGINT/SIGTERM and at the session's end: exit 0 and one
//! `ProcessReport` JSON line on stdout (published `d2m2/servo_jf`,
//! `controller/operating_state`, heartbeat; received joint state, tip force,
//! heart and console channels; details `ticks`, `skipped_ticks`, `law`,
//! `guard_tripped_at_step`, `saturated_ticks`, `model_faults`). Any error:
//! exit 2, one line on stderr.

use anyhow::{Context, Result, bail};
use beatforce_app::{
    Beat, ControlLoop, DesiredForce, HeartFeed, ProcessReport, SessionArgs, Tick, TickFollower,
    TickInputs, Timeouts,
};
use beatforce_control::LawKind;
use beatforce_d2m2::D2m2;
use beatforce_ipc::{
    Channel, ConsoleCommand, ControllerState, HeartEstimate, HeartTruth, JointState,
    JointTorqueCommand, Message, ProcessKind, ProcessState, Publisher, Subscriber,
    SubscriberOptions, TipWrench, WaitOutcome, fault, monotonic_now_ns,
};
use clap::Parser;
use core::cmp::Ordering as Cmp;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// force-controller: the force-control law of a scenario between the D2M2
/// driver, the heart estimator and the console, over iceoryx2.
///
/// Exit status: 0 on success, 2 on any failure (one line on stderr).
#[derive(Parser)]
#[command(name = "force-controller", version, about, long_about = None)]
struct Cli {
    #[command(flatten)]
    session: SessionArgs,
    /// Control law: kb-dob (default, the shipped law, as `beatforce
    /// simulate`), paper, paper-eq11, elastic, pi.
    #[arg(long)]
    controller: Option<String>,
    /// Heart motion fed forward: the estimator's `heart/estimate`, the
    /// simulated plant's truth `heart/measured_cp`, or none.
    #[arg(long, value_enum, default_value_t = HeartFeed::Estimate)]
    heart_input: HeartFeed,
    /// Desired contact force: the console's `console/setpoint_cp`, or the
    /// scenario's command profile.
    #[arg(long, value_enum, default_value_t = DesiredForce::Console)]
    desired_force: DesiredForce,
    /// Time over which the estimate's feed-forward fades in once usable (and
    /// out once not), s, (0, 10].
    #[arg(long, default_value_t = 0.25)]
    blend_s: f64,
    /// Controller settings (TOML, see config/force-controller.toml);
    /// default: the built-in values, equal to that file's.
    #[arg(long, value_name = "PATH")]
    config: Option<PathBuf>,
}

/// How waiting for one tick's message ended.
enum Got<T> {
    Message(T),
    /// Its publisher is gone.
    Left,
    /// SIGINT/SIGTERM.
    Stopped,
}

/// Waits until `sub` delivers the message that `order` says is this tick's
/// (`Equal`); older ones (`Less`) are skipped, a newer one is an error.
/// `now_ns` is the simulated instant the samples are validated at. Beats
/// while waiting.
fn wait_for<T: Message>(
    sub: &mut Subscriber<T>,
    now_ns: u64,
    deadline: Instant,
    ctx: &mut Ctx<'_>,
    what: &str,
    order: impl Fn(&T) -> Cmp,
) -> Result<Got<T>> {
    loop {
        while let Some(m) = sub.try_receive(now_ns)? {
            match order(&m) {
                Cmp::Less => {}
                Cmp::Equal => return Ok(Got::Message(m)),
                Cmp::Greater => bail!("{what}: a message of a later tick arrived first"),
            }
        }
        if ctx.stop.load(Ordering::SeqCst) {
            return Ok(Got::Stopped);
        }
        ctx.beat.tick(ctx.beat_state)?;
        let now = Instant::now();
        if now >= deadline {
            bail!("{what}: nothing within the timeout");
        }
        match sub.wait_until(deadline.min(now + Duration::from_millis(50)))? {
            WaitOutcome::Ready | WaitOutcome::TimedOut | WaitOutcome::Interrupted => {}
            WaitOutcome::PublisherLeft => return Ok(Got::Left),
        }
    }
}

/// What the waiting helpers share.
struct Ctx<'a> {
    stop: &'a AtomicBool,
    beat: Beat,
    beat_state: ProcessState,
}

/// The process's ports.
struct Ports {
    ticks: TickFollower,
    cf: Subscriber<TipWrench>,
    truth: Option<Subscriber<HeartTruth>>,
    estimate: Option<Subscriber<HeartEstimate>>,
    console: Option<Subscriber<ConsoleCommand>>,
    jf: Publisher<JointTorqueCommand>,
    state: Publisher<ControllerState>,
}

/// How the loop ended.
#[derive(Default)]
struct Ending {
    interrupted: bool,
    skipped_ticks: u64,
}

fn run(cli: &Cli) -> Result<()> {
    let cfg = Timeouts::load(cli.config.as_deref())?;
    let mut scenario = cli.session.scenario()?;
    scenario.controller.law = match &cli.controller {
        Some(c) if LawKind::from_name(c).is_none() => {
            bail!("--controller {c}: unknown (kb-dob, paper, paper-eq11, elastic, pi)")
        }
        Some(c) => c.clone(),
        None => LawKind::SHIPPED.name().to_owned(),
    };
    scenario.validate("command line")?;
    let stop = beatforce_app::stop_on_signal()?;
    let robot = D2m2::default_model().context("robot model")?;
    let mut control = ControlLoop::new(
        &scenario,
        &robot,
        cli.heart_input,
        cli.desired_force,
        cli.blend_s,
    )?;
    let lockstep = cli.session.lockstep;
    let period_ns = beatforce_sim::tick_ns(&scenario, 1);
    let steps = (scenario.duration_s / scenario.control_period_s).round() as u64;

    let session = beatforce_app::open_session(
        &cli.session.prefix,
        "force_controller",
        cli.session.lockstep,
    )?;
    let beat = Beat::new(&session, ProcessKind::ForceController)?;
    // Subscribers before the publishers: once the driver sees the torque
    // publisher, every subscriber is there.
    let opts = if lockstep {
        SubscriberOptions::new().buffer_size(8)
    } else {
        SubscriberOptions::new()
    };
    let mut ports = Ports {
        ticks: TickFollower::new(&session, lockstep, period_ns)?,
        cf: session.subscriber(Channel::D2m2MeasuredCf, opts)?,
        truth: match cli.heart_input {
            HeartFeed::Truth => Some(session.subscriber(Channel::HeartMeasuredCp, opts)?),
            _ => None,
        },
        estimate: match cli.heart_input {
            HeartFeed::Estimate => Some(session.subscriber(Channel::HeartEstimate, opts)?),
            _ => None,
        },
        console: match cli.desired_force {
            DesiredForce::Console => Some(session.subscriber(Channel::ConsoleSetpointCp, opts)?),
            DesiredForce::Scenario => None,
        },
        jf: session.publisher(Channel::D2m2ServoJf)?,
        state: session.publisher(Channel::ControllerOperatingState)?,
    };
    let mut ctx = Ctx {
        stop: &stop,
        beat,
        beat_state: ProcessState::Running,
    };
    ctx.beat.now(ProcessState::Running)?;
    tracing::info!(
        prefix = %cli.session.prefix,
        scenario = %scenario.name,
        law = control.law(),
        heart_input = ?cli.heart_input,
        desired_force = ?cli.desired_force,
        lockstep,
        "waiting for the driver"
    );

    let result = if lockstep {
        run_lockstep(&cfg, steps, &mut ports, &mut control, &mut ctx)
    } else {
        run_real_time(&cfg, &mut ports, &mut control, &mut ctx)
    };
    ctx.beat.goodbye();
    let ending = result?;
    tracing::info!(
        ticks = control.ticks(),
        skipped = ending.skipped_ticks,
        interrupted = ending.interrupted,
        "done"
    );

    let mut report = ProcessReport::new("force-controller");
    report
        .published(Channel::D2m2ServoJf, ports.jf.sent())
        .published(Channel::ControllerOperatingState, ports.state.sent())
        .published(ctx.beat.channel(), ctx.beat.sent())
        .received(Channel::D2m2MeasuredJs, ports.ticks.stats())
        .received(Channel::D2m2MeasuredCf, ports.cf.stats());
    if let Some(s) = &ports.truth {
        report.received(s.channel(), s.stats());
    }
    if let Some(s) = &ports.estimate {
        report.received(s.channel(), s.stats());
    }
    if let Some(s) = &ports.console {
        report.received(s.channel(), s.stats());
    }
    report.interrupted = ending.interrupted;
    report.details = serde_json::json!({
        "ticks": control.ticks(),
        "skipped_ticks": ending.skipped_ticks,
        "law": control.law(),
        "guard_tripped_at_step": control.guard_tripped_at_step(),
        "saturated_ticks": control.saturated_ticks(),
        "model_faults": control.model_faults(),
    });
    report.print()
}

/// Publishes the tick's command, then its state; beats (degraded while the
/// guard is latched or the model failed).
fn publish(ports: &mut Ports, ctx: &mut Ctx<'_>, out: &beatforce_app::TickOutput) -> Result<()> {
    let step = out.command.answers_step;
    ports
        .jf
        .send(&out.command)
        .with_context(|| format!("tick {step}: d2m2/servo_jf"))?;
    ports
        .state
        .send(&out.state)
        .with_context(|| format!("tick {step}: controller/operating_state"))?;
    ctx.beat_state = if out.state.fault_bits & (fault::FORCE_GUARD | fault::JOINT_STATE) != 0 {
        ProcessState::Degraded
    } else {
        ProcessState::Running
    };
    ctx.beat.tick(ctx.beat_state)?;
    Ok(())
}

/// The next tick from the follower, beating every ≤ 50 ms while waiting.
/// `None`: the session is over (driver left) or a signal arrived
/// (`interrupted` set).
fn next_tick(
    ports: &mut Ports,
    ctx: &mut Ctx<'_>,
    deadline: Instant,
    timeout_s: f64,
    ending: &mut Ending,
) -> Result<Option<JointState>> {
    loop {
        let now = Instant::now();
        let slice = deadline
            .saturating_duration_since(now)
            .min(Duration::from_millis(50));
        match ports.ticks.next(ctx.stop, slice)? {
            Tick::State(js) => return Ok(Some(js)),
            Tick::Ended => return Ok(None),
            Tick::Stopped => {
                ending.interrupted = true;
                return Ok(None);
            }
            Tick::Idle => {
                ctx.beat.tick(ctx.beat_state)?;
                if Instant::now() >= deadline {
                    bail!("joint state: nothing from the driver within {timeout_s} s");
                }
            }
        }
    }
}

/// Whether a lockstep wait for a peer's message ended the run (`Left` with
/// the driver gone, or a signal); a peer other than the driver leaving while
/// the driver is there is an error.
fn peer_gone<T>(got: Got<T>, ports: &Ports, what: &str, ending: &mut Ending) -> Result<Option<T>> {
    match got {
        Got::Message(m) => Ok(Some(m)),
        Got::Stopped => {
            ending.interrupted = true;
            Ok(None)
        }
        Got::Left if !ports.ticks.driver_connected() => Ok(None),
        Got::Left => bail!("{what}: its publisher left while the driver runs"),
    }
}

fn run_lockstep(
    cfg: &Timeouts,
    steps: u64,
    ports: &mut Ports,
    control: &mut ControlLoop,
    ctx: &mut Ctx<'_>,
) -> Result<Ending> {
    let mut ending = Ending::default();
    let tick_timeout = Duration::from_secs_f64(cfg.tick_timeout_s);
    let mut deadline = Instant::now() + Duration::from_secs_f64(cfg.startup_timeout_s);
    let mut timeout_s = cfg.startup_timeout_s;
    for n in 0..steps {
        let Some(js) = next_tick(ports, ctx, deadline, timeout_s, &mut ending)? else {
            break;
        };
        let s_n = js.stamp.capture_ns;
        deadline = Instant::now() + tick_timeout;
        timeout_s = cfg.tick_timeout_s;
        let got = wait_for(&mut ports.cf, s_n, deadline, ctx, "tip force", |m| {
            m.step.cmp(&n)
        })?;
        let Some(cf) = peer_gone(got, ports, "tip force", &mut ending)? else {
            break;
        };
        let at_s_n = |stamp: beatforce_ipc::Stamp| stamp.capture_ns.cmp(&s_n);
        let mut truth = None;
        if let Some(sub) = ports.truth.as_mut() {
            let got = wait_for(sub, s_n, deadline, ctx, "heart truth", |m| at_s_n(m.stamp))?;
            match peer_gone(got, ports, "heart truth", &mut ending)? {
                Some(m) => truth = Some(m),
                None => break,
            }
        }
        let mut estimate = None;
        if let Some(sub) = ports.estimate.as_mut() {
            let got = wait_for(sub, s_n, deadline, ctx, "heart estimate", |m| {
                at_s_n(m.stamp)
            })?;
            match peer_gone(got, ports, "heart estimate", &mut ending)? {
                Some(m) => estimate = Some(m),
                None => break,
            }
        }
        let mut console = None;
        if let Some(sub) = ports.console.as_mut() {
            let got = wait_for(sub, s_n, deadline, ctx, "console command", |m| {
                at_s_n(m.stamp)
            })?;
            match peer_gone(got, ports, "console command", &mut ending)? {
                Some(m) => console = Some(m),
                None => break,
            }
        }
        let out = control.step(&TickInputs {
            js: &js,
            cf: &cf,
            truth: truth.as_ref(),
            estimate: estimate.as_ref(),
            console: console.as_ref(),
        });
        publish(ports, ctx, &out)?;
    }
    Ok(ending)
}

/// The newest valid message of `sub`, if one arrived, replaces `last`.
fn refresh<T: Message>(sub: Option<&mut Subscriber<T>>, last: &mut Option<T>) -> Result<()> {
    if let Some(sub) = sub
        && let Some(m) = sub.receive_latest(monotonic_now_ns())?
    {
        *last = Some(m);
    }
    Ok(())
}

/// How long a real-time tick waits for the tip force of its step.
const CF_WAIT: Duration = Duration::from_micros(200);

fn run_real_time(
    cfg: &Timeouts,
    ports: &mut Ports,
    control: &mut ControlLoop,
    ctx: &mut Ctx<'_>,
) -> Result<Ending> {
    let mut ending = Ending::default();
    let tick_timeout = Duration::from_secs_f64(cfg.tick_timeout_s);
    let mut deadline = Instant::now() + Duration::from_secs_f64(cfg.startup_timeout_s);
    let mut timeout_s = cfg.startup_timeout_s;
    let mut cf: Option<TipWrench> = None;
    let mut truth: Option<HeartTruth> = None;
    let mut estimate: Option<HeartEstimate> = None;
    let mut console: Option<ConsoleCommand> = None;
    loop {
        let Some(js) = next_tick(ports, ctx, deadline, timeout_s, &mut ending)? else {
            break;
        };
        deadline = Instant::now() + tick_timeout;
        timeout_s = cfg.tick_timeout_s;
        refresh(Some(&mut ports.cf), &mut cf)?;
        if cf.is_none_or(|c| c.step < js.step) {
            // The driver publishes the force before the joint state: this
            // is a rare race; wait briefly for the matching one.
            let until = Instant::now() + CF_WAIT;
            while cf.is_none_or(|c| c.step < js.step) && Instant::now() < until {
                match ports.cf.wait_until(until)? {
                    WaitOutcome::Ready => refresh(Some(&mut ports.cf), &mut cf)?,
                    _ => break,
                }
            }
        }
        let Some(cf_n) = cf.filter(|c| c.step == js.step) else {
            ending.skipped_ticks += 1;
            tracing::debug!(step = js.step, "no tip force of this step: tick skipped");
            continue;
        };
        refresh(ports.truth.as_mut(), &mut truth)?;
        refresh(ports.estimate.as_mut(), &mut estimate)?;
        refresh(ports.console.as_mut(), &mut console)?;
        let out = control.step(&TickInputs {
            js: &js,
            cf: &cf_n,
            truth: truth.as_ref(),
            estimate: estimate.as_ref(),
            console: console.as_ref(),
        });
        publish(ports, ctx, &out)?;
    }
    Ok(ending)
}

fn main() -> ExitCode {
    beatforce_app::main::<Cli>("force-controller", run)
}
