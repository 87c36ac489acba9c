//! One force-control tick from session messages: the code the
//! `force-controller` process runs (and `beatforce replay` re-runs on a
//! recording), equal tick for tick to what `beatforce_sim::Simulation::run_with`
//! computes offline.
//!
//! [`ControlLoop`] owns the scenario's `ForceController`
//! (`beatforce_sim::build_controller`), its state, the feed-forward gate of
//! the heart estimate (`beatforce_control::FeedForwardGate`) and the contact
//! origin (`beatforce_sim::contact_origin_m`). [`ControlLoop::step`] takes
//! one tick's messages ([`TickInputs`]) and returns the torque command and the
//! controller state to publish ([`TickOutput`]).
//!
//! # The heart input ([`HeartFeed`])
//!
//! * `Truth`: the `HeartTruth` message as is, ungated (as `Simulation::run`);
//!   a missing truth gives zero heart motion and [`fault::HEART_ESTIMATE`].
//! * `Estimate`: the `HeartEstimate` message, extrapolated to the joint
//!   state's stamp when it is older (`dt = (js − est)·1e-9 s`:
//!   `x + ẋ·dt + ½ẍ·dt²`, `ẋ + ẍ·dt`, `ẍ`; in lockstep `dt = 0` and the
//!   message is used untouched, so the result is bit-identical to the
//!   simulator's), usable when converged, tracking not stale and present,
//!   then faded in and out by the gate over `blend_s` exactly as `run_with`
//!   does. While the estimate is missing the gate fades out the last raw
//!   input it had (no jump).
//! * `None`: zero heart motion (no feed-forward).
//!
//! # Input-age policy
//!
//! The ages are checked here, against the joint state's stamp (the tick's
//! clock), so that the process and a replay apply the same rule: an
//! estimate older than the `heart/estimate` deadline (5 ms) or a console
//! command older than the `console/setpoint_cp` deadline (50 ms) counts as
//! absent. An input stamped later than the joint state (a real-time race) is
//! used as is.
//!
//! # The desired force ([`DesiredForce`])
//!
//! * `Scenario`: `scenario.force_desired_n(t_n)`, `t_n = tick_time_s(step)`.
//! * `Console`: the console command's `desired_force_n` while its deadman is
//!   held; zero with the deadman released ([`fault::DEADMAN`]) or with no
//!   (fresh) console command ([`fault::CONSOLE`]).
//!
//! # Fault bits and mode of the published state
//!
//! [`fault::HEART_ESTIMATE`]: the estimate is missing, stale or not usable
//! (feed `Estimate`), or the truth is missing (feed `Truth`);
//! [`fault::CONSOLE`]: no fresh console command (desired `Console`);
//! [`fault::DEADMAN`]: deadman released; [`fault::FORCE_GUARD`]: the guard
//! latched (mode `GuardRetract`, `GuardHold` once every axis holds);
//! [`fault::JOINT_STATE`]: the controller's model failed at this joint state
//! (a singularity; mode `Fault`, the safe hold is commanded). A saturated
//! torque has no fault bit: it is counted ([`ControlLoop::saturated_ticks`]).
//! Otherwise the mode is `Force`.
//!
//! # The console path (a scenario with a `[console]` table)
//!
//! Then the loop runs the simulator's blended position / contact-force
//! controller (`beatforce_sim::build_hybrid_controller`: the mode machine and
//! `HybridController` of `beatforce_control`) instead of the force
//! controller, fed each tick by `beatforce_sim::console_hybrid_input` — the
//! same glue the simulator's console-driven run calls — from a console frame:
//!
//! * `Console`: the console command (mode request mapped from the wire's
//!   `ModeRequest`, deadman, clutch, tip setpoint, desired force). Without a
//!   fresh command the last frame is used with `console_stale` set (the
//!   machine holds) and [`fault::CONSOLE`];
//! * `Scenario`: the scenario's own console script
//!   (`beatforce_sim::console_timeline`) at `t_n`, as `beatforce simulate`.
//!
//! A missing heart truth (feed `Truth`) sets `input_stale` (the machine
//! holds). The published state: mode `Position` (machine Free), `Approach`,
//! `Contact`, `Retract`, `Hold`, `Fault`; `GuardRetract` / `GuardHold` while
//! the guard is tripped; `Fault` with [`fault::JOINT_STATE`] on a model
//! failure. Its desired force is the machine's rate-limited force command on
//! the normal axis (zero on the others); [`fault::DEADMAN`] while the
//! frame's deadman is released. With `Truth` and the scenario's script, or
//! in lockstep with the console process replaying the same script, this is
//! `Simulation::run` of the console scenario, tick for tick.

use anyhow::{Context, Result, bail};
use beatforce_control::{
    ControllerInput, ControllerState as LawState, FeedForwardGate, ForceController, HeartInput,
    HybridController, HybridState, Mode,
};
use beatforce_d2m2::{D2m2, Vector3, Vector5};
use beatforce_ipc::{
    Channel, ConsoleCommand, ControllerMode, ControllerState, HeartEstimate, HeartTruth,
    JointState, JointTorqueCommand, TipWrench, fault,
};
use beatforce_sim::console::{ConsoleFrame, ConsoleInput, Timeline};
use beatforce_sim::{
    Scenario, build_controller, build_hybrid_controller, console_hybrid_input, console_timeline,
    contact_origin_m, tick_time_s,
};

