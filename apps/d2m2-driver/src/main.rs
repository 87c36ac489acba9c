//! `d2m2-driver`: the D2M2 robot's process, and the session's clock.
//!
//! Behind a [`HardwareInterface`] (here the simulated backend
//! [`SimBackend`]: the plant, force sensor and heart ground truth of a
//! scenario, `beatforce_sim::World`) it runs the servo loop at the
//! scenario's control period `h` (0.7 ms). Tick `n`: sense once, publish the
//! heart truth (`heart/measured_cp`), the measured tip force
//! (`d2m2/measured_cf`) and the joint state (`d2m2/measured_js`, last: it is
//! the tick), all stamped `s_n`; then take the `d2m2/servo_jf` command whose
//! `answers_step == n` and apply it over `[t_n, t_{n+1})`.
//!
//! # Modes
//!
//! * **Lockstep** (`--lockstep`): `s_n = tick_ns(n)` (simulated time); the
//!   driver waits as long as needed for the command of tick `n` (up to
//!   `tick_timeout_s`, else exit 2), so the run reproduces `beatforce
//!   simulate` exactly (tests/lockstep.rs). Wall-clock timing is still
//!   reported; `deadline_misses` is 0 by definition.
//! * **Real time** (default): `s_n = monotonic_now_ns()` at sensing. Ticks
//!   are paced on absolute deadlines `d_n = anchor + (n − n_a)·h` from one
//!   `Instant` (no drift). A tick that starts more than h/2 late (the
//!   driver was descheduled) re-anchors the schedule at its start — a
//!   *slip*, counted with its lateness (`slips`, `slipped_s`) — instead of
//!   bursting through the passed deadlines, which would leave the
//!   controller no time to answer and turn every tick of the burst into a
//!   miss. The simulated plant's time then lags wall-clock time by the
//!   total slip. The command of tick `n` is
//!   awaited until `d_{n+1}`; when it arrives the plant is advanced at once
//!   and the driver sleeps to `d_{n+1}`. Waiting: on this 2-core VM with
//!   iceoryx2 0.10 a WaitSet interval of 700 µs fires only about every
//!   1.1 ms, and iceoryx2's own listener timed wait (a socket receive
//!   timeout) ends ~8 ms after any sub-millisecond timeout, so neither can
//!   end a 0.7 ms period. `Subscriber::wait_until` therefore waits in
//!   `ppoll(2)` on the listener's descriptor with the exact time left to
//!   the deadline (see beatforce-ipc): the driver blocks until the command
//!   arrives or the deadline passes, with no polling; sleeps use the
//!   high-resolution timer with 1 µs timer slack (best effort). SCHED_FIFO
//!   made things worse there and is not used.
//!
//! # Safety behaviour (real time; see `policy.rs`, `config/d2m2-driver.toml`)
//!
//! * No command for tick `n` by `d_{n+1}`: a **deadline miss**. The last
//!   good command is applied again until `hold_after_missed` misses in a
//!   row (default 3: 2.1 ms without a command); the `hold_after_missed`-th
//!   applies the **hold** torque `τ = g(q) − d·q̇` (gravity compensation from the backend's
//!   model plus joint damping `hold_damping_nm_s_per_rad`, from the
//!   encoders): the arm neither sags onto the tissue under its own weight
//!   nor drives into it. Measured on the console-contact session with the
//!   controller frozen (SIGSTOP) for 70 ms during 2 N contact: peak force
//!   12.2 N with a zero-torque hold, 2.07 N with this one.
//! * No usable command for `command_timeout_s` (default 30 ms, the da
//!   Vinci Research Kit's watchdog): the robot is **disabled** (zero torque,
//!   amplifiers off, power-off brakes engaged: the simulated backend locks
//!   every joint, see `hardware.rs`) for the rest of the session; the
//!   driver keeps its clock running to the end, reports `disabled_at_step`,
//!   and beats `Degraded` (also while holding).
//! * A command for an old tick (a late answer) is counted and ignored; a
//!   command for a future tick is an error (emergency stop, exit 2).
//!   If the controller leaves, its commands stop: hold, then disable.
//!
//! # Output
//!
//! At exit one line on stdout, a `beatforce_app::ProcessReport`
//! (`"process": "d2m2-driver"`): samples published per channel (heartbeat
//! included), the torque subscriber's counters, `interrupted`, and
//! `details` = `{mode, scenario, heart, steps, period_us_p50/p99/max`
//! (interval between consecutive sensing instants), `deadline_misses,
//! late_commands, held_steps, hold_episodes, hold_reaction_ms_max`
//! (the longest time from the last command's arrival to the first tick on
//! the hold torque), `hold_onsets_ns` (CLOCK_MONOTONIC instants of the first
//! ticks of the first 16 hold episodes), `disabled_at_step, disabled_at_ns,
//! latency_us {p50, p99, max}`
//! (publish of the joint state → arrival of its command, late ones
//! included), `axes {x, y, z: {phase2_rms_n, phase2_max_abs_n,
//! phase3_rms_n, peak_force_n}}` (metrics of the *true* contact force, as
//! `beatforce simulate --json`), `peak_force_n, stopped}` (`stopped`: why
//! the plant stopped early, or null). Logs go to stderr.
//!
//! # Exit status
//!
//! 0 on success, also when the robot was disabled and when stopped by
//! SIGINT/SIGTERM (the report then says `"interrupted": true`); 2 on any
//! error (bad flag or config, no controller within `startup_timeout_s`, a
//! lockstep tick timeout, a command for a future tick, IPC failure), with
//! one line on stderr and nothing on stdout.

