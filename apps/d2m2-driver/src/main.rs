//! `d2m2-driver`: the D2M2 robot's process. Behind a [`HardwareInterface`]
//! (here the simulated backend: plant, force sensor, heart ground truth of a
//! scenario) it publishes, each tick `n`, the heart truth
//! (`heart/measured_cp`), the measured tip force (`d2m2/measured_cf`) and
//! the joint state (`d2m2/measured_js`, last: it is the tick), then waits
//! for the `d2m2/servo_jf` command whose `answers_step == n` and applies it
//! over the period.
//!
//! Lockstep (`--lockstep`): every stamp is the simulated instant
//! `tick_ns(n)`, and the driver waits as long as needed (up to
//! `tick_timeout_s`). At the end it prints exactly one JSON object on stdout:
//! the per-axis metrics of the *true* contact force, as `beatforce simulate
//! --json` computes them, and `steps`.
//!
//! Exit status: 0 on success (also when stopped by SIGINT/SIGTERM: the JSON
//! then says `"interrupted": true`), 2 on any error, with one line on stderr.

mod hardware;

use anyhow::{Context, Result, bail};
use beatforce_app::{SessionArgs, Timeouts};
use beatforce_d2m2::{D2m2, Vector5};
use beatforce_heart::HeartSource;
use beatforce_ipc::{
    Channel, HeartTruth, JointState, JointTorqueCommand, Session, SessionConfig, SignalHandling,
    SubscriberOptions, TipWrench, WaitOutcome,
};
use beatforce_sim::{AxisMetrics, Simulation, tick_ns};
use clap::Parser;
use hardware::{HardwareInterface, SimBackend};
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// d2m2-driver: the D2M2 robot process (simulated backend), lockstep with
/// the force controller over iceoryx2.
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

#[derive(Serialize)]
struct JsonAxis {
    phase2_rms_n: f64,
    phase2_max_abs_n: f64,
    phase3_rms_n: f64,
    peak_force_n: f64,
}

#[derive(Serialize)]
struct JsonAxes {
    x: JsonAxis,
    y: JsonAxis,
    z: JsonAxis,
}

#[derive(Serialize)]
struct JsonReport<'a> {
    scenario: &'a str,
    heart: &'a str,
    mode: &'static str,
    axes: JsonAxes,
    peak_force_n: f64,
    stopped: Option<String>,
    interrupted: bool,
    steps: usize,
}

fn json_axes(m: &[AxisMetrics; 3]) -> JsonAxes {
    let a = |i: usize| JsonAxis {
        phase2_rms_n: m[i].phase2_rms_n,
        phase2_max_abs_n: m[i].phase2_max_abs_n,
        phase3_rms_n: m[i].phase3_rms_n,
        peak_force_n: m[i].peak_force_n,
    };
    JsonAxes {
        x: a(0),
        y: a(1),
        z: a(2),
    }
}