/// Where the controller's heart motion comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum HeartFeed {
    /// No heart motion (no feed-forward).
    None,
    /// The simulated plant's ground truth (`heart/measured_cp`).
    Truth,
    /// The heart-estimator's estimate (`heart/estimate`), gated.
    Estimate,
}

/// Where the desired contact force comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DesiredForce {
    /// The surgeon console's command (`console/setpoint_cp`).
    Console,
    /// The scenario's command profile.
    Scenario,
}

/// One tick's messages. `js` is the tick; `cf` must be of the same step.
#[derive(Debug, Clone, Copy)]
pub struct TickInputs<'a> {
    /// The joint state of the tick (its stamp is the tick's clock).
    pub js: &'a JointState,
    /// The measured tip force of the same step.
    pub cf: &'a TipWrench,
    /// The heart truth (used with [`HeartFeed::Truth`]).
    pub truth: Option<&'a HeartTruth>,
    /// The newest heart estimate (used with [`HeartFeed::Estimate`]).
    pub estimate: Option<&'a HeartEstimate>,
    /// The newest console command (used with [`DesiredForce::Console`]).
    pub console: Option<&'a ConsoleCommand>,
}

/// What to publish for the tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput {
    /// `d2m2/servo_jf`: τ clamped to the torque limits, answering `js.step`.
    pub command: JointTorqueCommand,
    /// `controller/operating_state`.
    pub state: ControllerState,
}

/// The console path: the hybrid controller, its state, and where its
/// console frames come from.
struct Hybrid {
    controller: HybridController,
    state: HybridState,
    /// `DesiredForce::Scenario`: the scenario's script, read in process.
    timeline: Option<Timeline>,
    /// The last console frame received (used, stale, while none is fresh).
    last_frame: ConsoleFrame,
}

/// The wire's mode request as the mode machine's.
pub fn mode_request(m: beatforce_ipc::ModeRequest) -> beatforce_control::ModeRequest {
    use beatforce_control::ModeRequest as M;
    use beatforce_ipc::ModeRequest as W;
    match m {
        W::NoChange => M::NoChange,
        W::Idle => M::Idle,
        W::Position => M::Position,
        W::Force => M::Force,
        W::Reset => M::Reset,
    }
}

/// A console command as the console frame it was made from.
pub fn console_frame(c: &ConsoleCommand) -> ConsoleFrame {
    ConsoleFrame {
        desired_force_n: c.desired_force_n,
        // Validated on receive; an unknown byte cannot reach here.
        mode: c
            .mode_request()
            .map_or(beatforce_control::ModeRequest::NoChange, mode_request),
        deadman: c.deadman == 1,
        clutch: c.clutch == 1,
        tip_setpoint_m: c.tip_setpoint_m,
    }
}

/// The mode machine's mode on the wire (the guard and model faults aside).
pub fn wire_mode(m: Mode) -> ControllerMode {
    match m {
        Mode::Free => ControllerMode::Position,
        Mode::Approach => ControllerMode::Approach,
        Mode::Contact => ControllerMode::Contact,
        Mode::Retract => ControllerMode::Retract,
        Mode::Hold => ControllerMode::Hold,
        Mode::Fault => ControllerMode::Fault,
    }
}

/// The console mode machine's mode a reported [`ControllerMode`] stands for:
/// the inverse of [`wire_mode`], and for the force path's and the guard's
/// modes the nearest one (Idle and GuardHold: Hold; Force: Contact;
/// GuardRetract: Retract). Used where the reported mode is all there is
/// (the driver's task metrics).
pub fn machine_mode(m: ControllerMode) -> Mode {
    match m {
        ControllerMode::Position => Mode::Free,
        ControllerMode::Approach => Mode::Approach,
        ControllerMode::Contact | ControllerMode::Force => Mode::Contact,
        ControllerMode::Retract | ControllerMode::GuardRetract => Mode::Retract,
        ControllerMode::Hold | ControllerMode::GuardHold | ControllerMode::Idle => Mode::Hold,
        ControllerMode::Fault => Mode::Fault,
    }
}

/// The force-control loop of a scenario, one tick per [`ControlLoop::step`].
pub struct ControlLoop {
    scenario: Scenario,
    robot: D2m2,
    controller: ForceController,
    law_state: LawState,
    hybrid: Option<Hybrid>,
    gate: FeedForwardGate,
    last_raw: HeartInput,
    origin_m: Vector3<f64>,
    feed: HeartFeed,
    desired: DesiredForce,
    blend_s: f64,
    estimate_max_age_ns: u64,
    console_max_age_ns: u64,
    tally: Tally,
    estimate_usable_at_step: Option<u64>,
}