#[cfg(test)]
mod alloc_tests;
mod config;
mod hardware;
mod histogram;
mod policy;

use anyhow::{Context, Result, bail};
use beatforce_app::{Beat, ProcessReport, SessionArgs};
use beatforce_d2m2::{D2m2, Vector5};
use beatforce_heart::HeartSource;
use beatforce_ipc::{
    Channel, ControllerState, HeartTruth, JointState, JointTorqueCommand, ProcessKind,
    ProcessState, Publisher, Subscriber, SubscriberOptions, TipWrench, WaitOutcome,
    monotonic_now_ns,
};
use beatforce_sim::{AxisMetrics, Scenario, Simulation, tick_ns};
use clap::Parser;
use config::DriverConfig;
use hardware::{HardwareInterface, SimBackend};
use histogram::Histogram;
use policy::{CommandPolicy, Source};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// d2m2-driver: the D2M2 robot process (simulated backend) and the
/// session's servo clock, in real time (default) or lockstep with the force
/// controller over iceoryx2.
///
/// Exit status: 0 on success, 2 on any failure (one line on stderr).
#[derive(Parser)]
#[command(name = "d2m2-driver", version, about, long_about = None)]
struct Cli {
    #[command(flatten)]
    session: SessionArgs,
    /// Driver settings (TOML, see config/d2m2-driver.toml); default: the
    /// built-in values, equal to that file's.
    #[arg(long, value_name = "PATH")]
    config: Option<PathBuf>,
}

/// The ports of the driver.
struct Ports {
    heart: Publisher<HeartTruth>,
    cf: Publisher<TipWrench>,
    js: Publisher<JointState>,
    jf: Subscriber<JointTorqueCommand>,
    /// The controller's state, for a console scenario's task metrics.
    state: Subscriber<ControllerState>,
    /// The newest tick a controller state answered.
    state_step: Option<u64>,
}

/// Publish instants of the recent ticks, to time late answers.
const RING: usize = 64;

/// Timing figures, allocated before the loop.
struct Timing {
    period: Histogram,
    latency: Histogram,
    last_start: Option<Instant>,
    published: [Option<(u64, Instant)>; RING],
    late_commands: u64,
}

impl Timing {
    fn new() -> Self {
        Self {
            period: Histogram::new(Histogram::DEFAULT_BINS),
            latency: Histogram::new(Histogram::DEFAULT_BINS),
            last_start: None,
            published: [None; RING],
            late_commands: 0,
        }
    }

    fn tick_started(&mut self, at: Instant) {
        if let Some(prev) = self.last_start {
            self.period.record(at - prev);
        }
        self.last_start = Some(at);
    }

    fn published(&mut self, step: u64, at: Instant) {
        self.published[step as usize % RING] = Some((step, at));
    }

