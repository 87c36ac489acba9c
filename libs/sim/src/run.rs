//! The closed-loop run: controller at its period with zero-order hold, the
//! plant at its substeps, the force sensor, and the metrics.
//!
//! Tick `n` (t_n = n·h): the sensor reads the true contact force at the
//! plant state of `t_n` (plus noise, bias, quantisation); the controller
//! computes `τ[n]` from it, the joint state at `t_n` and the heart motion at
//! `t_n`; the plant advances to `t_{n+1}` under `τ[n]` held. There is no
//! computation delay (the lockstep multi-process session reproduces exactly
//! this order).

use crate::console::{ConsoleFrame, ConsoleInput, Timeline};
use crate::contact_meter::{ContactMeter, ContactMetrics};
use crate::heart_profile::HeartProfile;
use crate::plant::{Contact, Plant, PlantState};
use crate::scenario::{Scenario, axis_index};
use beatforce_control::FeedForwardGate;
use beatforce_control::{AxisLaw, ControlError};
use beatforce_control::{
    ControllerConfig, ControllerInput, ControllerState, ForceController, ForceGains, GuardSettings,
    HeartInput, LawSettings,
};
use beatforce_control::{HybridConfig, HybridController, HybridInput, ModeConfig, PositionGains};
use beatforce_d2m2::{D2m2, D2m2Error, PostureGains, Vector3};
use beatforce_estimate::{AnyEstimator, HeartEstimator};
use beatforce_heart::{HeartMotion, HeartSample, Tracker, TrackerConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Why a run could not be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A controller setting out of range.
    #[error("controller: {0}")]
    Control(#[from] ControlError),
    /// A tissue parameter out of range.
    #[error("tissue: {0}")]
    Tissue(#[from] beatforce_tissue::ParamError),
    /// The robot model could not be built.
    #[error("robot: {0}")]
    Robot(#[from] D2m2Error),
    /// The tracking emulation's settings are out of range.
    #[error("tracking: {0}")]
    Tracking(#[from] beatforce_heart::ParamError),
    /// The scenario's console script is missing or invalid.
    #[error("console: {0}")]
    Console(String),
}

/// The heart motion the controller gets from an estimator instead of the
/// truth: the tracked motion (the truth, plus a recording's own tracking
/// noise), the da Vinci tracking emulation, the estimator, and the blend of
/// its feed-forward in and out (see `beatforce_control::gate`).
pub struct EstimatedHeart<'a> {
    /// What the endoscope sees (same time axis as the truth source).
    pub tracked: &'a dyn HeartMotion,
    /// Frame rate, latency, noise, drops of the tracker.
    pub tracker: TrackerConfig,
    /// The online estimator.
    pub estimator: &'a AnyEstimator,
    /// Time over which the feed-forward fades in once the estimate is usable, s.
    pub blend_s: f64,
}

/// The force metrics of one axis, N.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AxisMetrics {
    /// RMS of true contact force − F_d over phase 2.
    pub phase2_rms_n: f64,
    /// Largest |true − F_d| over phase 2.
    pub phase2_max_abs_n: f64,
    /// RMS over phase 3, leaving out `settle_s` after each command edge.
    pub phase3_rms_n: f64,
    /// Largest true contact force of the run.
    pub peak_force_n: f64,
}

/// One decimated sample of the run, for figures.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TracePoint {
    /// Time, s.
    pub t_s: f64,
    /// True contact force per axis, N.
    pub force_n: [f64; 3],
    /// Measured force per axis, N.
    pub measured_n: [f64; 3],
    /// Desired force per axis, N.
    pub desired_n: [f64; 3],
    /// Heart displacement per axis, m.
    pub heart_m: [f64; 3],
}

/// What a run produced.
#[derive(Clone, Debug, PartialEq)]
pub struct RunResult {
    /// The law that ran.
    pub law: &'static str,
    /// Per-axis metrics (x, y, z).
    pub axes: [AxisMetrics; 3],
    /// Control ticks run.
    pub steps: usize,
    /// When the force guard tripped, if it did, s.
    pub guard_tripped_at_s: Option<f64>,
    /// Ticks on which the controller's model failed (singularity).
    pub model_faults: usize,
    /// Ticks on which a joint torque command exceeded its limit (clamped).
    pub torque_saturated_steps: usize,
    /// With an estimated heart: when its feed-forward first became usable, s.
    pub estimate_usable_at_s: Option<f64>,
    /// When and why the run stopped early (the plant diverged), if it did.
    pub stopped: Option<(f64, String)>,
    /// A console-driven run's metrics (only when the scenario has a
    /// `[console]` script).
    pub contact: Option<ContactMetrics>,
    /// Decimated trace.
    pub trace: Vec<TracePoint>,
}

impl RunResult {
    /// The largest true contact force on any axis, N.
    pub fn peak_force_n(&self) -> f64 {
        self.axes.iter().map(|a| a.peak_force_n).fold(0.0, f64::max)
    }
}

/// Options of a run that are not part of the scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunOptions {
    /// Keep every n-th tick in the trace (0: no trace).
    pub trace_every: usize,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self { trace_every: 10 }
    }
}