/// `m` extrapolated by `dt_s` ≥ 0 (constant acceleration).
fn extrapolate(x: [f64; 3], xd: [f64; 3], xdd: [f64; 3], dt_s: f64) -> HeartInput {
    let (x, xd, xdd) = (Vector3::from(x), Vector3::from(xd), Vector3::from(xdd));
    HeartInput {
        displacement_m: x + xd * dt_s + xdd * (0.5 * dt_s * dt_s),
        velocity_m_s: xd + xdd * dt_s,
        acceleration_m_s2: xdd,
    }
}

/// The estimate as a raw heart input at the instant `now_ns`: untouched when
/// stamped at (or after) `now_ns`, extrapolated when older.
pub(crate) fn estimate_at(est: &HeartEstimate, now_ns: u64) -> HeartInput {
    if est.stamp.capture_ns >= now_ns {
        return HeartInput {
            displacement_m: Vector3::from(est.x_m),
            velocity_m_s: Vector3::from(est.xd_m_s),
            acceleration_m_s2: Vector3::from(est.xdd_m_s2),
        };
    }
    let dt_s = (now_ns - est.stamp.capture_ns) as f64 * 1e-9;
    extrapolate(est.x_m, est.xd_m_s, est.xdd_m_s2, dt_s)
}

/// Whether a message stamped `stamp_ns` is older than `max_age_ns` at `now_ns`.
fn too_old(stamp_ns: u64, now_ns: u64, max_age_ns: u64) -> bool {
    now_ns.saturating_sub(stamp_ns) > max_age_ns
}

impl ControlLoop {
    /// The loop of `scenario` (its `controller.law` already chosen by the
    /// caller) on the robot `robot`, with the heart feed `feed`, the desired
    /// force from `desired`, and the estimate's fade-in time `blend_s`
    /// ((0, 10] s). Allocates; `step` does not.
    pub fn new(
        scenario: &Scenario,
        robot: &D2m2,
        feed: HeartFeed,
        desired: DesiredForce,
        blend_s: f64,
    ) -> Result<Self> {
        if !(blend_s.is_finite() && blend_s > 0.0 && blend_s <= 10.0) {
            bail!("--blend-s {blend_s}: out of range (0, 10]");
        }
        // On an estimated heart motion the force controller runs the
        // scenario's gains for it, as `beatforce simulate --heart-estimated`
        // does (`Scenario::for_estimated_heart`).
        let controller = match feed {
            HeartFeed::Estimate => build_controller(&scenario.for_estimated_heart(), robot),
            HeartFeed::None | HeartFeed::Truth => build_controller(scenario, robot),
        }
        .context("cannot build the controller")?;
        let law_state = controller.initial_state();
        let hybrid = match &scenario.console {
            None => None,
            Some(_) => {
                let controller = build_hybrid_controller(scenario, robot)
                    .context("cannot build the console controller")?;
                let timeline = match desired {
                    DesiredForce::Scenario => {
                        console_timeline(scenario, robot).context("the scenario's console")?
                    }
                    DesiredForce::Console => None,
                };
                Some(Hybrid {
                    state: controller.initial_state(),
                    controller,
                    timeline,
                    // The timeline's frame before its first event.
                    last_frame: ConsoleFrame {
                        desired_force_n: [0.0; 3],
                        mode: beatforce_control::ModeRequest::Idle,
                        deadman: false,
                        clutch: false,
                        tip_setpoint_m: contact_origin_m(robot).into(),
                    },
                })
            }
        };
        Ok(Self {
            scenario: scenario.clone(),
            robot: robot.clone(),
            controller,
            law_state,
            hybrid,
            gate: FeedForwardGate::default(),
            last_raw: HeartInput::default(),
            origin_m: contact_origin_m(robot),
            feed,
            desired,
            blend_s,
            estimate_max_age_ns: Channel::HeartEstimate.bounds().max_age_ns,
            console_max_age_ns: Channel::ConsoleSetpointCp.bounds().max_age_ns,
            tally: Tally::default(),
            estimate_usable_at_step: None,
        })
    }

    /// Whether the console path runs (the scenario has a `[console]`).
    pub fn is_hybrid(&self) -> bool {
        self.hybrid.is_some()
    }

    /// The mode machine's mode after the last tick (console path only).
    pub fn machine_mode(&self) -> Option<Mode> {
        self.hybrid.as_ref().map(|h| h.state.modes.mode)
    }

    /// The heart feed.
    pub fn feed(&self) -> HeartFeed {
        self.feed
    }

    /// The source of the desired force.
    pub fn desired(&self) -> DesiredForce {
        self.desired
    }