    /// Records the latency of a command answering `step`, seen at `at`.
    fn answered(&mut self, step: u64, at: Instant) {
        if let Some((s, p)) = self.published[step as usize % RING]
            && s == step
        {
            self.latency.record(at.saturating_duration_since(p));
        }
    }
}

/// How the loop ended, beyond the timing.
#[derive(Default)]
struct Outcome {
    stopped: Option<String>,
    interrupted: bool,
    deadline_misses: u64,
    held_steps: u64,
    disabled_at_step: Option<u64>,
    /// Real time: ticks that started more than half a period late, after
    /// which the schedule was re-anchored (see `run_real_time`).
    slips: u64,
    /// Their total lateness, s (simulated time lags wall-clock time by it).
    slipped_s: f64,
    /// Times the commands stopped long enough for the hold.
    hold_episodes: u64,
    /// The longest time from the last command's arrival to the first tick
    /// on the hold torque (the reaction to a dead or frozen controller), ms.
    hold_reaction_ms_max: Option<f64>,
    /// CLOCK_MONOTONIC instants of the first ticks on the hold torque of
    /// the first [`MAX_HOLD_ONSETS`] hold episodes, ns (a fault injector
    /// measures fault → hold with them); `hold_onsets` of them are set.
    hold_onsets_ns: [u64; MAX_HOLD_ONSETS],
    hold_onsets: usize,
    /// CLOCK_MONOTONIC instant the robot was disabled, ns.
    disabled_at_ns: Option<u64>,
}

/// Hold onsets the driver reports (a fixed array: the loop allocates
/// nothing).
const MAX_HOLD_ONSETS: usize = 16;

/// Takes every waiting command at `now_ns` while tick `n` is pending;
/// returns the one answering `n` if `want` (and none was taken before).
/// Old answers are counted as late; a future one is an error.
fn take_commands(
    jf: &mut Subscriber<JointTorqueCommand>,
    now_ns: u64,
    n: u64,
    mut want: bool,
    timing: &mut Timing,
) -> Result<Option<JointTorqueCommand>> {
    let mut found = None;
    while let Some(cmd) = jf.try_receive(now_ns)? {
        let at = Instant::now();
        match cmd.answers_step.cmp(&n) {
            core::cmp::Ordering::Equal if want => {
                timing.answered(n, at);
                found = Some(cmd);
                want = false;
            }
            core::cmp::Ordering::Less | core::cmp::Ordering::Equal => {
                // A late answer to an old tick (or a second answer to this one).
                timing.late_commands += 1;
                timing.answered(cmd.answers_step, at);
            }
            core::cmp::Ordering::Greater => bail!(
                "torque command answers tick {} while tick {n} is pending",
                cmd.answers_step
            ),
        }
    }
    Ok(found)
}

/// Senses tick `n` once and publishes it stamped `stamp_ns`; the joint
/// velocities (for the hold torque).
/// The publish instant of the tick is taken just before the joint state
/// goes out: its notification may wake the controller and, on a busy
/// machine, preempt this process before it could read the clock again.
fn sense_and_publish(
    hw: &mut SimBackend<'_>,
    ports: &mut Ports,
    n: u64,
    stamp_ns: u64,
    timing: &mut Timing,
) -> Result<(Vector5, Vector5)> {
    let (q, qd) = hw.read_encoders()?;
    let force = hw.read_force_sensor()?;
    let h = hw.heart_truth();
    ports
        .heart
        .send(&HeartTruth::new(
            stamp_ns,
            h.position_m.into(),
            h.velocity_m_s.into(),
            h.acceleration_m_s2.into(),
        ))
        .with_context(|| format!("tick {n}"))?;
    ports
        .cf
        .send(&TipWrench::new(stamp_ns, n, force))
        .with_context(|| format!("tick {n}"))?;
    timing.published(n, Instant::now());
    ports
        .js
        .send(&JointState::new(stamp_ns, n, q.into(), qd.into()))
        .with_context(|| format!("tick {n}"))?;
    Ok((q, qd))
}