/// The controller a scenario prescribes, on the model of the true robot
/// `robot` the scenario believes (its inertia scaled by
/// `robot.model_mass_scale`). The simulator and the force-controller process
/// both build theirs with this function.
pub fn build_controller(scenario: &Scenario, robot: &D2m2) -> Result<ForceController, SimError> {
    let h = scenario.control_period_s;
    let k = &scenario.controller;
    let mut settings = LawSettings::new(scenario.model_params());
    settings.gains = ForceGains::new(k.a1, k.a2)?;
    settings.observer_bandwidth_rad_s = k.observer_bandwidth_rad_s;
    settings.disturbance_bandwidth_rad_s = k.disturbance_bandwidth_rad_s;
    let law = AxisLaw::new(scenario.law(), settings, h)?;
    let config = ControllerConfig {
        laws: [law; 3],
        into_tissue: scenario.robot.into_tissue,
        guard: GuardSettings {
            force_limit_n: k.force_limit_n,
            ..GuardSettings::default()
        },
        posture: PostureGains::default(),
        compensate_friction: scenario.robot.compensate_friction,
    };
    let model = robot.with_inertia_scaled(scenario.robot.model_mass_scale)?;
    Ok(ForceController::new(model, config)?)
}

/// The blended position / contact-force controller of a console scenario
/// (the force controller's settings of [`build_controller`], the mode
/// machine's defaults on the scenario's normal axis and force limit).
pub fn build_hybrid_controller(
    scenario: &Scenario,
    robot: &D2m2,
) -> Result<HybridController, SimError> {
    let force = build_controller(scenario, robot)?;
    let n = axis_index(&scenario.tissue.unilateral_axis).unwrap_or(2);
    let modes = ModeConfig {
        normal_axis: n,
        into_tissue: scenario.robot.into_tissue[n],
        force_limit_n: scenario.controller.force_limit_n,
        max_desired_force_n: scenario.controller.force_limit_n,
        ..ModeConfig::default()
    };
    let config = HybridConfig {
        force: force.config().clone(),
        modes,
        position: PositionGains::default(),
    };
    Ok(HybridController::new(force.robot().clone(), config)?)
}

/// The console script of a console scenario (its `[console] script`, or the
/// scenario's inline `console_script`), with offsets relative to the
/// contact origin of `robot` ([`contact_origin_m`]); `None` without a
/// `[console]` table. The simulator and the force-controller process (when
/// it reads the scenario's script itself) both load theirs with this
/// function.
pub fn console_timeline(scenario: &Scenario, robot: &D2m2) -> Result<Option<Timeline>, SimError> {
    let Some(c) = &scenario.console else {
        return Ok(None);
    };
    let text = match &scenario.console_script {
        Some(t) => t.clone(),
        None => Timeline::load_text(&c.script).map_err(|e| SimError::Console(e.0))?,
    };
    let timeline = Timeline::from_toml(&text, &c.script, contact_origin_m(robot).into())
        .map_err(|e| SimError::Console(e.0))?;
    Ok(Some(timeline))
}

/// The hybrid controller's inputs of one tick from the console frame
/// `frame`: the measured joint state, the measured tip force (base frame),
/// the heart motion as the controller knows it, and the surgeon's mode
/// request, deadman, clutch, tip setpoint and desired force along the
/// surface normal (`frame.desired_force_n[normal_axis]`). Every input fresh
/// (`console_stale`, `input_stale` false: the caller sets them). The one
/// "console frame → controller inputs" glue: the simulator's console-driven
/// run and the force-controller process (`beatforce_app::ControlLoop`) both
/// call it. Allocation-free.
pub fn console_hybrid_input(
    hybrid: &HybridController,
    frame: &ConsoleFrame,
    q_rad: beatforce_d2m2::Vector5,
    qd_rad_s: beatforce_d2m2::Vector5,
    tip_force_n: Vector3<f64>,
    heart: HeartInput,
) -> HybridInput {
    let n = hybrid.machine().config().normal_axis;
    HybridInput {
        q_rad,
        qd_rad_s,
        tip_force_n,
        heart,
        request: frame.mode,
        deadman: frame.deadman,
        clutch: frame.clutch,
        tip_setpoint_m: Vector3::from(frame.tip_setpoint_m),
        desired_force_n: frame.desired_force_n[n],
        console_stale: false,
        input_stale: false,
        heart_lost: false,
    }
}