fn run(cli: &Cli) -> Result<()> {
    let cfg = Timeouts::load(cli.config.as_deref())?;
    let scenario = cli.session.scenario()?;
    if !cli.session.lockstep {
        bail!("real-time mode is not implemented yet: run with --lockstep");
    }
    let stop = beatforce_app::stop_on_signal()?;
    let heart = HeartSource::load(&scenario.heart.source, scenario.seed)?;
    let robot = D2m2::default_model().context("robot model")?;
    let sim = Simulation::new(&scenario, &robot).context("cannot build the simulation")?;
    let mut hw = SimBackend::new(&sim, heart.truth());

    let session = Session::open(
        &SessionConfig::new(cli.session.prefix.as_str())
            .node_name("d2m2_driver")
            .signal_handling(SignalHandling::Application),
    )
    .with_context(|| format!("--prefix {}", cli.session.prefix))?;
    let mut heart_pub = session.publisher::<HeartTruth>(Channel::HeartMeasuredCp)?;
    let mut cf_pub = session.publisher::<TipWrench>(Channel::D2m2MeasuredCf)?;
    let mut js_pub = session.publisher::<JointState>(Channel::D2m2MeasuredJs)?;
    let mut jf_sub =
        session.subscriber::<JointTorqueCommand>(Channel::D2m2ServoJf, SubscriberOptions::new())?;

    // Start-up: samples have no history, so tick 0 goes out only once the
    // controller listens on every channel and publishes torques.
    let startup = Instant::now() + secs(cfg.startup_timeout_s);
    tracing::info!(prefix = %cli.session.prefix, scenario = %scenario.name, "waiting for the force controller");
    loop {
        if stop.load(Ordering::SeqCst) {
            tracing::info!("interrupted before start");
            return Ok(());
        }
        if heart_pub.subscriber_count() > 0
            && cf_pub.subscriber_count() > 0
            && js_pub.subscriber_count() > 0
            && jf_sub.publisher_count() > 0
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
        std::thread::sleep(Duration::from_millis(2));
    }
    tracing::info!(
        steps = hw.steps(),
        "force controller connected: running in lockstep"
    );

    hw.enable()?;
    let steps = hw.steps();
    let tick_timeout = secs(cfg.tick_timeout_s);
    let mut stopped = None;
    let mut interrupted = false;
    let started = Instant::now();
    'ticks: for n in 0..steps {
        let ns = tick_ns(&scenario, n);
        let (q, qd) = hw.read_encoders()?;
        let force = hw.read_force_sensor()?;
        let h = hw.heart_truth();
        heart_pub
            .send(&HeartTruth::new(
                ns,
                h.position_m.into(),
                h.velocity_m_s.into(),
                h.acceleration_m_s2.into(),
            ))
            .with_context(|| format!("tick {n}"))?;
        cf_pub
            .send(&TipWrench::new(ns, n as u64, force))
            .with_context(|| format!("tick {n}"))?;
        js_pub
            .send(&JointState::new(ns, n as u64, q.into(), qd.into()))
            .with_context(|| format!("tick {n}"))?;

        let deadline = Instant::now() + tick_timeout;
        let tau = loop {
            if stop.load(Ordering::SeqCst) {
                interrupted = true;
                break 'ticks;
            }
            // Short waits, so that a signal is seen within 50 ms.
            let now = Instant::now();
            if now >= deadline {
                hw.estop();
                bail!(
                    "no torque command for tick {n} within {} s",
                    cfg.tick_timeout_s
                );
            }
            match jf_sub.wait_until(deadline.min(now + Duration::from_millis(50)))? {
                WaitOutcome::Ready => {}
                WaitOutcome::TimedOut | WaitOutcome::Interrupted => continue,
                WaitOutcome::PublisherLeft => {
                    hw.estop();
                    bail!("the force controller left at tick {n}")
                }
            }
            let mut found = None;
            while let Some(cmd) = jf_sub.try_receive(ns)? {
                match cmd.answers_step.cmp(&(n as u64)) {
                    core::cmp::Ordering::Less => {} // a late answer to an old tick
                    core::cmp::Ordering::Equal => found = Some(cmd),
                    core::cmp::Ordering::Greater => bail!(
                        "torque command answers tick {} while tick {n} is pending",
                        cmd.answers_step
                    ),
                }
            }
            if let Some(cmd) = found {
                break Vector5::from(cmd.tau_nm);
            }
        };
        if let Err(e) = hw.write_torques(&tau) {
            let t = beatforce_sim::tick_time_s(&scenario, n);
            tracing::warn!("plant stopped at t = {t:.4} s: {e}");
            stopped = Some(format!("{e} at t = {t:.4} s"));
            break;
        }
    }
    hw.disable();
    let wall = started.elapsed().as_secs_f64();
    tracing::info!(
        steps = hw.tick(),
        wall_s = wall,
        interrupted,
        "done ({:.1} µs per tick)",
        wall * 1e6 / hw.tick().max(1) as f64
    );
    let metrics = hw.metrics();
    let report = JsonReport {
        scenario: &scenario.name,
        heart: &scenario.heart.source,
        mode: "lockstep",
        axes: json_axes(&metrics),
        peak_force_n: metrics.iter().map(|a| a.peak_force_n).fold(0.0, f64::max),
        stopped,
        interrupted,
        steps: hw.tick(),
    };
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s)
}

fn main() -> ExitCode {
    let cli = match beatforce_app::parse_args::<Cli>() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    beatforce_app::init_logging();
    beatforce_app::finish("d2m2-driver", run(&cli))
}