/// Applies `tau` over this period; `false` (and `out.stopped`) if the plant
/// stopped.
fn apply(
    hw: &mut SimBackend<'_>,
    scenario: &Scenario,
    n: u64,
    tau: &Vector5,
    out: &mut Outcome,
) -> bool {
    match hw.write_torques(tau) {
        Ok(()) => true,
        Err(e) => {
            let t = beatforce_sim::tick_time_s(scenario, n as usize);
            tracing::warn!("plant stopped at t = {t:.4} s: {e}");
            out.stopped = Some(format!("{e} at t = {t:.4} s"));
            false
        }
    }
}

/// Feeds every controller state that arrived to the task metrics (after a
/// tick is applied: the controller publishes its state after its command).
fn take_states(hw: &mut SimBackend<'_>, ports: &mut Ports, now_ns: u64) -> Result<()> {
    while let Some(state) = ports.state.try_receive(now_ns)? {
        hw.observe_controller(&state);
        ports.state_step = Some(state.answers_step);
    }
    Ok(())
}

/// At the end of the run: the states of the last ticks, for up to 50 ms
/// (`now_ns`: the clock states are checked against).
fn take_last_states(
    hw: &mut SimBackend<'_>,
    ports: &mut Ports,
    now_ns: impl Fn() -> u64,
) -> Result<()> {
    let Some(last) = hw.tick().checked_sub(1).map(|n| n as u64) else {
        return Ok(());
    };
    let give_up = Instant::now() + Duration::from_millis(50);
    while ports.state_step.is_none_or(|s| s < last) && Instant::now() < give_up {
        ports.state.wait_until(give_up)?;
        take_states(hw, ports, now_ns())?;
    }
    Ok(())
}

/// The lockstep loop: wait as long as needed (up to `tick_timeout_s`).
fn run_lockstep(
    cfg: &DriverConfig,
    scenario: &Scenario,
    hw: &mut SimBackend<'_>,
    ports: &mut Ports,
    beat: &mut Beat,
    stop: &AtomicBool,
    timing: &mut Timing,
) -> Result<Outcome> {
    let mut out = Outcome::default();
    let tick_timeout = secs(cfg.tick_timeout_s);
    'ticks: for n in 0..hw.steps() as u64 {
        if stop.load(Ordering::SeqCst) {
            out.interrupted = true;
            break;
        }
        timing.tick_started(Instant::now());
        let ns = tick_ns(scenario, n as usize);
        sense_and_publish(hw, ports, n, ns, timing)?;
        let deadline = Instant::now() + tick_timeout;
        let cmd = loop {
            // Short waits, so that a signal is seen within 50 ms; wait
            // first, then take.
            let now = Instant::now();
            let outcome = ports
                .jf
                .wait_until(deadline.min(now + Duration::from_millis(50)))?;
            if let Some(cmd) = take_commands(&mut ports.jf, ns, n, true, timing)? {
                break cmd;
            }
            if outcome == WaitOutcome::PublisherLeft {
                hw.estop();
                bail!("the force controller left at tick {n}")
            }
            if stop.load(Ordering::SeqCst) {
                out.interrupted = true;
                break 'ticks;
            }
            if Instant::now() >= deadline {
                hw.estop();
                bail!(
                    "no torque command for tick {n} within {} s",
                    cfg.tick_timeout_s
                );
            }
        };
        beat.tick(ProcessState::Running)?;
        if !apply(hw, scenario, n, &Vector5::from(cmd.tau_nm), &mut out) {
            break;
        }
        take_states(hw, ports, ns)?;
    }
    let end_ns = tick_ns(scenario, hw.tick());
    take_last_states(hw, ports, || end_ns)?;
    Ok(out)
}

/// Sleeps to `deadline` on the high-resolution timer, then takes (and
/// counts as late) whatever arrived meanwhile for ticks up to `n`.
fn sleep_to_deadline(
    ports: &mut Ports,
    deadline: Instant,
    n: u64,
    timing: &mut Timing,
) -> Result<()> {
    let now = Instant::now();
    if deadline > now {
        std::thread::sleep(deadline - now);
    }
    if ports.jf.wait_until(Instant::now())? == WaitOutcome::Ready {
        take_commands(&mut ports.jf, monotonic_now_ns(), n, false, timing)?;
    }
    Ok(())
}