    /// The law's name.
    pub fn law(&self) -> &'static str {
        self.scenario.law().name()
    }

    /// Ticks computed so far.
    pub fn ticks(&self) -> u64 {
        self.tally.ticks
    }

    /// Ticks whose torque exceeded a joint limit (and was clamped).
    pub fn saturated_ticks(&self) -> u64 {
        self.tally.saturated_ticks
    }

    /// Ticks on which the controller's model failed (singularity).
    pub fn model_faults(&self) -> u64 {
        self.tally.model_faults
    }

    /// The step at which the force guard first tripped.
    pub fn guard_tripped_at_step(&self) -> Option<u64> {
        self.tally.guard_tripped_at_step
    }

    /// The step at which the estimate first became usable.
    pub fn estimate_usable_at_step(&self) -> Option<u64> {
        self.estimate_usable_at_step
    }

    /// One tick. Deterministic: the same inputs in the same order give
    /// bit-identical outputs. Allocation-free.
    pub fn step(&mut self, inputs: &TickInputs<'_>) -> TickOutput {
        let js = inputs.js;
        let now_ns = js.stamp.capture_ns;
        let h = self.scenario.control_period_s;
        let mut faults = 0u32;
        let mut heart_stale = false;
        let mut heart_lost = false;

        let estimate = inputs
            .estimate
            .filter(|e| !too_old(e.stamp.capture_ns, now_ns, self.estimate_max_age_ns));
        let console = inputs
            .console
            .filter(|c| !too_old(c.stamp.capture_ns, now_ns, self.console_max_age_ns));

        let heart = match self.feed {
            HeartFeed::None => HeartInput::default(),
            HeartFeed::Truth => match inputs.truth {
                Some(t) => HeartInput {
                    displacement_m: Vector3::from(t.x_m),
                    velocity_m_s: Vector3::from(t.xd_m_s),
                    acceleration_m_s2: Vector3::from(t.xdd_m_s2),
                },
                None => {
                    faults |= fault::HEART_ESTIMATE;
                    heart_stale = true;
                    HeartInput::default()
                }
            },
            HeartFeed::Estimate => {
                let usable = match estimate {
                    Some(e) => {
                        self.last_raw = estimate_at(e, now_ns);
                        e.converged == 1 && e.tracking_stale == 0
                    }
                    None => false,
                };
                if usable {
                    if self.estimate_usable_at_step.is_none() {
                        self.estimate_usable_at_step = Some(js.step);
                    }
                } else {
                    faults |= fault::HEART_ESTIMATE;
                    heart_lost = true;
                }
                self.gate.step(usable, &self.last_raw, h, self.blend_s)
            }
        };

        if self.hybrid.is_some() {
            let heart_feed = HeartFeedState {
                input: heart,
                stale: heart_stale,
                lost: heart_lost,
            };
            return self.step_hybrid(inputs, heart_feed, estimate, console, faults);
        }

        let desired_n = match self.desired {
            DesiredForce::Scenario => self
                .scenario
                .force_desired_n(tick_time_s(&self.scenario, js.step as usize)),
            DesiredForce::Console => match console {
                Some(c) if c.deadman == 1 => c.desired_force_n,
                Some(_) => {
                    faults |= fault::DEADMAN;
                    [0.0; 3]
                }
                None => {
                    faults |= fault::CONSOLE;
                    [0.0; 3]
                }
            },
        };

        let input = ControllerInput {
            q_rad: Vector5::from(js.q_rad),
            qd_rad_s: Vector5::from(js.qd_rad_s),
            tip_force_n: Vector3::from(inputs.cf.force_n),
            heart,
            contact_origin_m: self.origin_m,
            force_desired_n: Vector3::from(desired_n),
        };
        let out = self.controller.step(&mut self.law_state, &input);
        let guard_holding = self.law_state.guard.hold_at_m.iter().all(Option::is_some);
        let (tau, mode) = self.tally.close(
            &self.robot,
            js.step,
            &out.tau_nm,
            out.model_fault,
            out.guard_tripped,
            guard_holding,
            ControllerMode::Force,
            &mut faults,
        );
        let task = (desired_n, [0.0; 3]);
        tick_output(
            now_ns, inputs, tau, mode, desired_n, task, faults, estimate, console,
        )
    }

    /// The console path's tick (see the module's documentation).
    fn step_hybrid(
        &mut self,
        inputs: &TickInputs<'_>,
        heart: HeartFeedState,
        estimate: Option<&HeartEstimate>,
        console: Option<&ConsoleCommand>,
        mut faults: u32,
    ) -> TickOutput {
        let js = inputs.js;
        let now_ns = js.stamp.capture_ns;
        let Some(hy) = self.hybrid.as_mut() else {
            unreachable!("step_hybrid without the console path")
        };
        let mut console_stale = false;
        let frame = match hy.timeline.as_mut() {
            Some(timeline) => timeline.command(tick_time_s(&self.scenario, js.step as usize)),
            None => {
                match console {
                    Some(c) => hy.last_frame = console_frame(c),
                    None => {
                        faults |= fault::CONSOLE;
                        console_stale = true;
                    }
                }
                hy.last_frame
            }
        };
        if !frame.deadman {
            faults |= fault::DEADMAN;
        }
        let mut input = console_hybrid_input(
            &hy.controller,
            &frame,
            Vector5::from(js.q_rad),
            Vector5::from(js.qd_rad_s),
            Vector3::from(inputs.cf.force_n),
            heart.input,
        );
        input.console_stale = console_stale;
        input.input_stale = heart.stale;
        input.heart_lost = heart.lost;
        let out = hy.controller.step(&mut hy.state, &input);
        let guard_holding = hy.state.guard.hold_at_m.iter().all(Option::is_some);
        let (tau, mode) = self.tally.close(
            &self.robot,
            js.step,
            &out.tau_nm,
            out.model_fault,
            out.guard_tripped,
            guard_holding,
            wire_mode(out.modes.mode),
            &mut faults,
        );
        let mut desired_n = [0.0; 3];
        desired_n[hy.controller.machine().config().normal_axis] = out.modes.force_command_n;
        let task = (frame.desired_force_n, out.modes.setpoint_m);
        tick_output(
            now_ns, inputs, tau, mode, desired_n, task, faults, estimate, console,
        )
    }
}