/// The tip position at first contact: the tip at the robot's home posture,
/// where every run starts (the controller's `contact_origin_m`).
pub fn contact_origin_m(robot: &D2m2) -> Vector3<f64> {
    robot.tip_position(&robot.home_rad())
}

/// The emulated da Vinci tracking of a run: `tracked` (what the endoscope
/// sees) started and faded in like the truth `truth`, from the truth's
/// origin, observed by a tracker with `config`. The simulator and the
/// `davinci-tracker` process both build theirs with this function.
pub fn tracking_emulation<'a>(
    scenario: &Scenario,
    truth: Option<&dyn HeartMotion>,
    tracked: &'a dyn HeartMotion,
    config: TrackerConfig,
) -> Result<Tracker<HeartProfile<'a>>, SimError> {
    let origin = truth.map(|h| h.sample(0.0).position_m).unwrap_or_default();
    let profile = HeartProfile::with_origin(
        tracked,
        scenario.heart.start_s,
        scenario.heart.onset_s,
        origin,
    );
    Ok(Tracker::new(profile, config)?)
}

/// What the controller may take from an estimate: whether it is usable
/// (converged, tracking not stale) and the motion as a controller input.
/// The simulator and the force-controller process share it.
pub fn estimate_input(est: &beatforce_estimate::Estimate) -> (bool, HeartInput) {
    (
        est.converged && !est.tracking_stale,
        HeartInput {
            displacement_m: est.motion.position_m,
            velocity_m_s: est.motion.velocity_m_s,
            acceleration_m_s2: est.motion.acceleration_m_s2,
        },
    )
}

/// The time of tick `n`, s: the one definition of simulated time
/// (`t_n = n·h`) the simulator, the driver and the controller share.
pub fn tick_time_s(scenario: &Scenario, n: usize) -> f64 {
    n as f64 * scenario.control_period_s
}

/// The simulated instant of tick `n` as a message capture time, ns
/// (`n·round(h·1e9)`): lockstep processes stamp and validate with it.
pub fn tick_ns(scenario: &Scenario, n: usize) -> u64 {
    (scenario.control_period_s * 1e9).round() as u64 * n as u64
}

/// Everything a run needs, built once from a scenario: the plant, the
/// controller and the sensor.
pub struct Simulation {
    scenario: Scenario,
    plant: Plant,
    controller: ForceController,
    /// The controller of a run on an estimated heart motion
    /// ([`Scenario::for_estimated_heart`]).
    controller_estimated: ForceController,
    console: Option<(HybridController, Timeline)>,
    q0: beatforce_d2m2::Vector5,
    contact_origin_m: Vector3<f64>,
}

/// What the world shows at tick `n` (time `t_n`), before the torque of that
/// tick is applied.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensed {
    /// The tick.
    pub n: usize,
    /// Its time, s.
    pub t_s: f64,
    /// The true heart motion at `t_n` (the scenario's profile).
    pub heart: HeartSample,
    /// The true contact at `t_n`.
    pub contact: Contact,
    /// What the force sensor reads (noise, bias, quantisation), N, base frame.
    pub measured_n: Vector3<f64>,
    /// The desired force per axis, N.
    pub desired_n: [f64; 3],
    /// The joint state at `t_n`.
    pub q_rad: beatforce_d2m2::Vector5,
    /// Its rate.
    pub qd_rad_s: beatforce_d2m2::Vector5,
}

/// The simulated world of one run, tick by tick: the plant, the heart's
/// ground truth, the force sensor and the metrics of the true contact
/// force. Each tick call [`World::sense`] once, then [`World::apply`] once
/// with the torque answering it. Allocates only when created.
pub struct World<'a> {
    sim: &'a Simulation,
    profile: HeartProfile<'a>,
    rng: ChaCha8Rng,
    state: PlantState,
    edges: Vec<f64>,
    acc: [Accumulator; 3],
    n: usize,
    steps: usize,
}