/// Best effort: 1 µs timer slack for this thread (Linux; default 50 µs), so
/// sleeps and timed waits end when asked.
fn tighten_timer_slack() {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: prctl(PR_SET_TIMERSLACK) takes an integer and touches no memory.
        let r = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong) };
        if r != 0 {
            tracing::debug!("PR_SET_TIMERSLACK refused; sleeps keep the default slack");
        }
    }
}

/// The real-time loop (see the crate docs).
fn run_real_time(
    cfg: &DriverConfig,
    scenario: &Scenario,
    hw: &mut SimBackend<'_>,
    ports: &mut Ports,
    beat: &mut Beat,
    stop: &AtomicBool,
    timing: &mut Timing,
) -> Result<Outcome> {
    tighten_timer_slack();
    let mut out = Outcome::default();
    let period_ns = (scenario.control_period_s * 1e9).round() as u64;
    let damping = cfg.hold_damping_nm_s_per_rad;
    let t0 = Instant::now();
    let since_t0_ns = |at: Instant| at.saturating_duration_since(t0).as_nanos() as u64;
    // The schedule: tick n is due at anchor + (n − anchor_n)·h. A tick that
    // starts more than half a period late (the process was descheduled)
    // re-anchors it at its start instead of bursting through the missed
    // deadlines: a burst would give the controller no time to answer, so
    // every tick of it would miss. The slip is counted and reported.
    let mut anchor = t0;
    let mut anchor_n = 0u64;
    let at = |anchor: Instant, k: u64| anchor + Duration::from_nanos(period_ns.saturating_mul(k));
    let mut policy = CommandPolicy::new(cfg.hold_after_missed, cfg.command_timeout_s, 0);
    let mut last_tau = Vector5::zeros();
    let mut last_command_at: Option<Instant> = None;
    let mut holding = false;
    let mut was_degraded = false;
    let mut controller_left = false;
    for n in 0..hw.steps() as u64 {
        if stop.load(Ordering::SeqCst) {
            out.interrupted = true;
            break;
        }
        let start = Instant::now();
        let due = at(anchor, n - anchor_n);
        if start > due + Duration::from_nanos(period_ns / 2) {
            out.slips += 1;
            out.slipped_s += (start - due).as_secs_f64();
            anchor = start;
            anchor_n = n;
        }
        timing.tick_started(start);
        let stamp_ns = monotonic_now_ns();
        let (q, qd) = match sense_and_publish(hw, ports, n, stamp_ns, timing) {
            Ok(state) => state,
            Err(e) if policy.disabled_at().is_some() => {
                // Disabled (brakes on), the joint state cannot leave the
                // channel's bounds; if it ever does, end: the plant failed.
                hw.estop();
                let t = beatforce_sim::tick_time_s(scenario, n as usize);
                tracing::warn!("stopped at t = {t:.4} s while disabled: {e:#}");
                out.stopped = Some(format!("{e:#} at t = {t:.4} s, robot disabled"));
                break;
            }
            Err(e) => {
                hw.estop();
                return Err(e);
            }
        };
        let next = at(anchor, n + 1 - anchor_n);

        // The command of tick n, up to the next deadline.
        // Wait first, then take: a wait that finds samples clears their
        // notifications, so none is left to wake the next wait early.
        let cmd = loop {
            ports.jf.wait_until(next)?;
            if ports.jf.publisher_count() == 0 && !controller_left {
                controller_left = true;
                tracing::warn!(tick = n, "the force controller left");
            }
            let c = take_commands(&mut ports.jf, monotonic_now_ns(), n, true, timing)?;
            if c.is_some() || Instant::now() >= next {
                break c;
            }
        };
        let source = match &cmd {
            Some(_) => policy.arrived(n, since_t0_ns(Instant::now())),
            None => policy.missed(n, since_t0_ns(Instant::now())),
        };
        if source == Source::Command {
            last_command_at = Some(Instant::now());
            holding = false;
        }
        let tau = match (source, &cmd) {
            (Source::Command, Some(c)) => {
                last_tau = Vector5::from(c.tau_nm);
                last_tau
            }
            (Source::RepeatLast, _) => last_tau,
            (Source::Hold, _) => {
                if !holding {
                    holding = true;
                    if out.hold_onsets < MAX_HOLD_ONSETS {
                        out.hold_onsets_ns[out.hold_onsets] = monotonic_now_ns();
                        out.hold_onsets += 1;
                    }
                    if let Some(at) = last_command_at {
                        let ms = at.elapsed().as_secs_f64() * 1e3;
                        out.hold_episodes += 1;
                        out.hold_reaction_ms_max =
                            Some(out.hold_reaction_ms_max.map_or(ms, |m: f64| m.max(ms)));
                    }
                }
                hw.gravity_torque(&q) - qd * damping
            }
            (Source::Disabled, _) | (Source::Command, None) => {
                if out.disabled_at_step.is_none() {
                    out.disabled_at_step = policy.disabled_at();
                    out.disabled_at_ns = Some(monotonic_now_ns());
                    hw.disable();
                    tracing::warn!(
                        tick = n,
                        "no usable torque command for {} s: robot disabled for the rest of the session",
                        cfg.command_timeout_s
                    );
                }
                Vector5::zeros()
            }
        };
        let degraded = policy.degraded();
        if degraded != was_degraded {
            if degraded {
                beat.now(ProcessState::Degraded)?;
                if policy.disabled_at().is_none() {
                    tracing::warn!(tick = n, "torque commands missing: holding");
                }
            } else {
                beat.now(ProcessState::Running)?;
                tracing::info!(tick = n, "torque commands back: running");
            }
            was_degraded = degraded;
        }
        beat.tick(if degraded {
            ProcessState::Degraded
        } else {
            ProcessState::Running
        })?;
        if !apply(hw, scenario, n, &tau, &mut out) {
            break;
        }
        take_states(hw, ports, monotonic_now_ns())?;
        if cmd.is_some() {
            sleep_to_deadline(ports, next, n, timing)?;
        }
    }
    take_last_states(hw, ports, monotonic_now_ns)?;
    out.deadline_misses = policy.misses();
    out.held_steps = policy.held_steps();
    out.disabled_at_step = policy.disabled_at();
    Ok(out)
}