/// The heart-motion input of a tick on the console path: the (gated)
/// motion, whether a truth feed is missing (`stale`: the machine holds), and
/// whether an estimate feed is unusable (`lost`: the machine retracts).
#[derive(Clone, Copy, Debug)]
struct HeartFeedState {
    input: HeartInput,
    stale: bool,
    lost: bool,
}

/// What the loop counts across ticks, and the post-step rule both paths
/// share: clamp, count, and the mode and fault bits a step's outcome means.
#[derive(Debug, Default)]
struct Tally {
    ticks: u64,
    saturated_ticks: u64,
    model_faults: u64,
    guard_tripped_at_step: Option<u64>,
}

impl Tally {
    /// The clamped torque and the reported mode of a step whose law output
    /// was `raw_tau` (`running`: the mode when nothing overrides it).
    #[allow(clippy::too_many_arguments)]
    fn close(
        &mut self,
        robot: &D2m2,
        step: u64,
        raw_tau: &Vector5,
        model_fault: bool,
        guard_tripped: bool,
        guard_holding: bool,
        running: ControllerMode,
        faults: &mut u32,
    ) -> (Vector5, ControllerMode) {
        let tau = robot.clamp_torque(raw_tau);
        if tau != *raw_tau {
            self.saturated_ticks += 1;
        }
        let mode = if model_fault {
            self.model_faults += 1;
            *faults |= fault::JOINT_STATE;
            ControllerMode::Fault
        } else if guard_tripped {
            *faults |= fault::FORCE_GUARD;
            if guard_holding {
                ControllerMode::GuardHold
            } else {
                ControllerMode::GuardRetract
            }
        } else {
            running
        };
        if guard_tripped && self.guard_tripped_at_step.is_none() {
            self.guard_tripped_at_step = Some(step);
        }
        self.ticks += 1;
        (tau, mode)
    }
}

/// The command (stamped as the tick, naming its inputs) and the state
/// (`task`: the force as requested and the mode machine's setpoint).
#[allow(clippy::too_many_arguments)]
fn tick_output(
    now_ns: u64,
    inputs: &TickInputs<'_>,
    tau: Vector5,
    mode: ControllerMode,
    desired_n: [f64; 3],
    task: ([f64; 3], [f64; 3]),
    faults: u32,
    estimate: Option<&HeartEstimate>,
    console: Option<&ConsoleCommand>,
) -> TickOutput {
    let command = JointTorqueCommand::new(now_ns, inputs.js.step, tau.into()).with_inputs(
        estimate.map_or(0, |e| e.stamp.seq),
        console.map_or(0, |c| c.stamp.seq),
    );
    let state = ControllerState::new(now_ns, mode, desired_n, inputs.cf.force_n, faults).with_task(
        inputs.js.step,
        task.0,
        task.1,
    );
    TickOutput { command, state }
}

#[cfg(test)]
mod tests {
    use super::*;
    use beatforce_estimate::HeartEstimator;
    use beatforce_heart::{HeartSource, TrackerConfig};
    use beatforce_ipc::{ModeRequest, Stamp};
    use beatforce_sim::{
        EstimatedHeart, RunOptions, Simulation, World, tick_ns, tracking_emulation,
    };

    fn scenario(name: &str, duration_s: f64) -> Scenario {
        let mut s = Scenario::bundled(name).unwrap().unwrap();
        s.duration_s = duration_s;
        s
    }

    fn robot() -> D2m2 {
        D2m2::default_model().unwrap()
    }

    /// The messages the driver publishes for the world's current tick.
    fn sense(world: &mut World<'_>, sc: &Scenario) -> (JointState, TipWrench, HeartTruth) {
        let s = world.sense();
        let ns = tick_ns(sc, s.n);
        (
            JointState::new(ns, s.n as u64, s.q_rad.into(), s.qd_rad_s.into()),
            TipWrench::new(ns, s.n as u64, s.measured_n.into()),
            HeartTruth::new(
                ns,
                s.heart.position_m.into(),
                s.heart.velocity_m_s.into(),
                s.heart.acceleration_m_s2.into(),
            ),
        )
    }