impl<'a> World<'a> {
    /// Ticks the scenario asks for (`duration_s / control_period_s`, rounded).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The next tick to sense (ticks sensed and applied so far).
    pub fn tick(&self) -> usize {
        self.n
    }

    /// The heart profile the plant moves with.
    pub fn heart(&self) -> &HeartProfile<'a> {
        &self.profile
    }

    /// The plant (its robot model: what a driver's safe hold compensates).
    pub fn plant(&self) -> &Plant {
        &self.sim.plant
    }

    /// The plant's state now.
    pub fn plant_state(&self) -> &PlantState {
        &self.state
    }

    /// Tick `n = self.tick()`: the heart truth at `t_n`, the true contact,
    /// the sensor reading (one draw of the sensor noise), and the true
    /// contact force's metrics for that tick.
    pub fn sense(&mut self) -> Sensed {
        let sc = &self.sim.scenario;
        let n = self.n;
        let t = tick_time_s(sc, n);
        let heart_now = self.profile.sample(t);
        let contact = self.sim.plant.contact(
            &self.state.q_rad,
            &self.state.qd_rad_s,
            &heart_now,
            &self.state.tissue,
        );
        let measured = self.sim.sense(&contact.tip_force_n, &mut self.rng);
        let desired = sc.force_desired_n(t);
        let m = &sc.metrics;
        let settling = self.edges.iter().any(|e| t >= *e && t < e + m.settle_s);
        for (i, acc) in self.acc.iter_mut().enumerate() {
            let e = contact.force_n[i] - desired[i];
            acc.peak = acc.peak.max(contact.force_n[i]);
            if t >= m.phase2_s[0] && t < m.phase2_s[1] {
                acc.p2.add(e);
            }
            if t >= m.phase3_s[0] && t < m.phase3_s[1] && !settling {
                acc.p3.add(e);
            }
        }
        Sensed {
            n,
            t_s: t,
            heart: heart_now,
            contact,
            measured_n: measured,
            desired_n: desired,
            q_rad: self.state.q_rad,
            qd_rad_s: self.state.qd_rad_s,
        }
    }

    /// Applies `tau_nm` (clamped to the robot's limits) over
    /// `[t_n, t_{n+1})` and moves on to tick `n + 1`. An error: the plant
    /// diverged (the tick still counts).
    pub fn apply(&mut self, tau_nm: &beatforce_d2m2::Vector5) -> Result<(), D2m2Error> {
        self.n += 1;
        self.sim
            .plant
            .advance(&mut self.state, tau_nm, &self.profile)
    }

    /// Ends the tick sensed last with every joint braked (the robot
    /// disabled): see [`Plant::advance_braked`].
    pub fn apply_braked(&mut self) {
        self.n += 1;
        self.sim
            .plant
            .advance_braked(&mut self.state, &self.profile);
    }

    /// The per-axis metrics of the ticks sensed so far.
    pub fn metrics(&self) -> [AxisMetrics; 3] {
        self.acc.map(|a| AxisMetrics {
            phase2_rms_n: a.p2.rms(),
            phase2_max_abs_n: a.p2.max_abs,
            phase3_rms_n: a.p3.rms(),
            peak_force_n: a.peak,
        })
    }
}