fn axes_json(m: &[AxisMetrics; 3]) -> serde_json::Value {
    let a = |i: usize| {
        json!({
            "phase2_rms_n": m[i].phase2_rms_n,
            "phase2_max_abs_n": m[i].phase2_max_abs_n,
            "phase3_rms_n": m[i].phase3_rms_n,
            "peak_force_n": m[i].peak_force_n,
        })
    };
    json!({"x": a(0), "y": a(1), "z": a(2)})
}

fn run(cli: &Cli) -> Result<()> {
    let cfg = DriverConfig::load(cli.config.as_deref())?;
    let scenario = cli.session.scenario()?;
    let lockstep = cli.session.lockstep;
    let mode = if lockstep { "lockstep" } else { "real-time" };
    let stop = beatforce_app::stop_on_signal()?;
    let heart = HeartSource::load(&scenario.heart.source, scenario.seed)?;
    let robot = D2m2::default_model().context("robot model")?;
    let sim = Simulation::new(&scenario, &robot).context("cannot build the simulation")?;
    let mut hw = SimBackend::new(&sim, heart.truth());

    let session =
        beatforce_app::open_session(&cli.session.prefix, "d2m2_driver", cli.session.lockstep)?;
    let mut beat = Beat::new(&session, ProcessKind::D2m2Driver)?;
    let mut ports = Ports {
        heart: session.publisher::<HeartTruth>(Channel::HeartMeasuredCp)?,
        cf: session.publisher::<TipWrench>(Channel::D2m2MeasuredCf)?,
        js: session.publisher::<JointState>(Channel::D2m2MeasuredJs)?,
        jf: session
            .subscriber::<JointTorqueCommand>(Channel::D2m2ServoJf, SubscriberOptions::new())?,
        state: session.subscriber::<ControllerState>(
            Channel::ControllerOperatingState,
            SubscriberOptions::new().buffer_size(64),
        )?,
        state_step: None,
    };
    beat.now(ProcessState::Running)?;
    let mut timing = Timing::new();
    let result = drive(
        cli,
        &cfg,
        &scenario,
        &mut hw,
        &mut ports,
        &mut beat,
        &stop,
        &mut timing,
    );
    hw.disable();
    beat.goodbye();
    let out = result?;

    let metrics = hw.metrics();
    let task = hw.task_metrics();
    let period = timing.period.summary();
    let latency = timing.latency.summary();
    tracing::info!(
        mode,
        steps = hw.tick(),
        period_us_p50 = period.p50,
        period_us_p99 = period.p99,
        deadline_misses = out.deadline_misses,
        latency_us_p50 = latency.p50,
        interrupted = out.interrupted,
        "done"
    );
    let mut report = ProcessReport::new("d2m2-driver");
    report
        .published(Channel::HeartMeasuredCp, ports.heart.sent())
        .published(Channel::D2m2MeasuredCf, ports.cf.sent())
        .published(Channel::D2m2MeasuredJs, ports.js.sent())
        .published(beat.channel(), beat.sent())
        .received(Channel::D2m2ServoJf, ports.jf.stats())
        .received(Channel::ControllerOperatingState, ports.state.stats());
    report.interrupted = out.interrupted;
    report.details = json!({
        "mode": mode,
        "scenario": scenario.name,
        "heart": scenario.heart.source,
        "steps": hw.tick(),
        "period_us_p50": period.p50,
        "period_us_p99": period.p99,
        "period_us_max": period.max,
        "deadline_misses": out.deadline_misses,
        "late_commands": timing.late_commands,
        "held_steps": out.held_steps,
        "slips": out.slips,
        "slipped_s": out.slipped_s,
        "hold_episodes": out.hold_episodes,
        "hold_reaction_ms_max": out.hold_reaction_ms_max,
        "hold_onsets_ns": &out.hold_onsets_ns[..out.hold_onsets],
        "disabled_at_step": out.disabled_at_step,
        "disabled_at_ns": out.disabled_at_ns,
        "latency_us": latency,
        "axes": axes_json(&metrics),
        "peak_force_n": metrics.iter().map(|a| a.peak_force_n).fold(0.0, f64::max),
        "stopped": out.stopped,
        "contact": task.as_ref().map(|(c, _)| beatforce_app::contact_json(c)),
        "controller_states_unmatched": task.map(|(_, u)| u),
    });
    report.print()
}