    fn truth_run_matches_simulate(name: &str, duration_s: f64) {
        let sc = scenario(name, duration_s);
        let robot = robot();
        let source = HeartSource::load(&sc.heart.source, sc.seed).unwrap();
        let sim = Simulation::new(&sc, &robot).unwrap();
        let want = sim.run(source.truth(), &RunOptions { trace_every: 0 });
        let mut world = sim.world(source.truth());
        let mut cl =
            ControlLoop::new(&sc, &robot, HeartFeed::Truth, DesiredForce::Scenario, 0.25).unwrap();
        for _ in 0..world.steps() {
            let (js, cf, truth) = sense(&mut world, &sc);
            let out = cl.step(&TickInputs {
                js: &js,
                cf: &cf,
                truth: Some(&truth),
                estimate: None,
                console: None,
            });
            assert_eq!(out.command.answers_step, js.step);
            world.apply(&Vector5::from(out.command.tau_nm)).unwrap();
        }
        assert_eq!(cl.ticks() as usize, want.steps);
        assert_eq!(world.metrics(), want.axes, "{name}");
        assert_eq!(
            cl.guard_tripped_at_step().is_some(),
            want.guard_tripped_at_s.is_some()
        );
    }

    #[test]
    fn truth_and_scenario_reproduce_simulate_exactly() {
        truth_run_matches_simulate("paper-fig6", 2.0);
        // Into the heart motion (it starts at 3 s), with the noisy sensor.
        truth_run_matches_simulate("paper-fig7", 4.0);
    }

    #[test]
    fn estimate_in_lockstep_reproduces_simulate_heart_estimated() {
        let sc = scenario("paper-fig7", 8.0);
        let robot = robot();
        let source = HeartSource::load(&sc.heart.source, sc.seed).unwrap();
        let estimator = crate::TrackingArgs {
            estimator: "fourier-ekf".into(),
            rate_hz: 25.0,
            latency_ms: 50.0,
            noise_mm: None,
            dropout: 0.0,
            blend_s: 0.25,
        };
        let tracker_cfg: TrackerConfig = estimator.tracker(&source, sc.seed);
        let est = estimator.estimator().unwrap();
        let sim = Simulation::new(&sc, &robot).unwrap();
        let want = sim
            .run_with(
                source.truth(),
                Some(&EstimatedHeart {
                    tracked: source.tracked().unwrap(),
                    tracker: tracker_cfg,
                    estimator: &est,
                    blend_s: 0.25,
                }),
                &RunOptions { trace_every: 0 },
            )
            .unwrap();
        // What the tracker and estimator processes do, in lockstep.
        let mut tracker =
            tracking_emulation(&sc, source.truth(), source.tracked().unwrap(), tracker_cfg)
                .unwrap();
        let mut est_state = est.initial_state();
        let mut world = sim.world(source.truth());
        let mut cl = ControlLoop::new(
            &sc,
            &robot,
            HeartFeed::Estimate,
            DesiredForce::Scenario,
            0.25,
        )
        .unwrap();
        for n in 0..world.steps() {
            let (js, cf, _) = sense(&mut world, &sc);
            let t = tick_time_s(&sc, n);
            while let Some(s) = tracker.poll(t) {
                est.update(&mut est_state, &s);
            }
            let e = est.estimate(&est_state, t);
            let mut msg = HeartEstimate::new(
                js.stamp.capture_ns,
                e.motion.position_m.into(),
                e.motion.velocity_m_s.into(),
                e.motion.acceleration_m_s2.into(),
                0.0,
                0,
                e.converged,
                e.tracking_stale,
            );
            msg.stamp.seq = n as u64 + 1;
            let out = cl.step(&TickInputs {
                js: &js,
                cf: &cf,
                truth: None,
                estimate: Some(&msg),
                console: None,
            });
            assert_eq!(out.command.heart_seq, n as u64 + 1);
            world.apply(&Vector5::from(out.command.tau_nm)).unwrap();
        }
        assert!(want.estimate_usable_at_s.is_some());
        assert_eq!(
            cl.estimate_usable_at_step()
                .map(|n| tick_time_s(&sc, n as usize)),
            want.estimate_usable_at_s
        );
        assert_eq!(world.metrics(), want.axes);
    }

    /// The machine's request on the wire (what the console process sends).
    fn to_wire(m: beatforce_control::ModeRequest) -> ModeRequest {
        use beatforce_control::ModeRequest as M;
        match m {
            M::NoChange => ModeRequest::NoChange,
            M::Idle => ModeRequest::Idle,
            M::Position => ModeRequest::Position,
            M::Force => ModeRequest::Force,
            M::Reset => ModeRequest::Reset,
        }
    }

    #[test]
    fn machine_mode_inverts_wire_mode() {
        for m in [
            Mode::Free,
            Mode::Approach,
            Mode::Contact,
            Mode::Retract,
            Mode::Hold,
            Mode::Fault,
        ] {
            assert_eq!(machine_mode(wire_mode(m)), m);
        }
    }

    #[test]
    fn wire_mode_requests_round_trip() {
        for m in ModeRequest::ALL {
            assert_eq!(to_wire(mode_request(*m)), *m);
        }
    }