impl Simulation {
    /// Builds the loop of `scenario` on the true robot `robot`.
    pub fn new(scenario: &Scenario, robot: &D2m2) -> Result<Self, SimError> {
        let h = scenario.control_period_s;
        let q0 = robot.home_rad();
        let contact_origin_m = contact_origin_m(robot);
        let mut unilateral = [false; 3];
        if let Some(i) = axis_index(&scenario.tissue.unilateral_axis) {
            unilateral[i] = true;
        }
        let mut surface_m = contact_origin_m;
        let mut console = None;
        let mut free = [false; 3];
        if let Some(c) = &scenario.console {
            let n = axis_index(&scenario.tissue.unilateral_axis).unwrap_or(2);
            surface_m[n] += scenario.robot.into_tissue[n] * c.surface_gap_m;
            let timeline = console_timeline(scenario, robot)?
                .unwrap_or_else(|| unreachable!("the scenario has a [console]"));
            console = Some((build_hybrid_controller(scenario, robot)?, timeline));
        }
        if scenario.tissue.tangential == "free" {
            free = unilateral.map(|u| !u);
        }
        let plant = Plant::new(
            robot.clone(),
            [scenario.tissue_params(); 3],
            scenario.robot.into_tissue,
            unilateral,
            surface_m,
            h,
            scenario.plant_substeps,
        )?
        .with_free_axes(free);
        let controller = build_controller(scenario, robot)?;
        let controller_estimated = build_controller(&scenario.for_estimated_heart(), robot)?;
        Ok(Self {
            scenario: scenario.clone(),
            plant,
            controller,
            controller_estimated,
            console,
            q0,
            contact_origin_m,
        })
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The meter of a console scenario's task metrics (`None` without a
    /// `[console]` table): its control period, surface normal, the mode
    /// machine's entry blend and the scenario's `settle_s`.
    pub fn contact_meter(&self) -> Option<ContactMeter> {
        let (hybrid, _) = self.console.as_ref()?;
        let settle_s = self.scenario.console.as_ref().map_or(0.0, |c| c.settle_s);
        let modes = hybrid.machine().config();
        Some(ContactMeter::new(
            self.scenario.control_period_s,
            modes.normal_axis,
            modes.blend_s,
            settle_s,
        ))
    }

    /// The world of a run with the heart motion `heart` (the source, started
    /// and faded in as the scenario says; `None`: a still heart), at tick 0.
    pub fn world<'a>(&'a self, heart: Option<&'a dyn HeartMotion>) -> World<'a> {
        let sc = &self.scenario;
        let profile = match heart {
            Some(source) => HeartProfile::new(source, sc.heart.start_s, sc.heart.onset_s),
            None => HeartProfile::still(),
        };
        World {
            sim: self,
            profile,
            rng: ChaCha8Rng::seed_from_u64(sc.seed),
            state: self.plant.initial_state(self.q0),
            edges: sc.command_edges_s(),
            acc: [Accumulator::default(); 3],
            n: 0,
            steps: (sc.duration_s / sc.control_period_s).round() as usize,
        }
    }

    /// Runs the scenario with the heart motion `heart` (the source, started
    /// and faded in as the scenario says; `None`: a still heart). The
    /// controller receives the true heart motion.
    pub fn run(&self, heart: Option<&dyn HeartMotion>, opts: &RunOptions) -> RunResult {
        // Without estimation there is no tracker to configure: cannot fail.
        self.run_with(heart, None, opts)
            .unwrap_or_else(|e| unreachable!("{e}"))
    }

    /// Runs the scenario; with `estimated`, the controller's heart motion
    /// comes from the estimator on the emulated tracking of
    /// `estimated.tracked` (started and faded in like the truth, from the
    /// truth's origin), gated by its confidence, and the controller is the
    /// one of [`Scenario::for_estimated_heart`].
    pub fn run_with(
        &self,
        heart: Option<&dyn HeartMotion>,
        estimated: Option<&EstimatedHeart>,
        opts: &RunOptions,
    ) -> Result<RunResult, SimError> {
        let sc = &self.scenario;
        let mut tracker = match estimated {
            Some(e) => Some(tracking_emulation(sc, heart, e.tracked, e.tracker)?),
            None => None,
        };
        let mut est_state = estimated.map(|e| e.estimator.initial_state());
        let mut gate = FeedForwardGate::default();
        let h = sc.control_period_s;
        let mut world = self.world(heart);
        let steps = world.steps();
        let controller = match estimated {
            Some(_) => &self.controller_estimated,
            None => &self.controller,
        };
        let mut ctrl_state: ControllerState = controller.initial_state();
        let mut meter = self.contact_meter();
        let mut console = self
            .console
            .as_ref()
            .map(|(hybrid, timeline)| (hybrid, timeline.clone(), hybrid.initial_state()));
        let mut result = RunResult {
            law: sc.law().name(),
            axes: [AxisMetrics::default(); 3],
            steps: 0,
            guard_tripped_at_s: None,
            model_faults: 0,
            torque_saturated_steps: 0,
            estimate_usable_at_s: None,
            stopped: None,
            contact: None,
            trace: Vec::with_capacity(steps.checked_div(opts.trace_every).map_or(0, |n| n + 1)),
        };
        for n in 0..steps {
            let sensed = world.sense();
            let t = sensed.t_s;
            let heart_now = sensed.heart;
            let measured = sensed.measured_n;
            let desired = sensed.desired_n;
            let truth_input = HeartInput {
                displacement_m: heart_now.position_m,
                velocity_m_s: heart_now.velocity_m_s,
                acceleration_m_s2: heart_now.acceleration_m_s2,
            };
            let mut heart_lost = false;
            let heart_input = match (estimated, tracker.as_mut(), est_state.as_mut()) {
                (Some(e), Some(tracker), Some(state)) => {
                    while let Some(sample) = tracker.poll(t) {
                        e.estimator.update(state, &sample);
                    }
                    let est = e.estimator.estimate(state, t);
                    let (usable, raw) = estimate_input(&est);
                    if usable && result.estimate_usable_at_s.is_none() {
                        result.estimate_usable_at_s = Some(t);
                    }
                    heart_lost = !usable;
                    gate.step(usable, &raw, h, e.blend_s)
                }
                _ => truth_input,
            };
            let (tau_nm, model_fault, guard_tripped, desired) = match console.as_mut() {
                Some((hybrid, timeline, state)) => {
                    let frame = timeline.command(t);
                    let n = hybrid.machine().config().normal_axis;
                    let mut input = console_hybrid_input(
                        hybrid,
                        &frame,
                        sensed.q_rad,
                        sensed.qd_rad_s,
                        measured,
                        heart_input,
                    );
                    input.heart_lost = heart_lost;
                    let out = hybrid.step(state, &input);
                    if let Some(acc) = meter.as_mut() {
                        let f = sensed.contact.force_n[n];
                        acc.observe_plant(f, &self.plant.robot().clamp_torque(&out.tau_nm));
                        acc.observe_mode(
                            t,
                            out.modes.mode,
                            frame.desired_force_n[n],
                            f,
                            (sensed.contact.tip_m - sensed.heart.position_m).into(),
                            out.modes.setpoint_m,
                        );
                    }
                    (
                        out.tau_nm,
                        out.model_fault,
                        out.guard_tripped,
                        frame.desired_force_n,
                    )
                }
                None => {
                    let input = ControllerInput {
                        q_rad: sensed.q_rad,
                        qd_rad_s: sensed.qd_rad_s,
                        tip_force_n: measured,
                        heart: heart_input,
                        contact_origin_m: self.contact_origin_m,
                        force_desired_n: Vector3::from(desired),
                    };
                    let out = controller.step(&mut ctrl_state, &input);
                    (out.tau_nm, out.model_fault, out.guard_tripped, desired)
                }
            };
            if model_fault {
                result.model_faults += 1;
            }
            if self.plant.robot().clamp_torque(&tau_nm) != tau_nm {
                result.torque_saturated_steps += 1;
            }
            if guard_tripped && result.guard_tripped_at_s.is_none() {
                result.guard_tripped_at_s = Some(t);
            }
            if opts.trace_every > 0 && n % opts.trace_every == 0 {
                let s = sc.robot.into_tissue;
                result.trace.push(TracePoint {
                    t_s: t,
                    force_n: sensed.contact.force_n.into(),
                    measured_n: [0, 1, 2].map(|i| -s[i] * measured[i]),
                    desired_n: desired,
                    heart_m: heart_now.position_m.into(),
                });
            }
            result.steps = n + 1;
            if let Err(e) = world.apply(&tau_nm) {
                result.stopped = Some((t, e.to_string()));
                break;
            }
        }
        result.axes = world.metrics();
        result.contact = meter.map(ContactMeter::finish);
        Ok(result)
    }

    /// The force sensor: true force on the tip plus noise, bias, quantisation.
    fn sense(&self, tip_force_n: &Vector3<f64>, rng: &mut ChaCha8Rng) -> Vector3<f64> {
        let s = &self.scenario.sensor;
        let mut out = *tip_force_n;
        for i in 0..3 {
            let noise = match s.noise.as_str() {
                "uniform" => rng.random_range(-1.0..=1.0) * s.noise_n,
                "gaussian" => {
                    let z: f64 = StandardNormal.sample(rng);
                    z * s.noise_n
                }
                _ => 0.0,
            };
            out[i] += noise + s.bias_n[i];
            if s.resolution_n > 0.0 {
                out[i] = (out[i] / s.resolution_n).round() * s.resolution_n;
            }
        }
        out
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Moments {
    sum_sq: f64,
    count: usize,
    max_abs: f64,
}

impl Moments {
    fn add(&mut self, e: f64) {
        self.sum_sq += e * e;
        self.count += 1;
        self.max_abs = self.max_abs.max(e.abs());
    }

    fn rms(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            (self.sum_sq / self.count as f64).sqrt()
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Accumulator {
    p2: Moments,
    p3: Moments,
    peak: f64,
}