/// Start-up, then the loop of the mode.
#[allow(clippy::too_many_arguments)]
fn drive(
    cli: &Cli,
    cfg: &DriverConfig,
    scenario: &Scenario,
    hw: &mut SimBackend<'_>,
    ports: &mut Ports,
    beat: &mut Beat,
    stop: &AtomicBool,
    timing: &mut Timing,
) -> Result<Outcome> {
    // Start-up: samples have no history, so tick 0 goes out only once the
    // controller listens on every channel and publishes torques.
    let startup = Instant::now() + secs(cfg.startup_timeout_s);
    tracing::info!(prefix = %cli.session.prefix, scenario = %scenario.name, "waiting for the force controller");
    loop {
        if stop.load(Ordering::SeqCst) {
            tracing::info!("interrupted before start");
            return Ok(Outcome {
                interrupted: true,
                ..Outcome::default()
            });
        }
        if ports.heart.subscriber_count() > 0
            && ports.cf.subscriber_count() > 0
            && ports.js.subscriber_count() > 0
            && ports.jf.publisher_count() > 0
        {
            break;
        }
        if Instant::now() >= startup {
            bail!(
                "no force controller on session `{}` within {} s",
                cli.session.prefix,
                cfg.startup_timeout_s
            );
        }
        beat.tick(ProcessState::Running)?;
        std::thread::sleep(Duration::from_millis(2));
    }
    let lockstep = cli.session.lockstep;
    tracing::info!(
        steps = hw.steps(),
        lockstep,
        "force controller connected: running"
    );
    hw.enable()?;
    if lockstep {
        run_lockstep(cfg, scenario, hw, ports, beat, stop, timing)
    } else {
        run_real_time(cfg, scenario, hw, ports, beat, stop, timing)
    }
}

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s)
}

fn main() -> ExitCode {
    beatforce_app::main::<Cli>("d2m2-driver", run)
}