    /// The console scenario through `ControlLoop` (the console commands as
    /// the console process publishes them from the scenario's script, or
    /// the script read in process) equals `Simulation::run`, bit for bit.
    fn console_run_matches_simulate(desired: DesiredForce, duration_s: f64) {
        let mut sc = scenario("console-contact", duration_s);
        // The shipped recording, from the workspace root.
        sc.heart.source = format!("{}/../../{}", env!("CARGO_MANIFEST_DIR"), sc.heart.source);
        let robot = robot();
        let source = HeartSource::load(&sc.heart.source, sc.seed).unwrap();
        let sim = Simulation::new(&sc, &robot).unwrap();
        let want = sim.run(source.truth(), &RunOptions { trace_every: 0 });
        let mut script = beatforce_sim::console_timeline(&sc, &robot)
            .unwrap()
            .unwrap();
        let mut world = sim.world(source.truth());
        let mut cl = ControlLoop::new(&sc, &robot, HeartFeed::Truth, desired, 0.25).unwrap();
        assert!(cl.is_hybrid());
        let mut modes = Vec::new();
        for n in 0..world.steps() {
            let (js, cf, truth) = sense(&mut world, &sc);
            let f = script.command(tick_time_s(&sc, n));
            let mut cmd = ConsoleCommand::new(
                js.stamp.capture_ns,
                f.tip_setpoint_m,
                f.desired_force_n,
                to_wire(f.mode),
                f.deadman,
                f.clutch,
            );
            cmd.stamp.seq = n as u64 + 1;
            let out = cl.step(&TickInputs {
                js: &js,
                cf: &cf,
                truth: Some(&truth),
                estimate: None,
                console: (desired == DesiredForce::Console).then_some(&cmd),
            });
            let mode = out.state.mode().unwrap();
            if modes.last() != Some(&mode) {
                modes.push(mode);
            }
            assert_eq!(out.state.fault_bits, 0, "tick {n}");
            world.apply(&Vector5::from(out.command.tau_nm)).unwrap();
        }
        assert_eq!(cl.ticks() as usize, want.steps);
        assert_eq!(world.metrics(), want.axes);
        assert_eq!(cl.guard_tripped_at_step(), None);
        // The machine's path, reported on the wire, is the simulator's.
        let sim_modes: Vec<_> = want
            .contact
            .unwrap()
            .transitions
            .iter()
            .map(|(_, m)| wire_mode(*m))
            .collect();
        assert_eq!(modes, sim_modes);
    }

    #[test]
    fn the_console_scenario_reproduces_simulate_exactly() {
        // Through approach, contact, the tangential move, 4 N and retract.
        console_run_matches_simulate(DesiredForce::Console, 24.0);
        console_run_matches_simulate(DesiredForce::Scenario, 6.0);
    }

    #[test]
    fn the_console_path_holds_without_a_console() {
        let sc = scenario("console-contact", 1.0);
        let robot = robot();
        let mut cl =
            ControlLoop::new(&sc, &robot, HeartFeed::None, DesiredForce::Console, 0.25).unwrap();
        let q = robot.home_rad();
        let js = JointState::new(0, 0, q.into(), [0.0; 5]);
        let cf = TipWrench::new(0, 0, [0.0; 3]);
        let out = cl.step(&TickInputs {
            js: &js,
            cf: &cf,
            truth: None,
            estimate: None,
            console: None,
        });
        assert_eq!(out.state.mode(), Some(ControllerMode::Hold));
        assert_eq!(out.state.fault_bits, fault::CONSOLE | fault::DEADMAN);
        assert_eq!(out.command.console_seq, 0);
        assert_eq!(cl.machine_mode(), Some(Mode::Hold));
    }

    #[test]
    fn extrapolation_by_zero_is_the_identity() {
        let x = [0.001, -0.002, f64::MIN_POSITIVE];
        let xd = [-0.0, 0.05, 1e300];
        let xdd = [3.0, -4.0, 1e-300];
        let est = HeartEstimate::new(7_000, x, xd, xdd, 0.0, 0, true, false);
        let h = estimate_at(&est, 7_000);
        assert_eq!(
            (
                <[f64; 3]>::from(h.displacement_m),
                <[f64; 3]>::from(h.velocity_m_s),
                <[f64; 3]>::from(h.acceleration_m_s2)
            ),
            (x, xd, xdd)
        );
        // Bit for bit, the sign of zero included.
        assert!(h.velocity_m_s[0].is_sign_negative());
        // An older estimate is carried forward at constant acceleration.
        let est = HeartEstimate::new(0, [1.0; 3], [2.0; 3], [4.0; 3], 0.0, 0, true, false);
        let h = estimate_at(&est, 500_000_000);
        assert!((h.displacement_m.x - (1.0 + 1.0 + 0.5)).abs() < 1e-12);
        assert!((h.velocity_m_s.y - 4.0).abs() < 1e-12);
        assert_eq!(h.acceleration_m_s2.z, 4.0);
        // A newer one (a real-time race) is used as is.
        assert_eq!(estimate_at(&est, 0).displacement_m.x, 1.0);
    }

    fn console(ns: u64, seq: u64, force: [f64; 3], deadman: bool) -> ConsoleCommand {
        let mut c = ConsoleCommand::new(ns, [0.0; 3], force, ModeRequest::Force, deadman, false);
        c.stamp = Stamp {
            capture_ns: ns,
            seq,
        };
        c
    }

    #[test]
    fn provenance_age_and_fault_bits() {
        let sc = scenario("paper-fig6", 1.0);
        let robot = robot();
        let mut cl = ControlLoop::new(
            &sc,
            &robot,
            HeartFeed::Estimate,
            DesiredForce::Console,
            0.25,
        )
        .unwrap();
        let q = robot.home_rad();
        let ns = 1_000_000_000u64;
        let js = JointState::new(ns, 3, q.into(), [0.0; 5]);
        let cf = TipWrench::new(ns, 3, [0.0; 3]);
        let mut est = HeartEstimate::new(ns, [0.0; 3], [0.0; 3], [0.0; 3], 0.0, 0, true, false);
        est.stamp.seq = 41;
        let cmd = console(ns, 17, [1.0, 2.0, 3.0], true);
        let inputs = TickInputs {
            js: &js,
            cf: &cf,
            truth: None,
            estimate: Some(&est),
            console: Some(&cmd),
        };
        let out = cl.step(&inputs);
        assert_eq!(out.command.heart_seq, 41);
        assert_eq!(out.command.console_seq, 17);
        assert_eq!(out.command.answers_step, 3);
        assert_eq!(out.command.stamp.capture_ns, ns);
        assert_eq!(out.state.stamp.capture_ns, ns);
        assert_eq!(out.state.desired_force_n, [1.0, 2.0, 3.0]);
        assert_eq!(out.state.fault_bits, 0);
        assert_eq!(out.state.mode(), Some(ControllerMode::Force));

        // Nothing: no provenance, zero desired force, both faults.
        let out = cl.step(&TickInputs {
            estimate: None,
            console: None,
            ..inputs
        });
        assert_eq!((out.command.heart_seq, out.command.console_seq), (0, 0));
        assert_eq!(out.state.desired_force_n, [0.0; 3]);
        assert_eq!(out.state.fault_bits, fault::HEART_ESTIMATE | fault::CONSOLE);

        // Too old: 5 ms for the estimate, 50 ms for the console.
        let old_est = HeartEstimate {
            stamp: Stamp {
                capture_ns: ns - 5_000_001,
                seq: 40,
            },
            ..est
        };
        let aged_cmd = console(ns - 49_000_000, 16, [1.0; 3], true);
        let out = cl.step(&TickInputs {
            estimate: Some(&old_est),
            console: Some(&aged_cmd),
            ..inputs
        });
        assert_eq!((out.command.heart_seq, out.command.console_seq), (0, 16));
        assert_eq!(out.state.fault_bits, fault::HEART_ESTIMATE);
        let stale_cmd = console(ns - 50_000_001, 15, [1.0; 3], true);
        let out = cl.step(&TickInputs {
            console: Some(&stale_cmd),
            ..inputs
        });
        assert_eq!(out.command.console_seq, 0);
        assert_eq!(out.state.fault_bits, fault::CONSOLE);

        // Deadman released: zero desired force.
        let released = console(ns, 18, [1.0; 3], false);
        let out = cl.step(&TickInputs {
            console: Some(&released),
            ..inputs
        });
        assert_eq!(out.command.console_seq, 18);
        assert_eq!(out.state.desired_force_n, [0.0; 3]);
        assert_eq!(out.state.fault_bits, fault::DEADMAN);
    }

    #[test]
    fn the_guard_and_a_bad_blend_are_reported() {
        let sc = scenario("paper-fig6", 1.0);
        let robot = robot();
        assert!(
            ControlLoop::new(&sc, &robot, HeartFeed::None, DesiredForce::Scenario, 0.0).is_err()
        );
        let mut cl =
            ControlLoop::new(&sc, &robot, HeartFeed::None, DesiredForce::Scenario, 0.25).unwrap();
        let q = robot.home_rad();
        let mut last = None;
        for n in 0..200u64 {
            let js = JointState::new(n * 700_000, n, q.into(), [0.0; 5]);
            // 30 N on every axis, pushing the tool out: well above the 10 N limit.
            let cf = TipWrench::new(n * 700_000, n, [-30.0, -30.0, 30.0]);
            last = Some(cl.step(&TickInputs {
                js: &js,
                cf: &cf,
                truth: None,
                estimate: None,
                console: None,
            }));
        }
        let out = last.unwrap();
        assert!(cl.guard_tripped_at_step().is_some());
        assert_ne!(out.state.fault_bits & fault::FORCE_GUARD, 0);
        assert!(matches!(
            out.state.mode(),
            Some(ControllerMode::GuardRetract | ControllerMode::GuardHold)
        ));
    }
}
