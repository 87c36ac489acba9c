//! The reduced plant: the operational-space closed loop that exact feedback
//! linearisation leaves, for Monte-Carlo sweeps of thousands of runs.
//!
//! ## Why it is the same closed loop
//!
//! The D2M2's joint dynamics `M q̈ + C q̇ + g + τ_f = τ + Jᵀ f_tip` under the
//! controller's eq (6) torque `τ = Jᵀ(Λ̂ a + μ̂ + p̂ + s∘F_used) + N̂ᵀ τ₀ + τ̂_f`
//! project onto the tip as
//!
//! ```text
//! ẍ = a + Λ⁻¹ · s∘(F_used − F)        (J M⁻¹ Nᵀ = 0: the null space is dynamically consistent)
//! ```
//!
//! when the controller's robot model is the robot (`robot.model_mass_scale
//! = 1`, friction compensated). In the axis coordinates of the laws
//! (`x_r = s∘(p − p_c)`, `ẍ_r = s∘ẍ`, the law's `u = s∘a`):
//!
//! ```text
//! ẍ_r = u + K · (F_used − F),   K = S Λ⁻¹ S,  S = diag(into_tissue)
//! ```
//!
//! `Λ⁻¹ = J M⁻¹ Jᵀ` depends on the posture, and the tip travels several
//! centimetres in a run (8 N on a 100 N/m tissue is 8 cm): at 7 cm the x
//! entry of `Λ⁻¹` is 15 % below its value at home. The redundant joints
//! follow the null-space posture control, whose equilibrium is the posture
//! that minimises `½ (q − q_rest)ᵀ K_p (q − q_rest)` with the tip in place
//! (`N̂ᵀ K_p (q − q_rest) = 0`); [`TipInertiaMap`] tabulates `K` along that
//! quasi-static posture on a grid of tip displacements (measured on
//! `paper-fig7`: within 0.5 % of `Λ⁻¹` at the full plant's posture at rest,
//! 1.6 % during the pulses' transients), and the reduced plant interpolates
//! it at each tick.
//!
//! `F` is the true contact force (the same Kelvin-Boltzmann tissue per axis
//! as [`crate::plant`], unilateral along the normal, the free surface
//! recovering when the tool leaves it) and `F_used` the force the law asked
//! eq (6) to cancel (the noisy measurement for the paper's laws, the
//! observer's estimate for kb-dob), so the sensor noise still reaches the
//! tip through the tip's inverse inertia. The run has the simulator's heart
//! profile, sensor model and noise stream, metrics, and the same law and
//! guard code ([`beatforce_control::AxisLaw::step`],
//! [`beatforce_control::GuardState`]) built by [`crate::build_controller`].
//!
//! The nine states (per axis `x_r`, `ẋ_r` and the tissue's internal force
//! `z = F − (β/α)·x`, whose rate is `(−z + (γ − β/α)·x)/α`, eq 3) are
//! integrated together by RK4 under the held command, in as few steps per
//! control period as keep `h · rate ≤ 0.05` for the loop's fastest rate
//! (one step at 0.7 ms on paper-fig7's tissues: about 25 rad/s), on the
//! heart profile sampled where the full plant samples it.
//!
//! ## What it leaves out
//!
//! - `Λ⁻¹` is the quasi-static posture's (the null-space motion's own
//!   dynamics are left out), held over a control period, and clamped to
//!   the map's cube (±0.1 m around the contact point, the D2M2's surgical
//!   workspace) outside it.
//! - Within a control period the full plant holds the joint torque while
//!   `J`, `Λ`, `μ` and the friction change; the reduced plant holds `u`.
//! - The full plant freezes the tissue's internal force over each of its
//!   substeps and advances it exactly after; the reduced plant integrates
//!   it with the motion (both converge to the same continuous loop).
//! - Torque limits and joint limits are not modelled (`torque_saturated_steps`
//!   is 0), nor the operational-space singularity (`model_faults` is 0).
//! - It refuses scenarios where the linearisation is not exact
//!   (`model_mass_scale ≠ 1`, friction not compensated) and console-driven
//!   scenarios: use the full plant ([`run_full`]) for those.
//!
//! The tests compare it with the full plant on `paper-fig7` and its
//! robustness variants (metrics within a stated tolerance), and check that
//! its noise draws, metrics and controller wiring are the simulator's own.
//!
//! ## Heart-motion latency
//!
//! Both [`ReducedSimulation::run`] and [`run_full`] can feed the laws the
//! true heart motion delayed by a whole number of control ticks
//! ([`SweepRunOptions::heart_delay_ticks`]): the feed-forward of a
//! controller whose heart estimate lags the truth, without prediction (an
//! upper bound on what an estimator's latency does).

use crate::heart_profile::HeartProfile;
use crate::run::{
    AxisMetrics, RunResult, SimError, Simulation, TracePoint, build_controller, contact_origin_m,
    tick_time_s,
};
use crate::scenario::{Scenario, axis_index};
use beatforce_control::{
    AxisInput, AxisLaw, ControllerInput, ControllerState, GuardSettings, HeartInput,
};
use beatforce_d2m2::{D2m2, Vector3};
use beatforce_heart::{HeartMotion, HeartSample};
use beatforce_tissue::{Deformation, KelvinBoltzmann, TissueModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Why a reduced run cannot be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReducedError {
    /// The scenario's controller, tissue or robot cannot be built.
    #[error("{0}")]
    Sim(#[from] SimError),
    /// The scenario is outside what the reduced plant models.
    #[error("the reduced plant needs {0}: use the full plant")]
    NotReducible(&'static str),
    /// The table was built for another scenario's timing, command or
    /// metric windows.
    #[error(
        "the scenario table was built for another duration, period, command, heart onset or metric windows"
    )]
    TableScenario,
    /// The table has fewer RK4 steps per tick than the run needs, or other ticks.
    #[error(
        "the heart table was built for {table_steps} ticks of {table_steps_per_tick} RK4 steps, the run needs {steps} ticks of at least {steps_per_tick}"
    )]
    TableResolution {
        /// Ticks of the table.
        table_steps: usize,
        /// RK4 steps per tick of the table.
        table_steps_per_tick: usize,
        /// Ticks of the scenario.
        steps: usize,
        /// RK4 steps per tick the run needs.
        steps_per_tick: usize,
    },
}

/// Options of a sweep's run that are not part of the scenario.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SweepRunOptions {
    /// Keep every n-th tick in the trace (0: no trace).
    pub trace_every: usize,
    /// The laws' heart feed-forward at tick `n` is the true motion at tick
    /// `n − heart_delay_ticks` (zero before tick `heart_delay_ticks`).
    pub heart_delay_ticks: usize,
}

/// What every run of a sweep shares, tick by tick, evaluated once: the
/// scenario's heart profile at every tick (for the sensor and the laws) and
/// its position at every RK4 stage time of `steps_per_tick` steps per
/// control period (for the plant), the force command, and the metric
/// windows, each in the order a run reads them.
#[derive(Clone, Debug)]
pub struct ScenarioTable {
    /// The motion at `t_n` (`tick_time_s`), n = 0..=steps.
    ticks: Vec<HeartSample>,
    /// Position at `t_n + i·h/(2·steps_per_tick)`, index `2·steps_per_tick·n + i`.
    positions: Vec<[f64; 3]>,
    /// The desired force at `t_n`, n = 0..steps.
    desired: Vec<[f64; 3]>,
    /// Whether `t_n` counts in phase 2 and in phase 3.
    windows: Vec<(bool, bool)>,
    /// What the table was built from (runs of other scenarios are refused).
    key: TableKey,
    steps: usize,
    steps_per_tick: usize,
}

impl ScenarioTable {
    /// The profile of `heart` (started and faded in as `scenario` says;
    /// `None`: a still heart) over the scenario's ticks, for runs of
    /// `steps_per_tick` RK4 steps per control period (at least
    /// [`ReducedSimulation::steps_per_tick`]; 0 counts as 1).
    pub fn new(
        scenario: &Scenario,
        heart: Option<&dyn HeartMotion>,
        steps_per_tick: usize,
    ) -> Self {
        let profile = match heart {
            Some(source) => {
                HeartProfile::new(source, scenario.heart.start_s, scenario.heart.onset_s)
            }
            None => HeartProfile::still(),
        };
        let steps = scenario_steps(scenario);
        let steps_per_tick = steps_per_tick.max(1);
        let ticks: Vec<HeartSample> = (0..=steps)
            .map(|n| profile.sample(tick_time_s(scenario, n)))
            .collect();
        let per_tick = 2 * steps_per_tick;
        let positions = (0..=steps * per_tick)
            .map(|j| {
                let (n, i) = (j / per_tick, j % per_tick);
                if i == 0 {
                    // The tick's own sample: the same time, the same value.
                    return ticks[n].position_m.into();
                }
                let t = tick_time_s(scenario, n)
                    + i as f64 * scenario.control_period_s / per_tick as f64;
                profile.sample(t).position_m.into()
            })
            .collect();
        let meter = Windows::new(scenario);
        let times = (0..steps).map(|n| tick_time_s(scenario, n));
        let desired = times.clone().map(|t| scenario.force_desired_n(t)).collect();
        let windows = times.map(|t| meter.at(t)).collect();
        Self {
            ticks,
            positions,
            desired,
            windows,
            key: TableKey::of(scenario),
            steps,
            steps_per_tick,
        }
    }

    /// The heart position at stage time `j` (half-steps from t = 0).
    #[inline]
    fn position(&self, j: usize) -> &[f64; 3] {
        &self.positions[j]
    }

    /// The motion at tick `n`.
    #[inline]
    fn tick(&self, n: usize) -> &HeartSample {
        &self.ticks[n]
    }
}

/// The parts of a scenario a [`ScenarioTable`] depends on (the heart source
/// itself is the caller's: the one the table was built with).
#[derive(Clone, Debug, PartialEq)]
struct TableKey {
    duration_s: f64,
    control_period_s: f64,
    command: crate::scenario::Command,
    heart_start_s: f64,
    heart_onset_s: f64,
    metrics: crate::scenario::Metrics,
}

impl TableKey {
    fn of(s: &Scenario) -> Self {
        Self {
            duration_s: s.duration_s,
            control_period_s: s.control_period_s,
            command: s.command.clone(),
            heart_start_s: s.heart.start_s,
            heart_onset_s: s.heart.onset_s,
            metrics: s.metrics.clone(),
        }
    }
}

fn scenario_steps(scenario: &Scenario) -> usize {
    (scenario.duration_s / scenario.control_period_s).round() as usize
}

/// The force sensor of [`Simulation`]: the same noise kinds, draw order,
/// bias and quantisation.
#[derive(Clone, Copy, Debug)]
struct Sensor {
    noise: Noise,
    noise_n: f64,
    bias_n: [f64; 3],
    resolution_n: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Noise {
    None,
    Uniform,
    Gaussian,
}

impl Sensor {
    fn new(scenario: &Scenario) -> Self {
        let s = &scenario.sensor;
        Self {
            noise: match s.noise.as_str() {
                "uniform" => Noise::Uniform,
                "gaussian" => Noise::Gaussian,
                _ => Noise::None,
            },
            noise_n: s.noise_n,
            bias_n: s.bias_n,
            resolution_n: s.resolution_n,
        }
    }

    /// The reading of the true force on the tip `tip_force_n` (base frame).
    #[inline]
    fn read(&self, tip_force_n: [f64; 3], rng: &mut ChaCha8Rng) -> [f64; 3] {
        let mut out = tip_force_n;
        for (i, o) in out.iter_mut().enumerate() {
            let noise = match self.noise {
                Noise::Uniform => rng.random_range(-1.0..=1.0) * self.noise_n,
                Noise::Gaussian => {
                    let z: f64 = StandardNormal.sample(rng);
                    z * self.noise_n
                }
                Noise::None => 0.0,
            };
            *o += noise + self.bias_n[i];
            if self.resolution_n > 0.0 {
                *o = (*o / self.resolution_n).round() * self.resolution_n;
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
    #[inline]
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

/// The metric windows of a scenario: whether tick time `t` counts in
/// phase 2, and in phase 3 (outside the settling after each command edge).
/// The definitions of [`crate::World::metrics`] (tested equal).
#[derive(Clone, Debug)]
struct Windows {
    phase2_s: [f64; 2],
    phase3_s: [f64; 2],
    settle_s: f64,
    edges: Vec<f64>,
}

impl Windows {
    fn new(scenario: &Scenario) -> Self {
        let m = &scenario.metrics;
        Self {
            phase2_s: m.phase2_s,
            phase3_s: m.phase3_s,
            settle_s: m.settle_s,
            edges: scenario.command_edges_s(),
        }
    }

    fn at(&self, t: f64) -> (bool, bool) {
        let in2 = t >= self.phase2_s[0] && t < self.phase2_s[1];
        let in3 = t >= self.phase3_s[0]
            && t < self.phase3_s[1]
            && !self.edges.iter().any(|e| t >= *e && t < e + self.settle_s);
        (in2, in3)
    }
}

/// The paper's per-axis metrics of the true contact force, tick by tick.
#[derive(Clone, Copy, Debug, Default)]
struct MetricsMeter {
    p2: [Moments; 3],
    p3: [Moments; 3],
    peak: [f64; 3],
}

impl MetricsMeter {
    /// One tick: counted in phase 2 (`in2`) and phase 3 (`in3`) or not.
    #[inline]
    fn observe(&mut self, (in2, in3): (bool, bool), force_n: &[f64; 3], desired_n: &[f64; 3]) {
        for i in 0..3 {
            let e = force_n[i] - desired_n[i];
            self.peak[i] = self.peak[i].max(force_n[i]);
            if in2 {
                self.p2[i].add(e);
            }
            if in3 {
                self.p3[i].add(e);
            }
        }
    }

    fn metrics(&self) -> [AxisMetrics; 3] {
        [0, 1, 2].map(|i| AxisMetrics {
            phase2_rms_n: self.p2[i].rms(),
            phase2_max_abs_n: self.p2[i].max_abs,
            phase3_rms_n: self.p3[i].rms(),
            peak_force_n: self.peak[i],
        })
    }
}

/// The three axis laws and the force guard, wired as
/// [`beatforce_control::ForceController::step`] wires them (tested equal),
/// without the robot model: what the reduced plant needs of the controller.
#[derive(Clone, Debug)]
struct AxisController {
    laws: [AxisLaw; 3],
    guard: GuardSettings,
    s: [f64; 3],
    period_s: f64,
}

/// One tick's command of [`AxisController`] per axis.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct AxisCommand {
    u_m_s2: [f64; 3],
    force_used_n: [f64; 3],
    guard_tripped: bool,
}

impl AxisController {
    /// `x_r`, `v_r`: tool displacement and rate into the tissue (axis
    /// coordinates); `heart`: the heart motion the laws get (base frame);
    /// `measured_tip_n`: the sensor's reading (force on the tip, base frame).
    #[inline]
    fn step(
        &self,
        state: &mut ControllerState,
        x_r: &[f64; 3],
        v_r: &[f64; 3],
        heart: &HeartSample,
        measured_tip_n: &[f64; 3],
        desired_n: &[f64; 3],
    ) -> AxisCommand {
        let s = &self.s;
        let force = Vector3::new(
            -s[0] * measured_tip_n[0],
            -s[1] * measured_tip_n[1],
            -s[2] * measured_tip_n[2],
        );
        state.guard.observe(&self.guard, &force, self.period_s);
        let mut out = AxisCommand::default();
        for i in 0..3 {
            let input = AxisInput {
                x_r_m: x_r[i],
                v_r_m_s: v_r[i],
                x_h_m: -s[i] * heart.position_m[i],
                v_h_m_s: -s[i] * heart.velocity_m_s[i],
                a_h_m_s2: -s[i] * heart.acceleration_m_s2[i],
                force_n: force[i],
                force_desired_n: desired_n[i],
            };
            let law = self.laws[i].step(&mut state.axes[i], &input);
            let (u, f_used) = if state.guard.tripped {
                (
                    state.guard.override_u(&self.guard, i, x_r[i], v_r[i]),
                    force[i],
                )
            } else {
                (law.u_m_s2, law.force_feedforward_n)
            };
            out.u_m_s2[i] = u;
            out.force_used_n[i] = f_used;
        }
        out.guard_tripped = state.guard.tripped;
        out
    }
}

/// The tip's inverse inertia `K = S Λ⁻¹ S` (axis coordinates, 1/kg) along
/// the quasi-static posture of the null-space control, on a grid of tool
/// displacements `x_r` over a cube around the contact point. Built once per
/// robot and contact geometry (about 9,000 posture solves) and shared by
/// every run of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct TipInertiaMap {
    into_tissue: [f64; 3],
    /// Grid points per axis.
    points: usize,
    spacing_m: f64,
    half_width_m: f64,
    /// Per grid point (x fastest): `K` as xx, yy, zz, xy, xz, yz.
    k: Vec<[f64; 6]>,
}

impl TipInertiaMap {
    /// Half the cube's side, m: the D2M2's surgical workspace around the
    /// contact point (config/d2m2.toml: a 0.2 m cube).
    pub const HALF_WIDTH_M: f64 = 0.1;
    /// Grid spacing, m.
    pub const SPACING_M: f64 = 0.01;

    /// The map of `scenario`'s contact geometry and controller posture
    /// gains on the true robot `robot`.
    pub fn for_scenario(scenario: &Scenario, robot: &D2m2) -> Result<Self, ReducedError> {
        let controller = build_controller(scenario, robot)?;
        let config = controller.config();
        Self::new(
            robot,
            config.into_tissue,
            &config.posture.stiffness_nm_per_rad,
        )
        .map_err(|e| ReducedError::Sim(SimError::from(e)))
    }

    /// The map for the directions into the tissue `into_tissue` and the
    /// null-space posture stiffness `posture_stiffness` (N·m/rad per joint).
    pub fn new(
        robot: &D2m2,
        into_tissue: [f64; 3],
        posture_stiffness: &beatforce_d2m2::Vector5,
    ) -> Result<Self, beatforce_d2m2::D2m2Error> {
        let half = (Self::HALF_WIDTH_M / Self::SPACING_M).round() as usize;
        let points = 2 * half + 1;
        let origin = contact_origin_m(robot);
        let offset = |i: usize| (i as f64 - half as f64) * Self::SPACING_M;
        // Solve outward from the contact point, each posture warm-started
        // from its neighbour one step closer to the centre.
        let mut order: Vec<[usize; 3]> = (0..points * points * points)
            .map(|n| [n % points, (n / points) % points, n / (points * points)])
            .collect();
        let l1 = |c: &[usize; 3]| c.iter().map(|i| i.abs_diff(half)).sum::<usize>();
        order.sort_by_key(l1);
        let index = |c: &[usize; 3]| c[0] + points * (c[1] + points * c[2]);
        let mut q = vec![robot.home_rad(); points * points * points];
        let mut k = vec![[0.0; 6]; points * points * points];
        for c in &order {
            let mut warm = *c;
            if let Some(axis) = (0..3).find(|&a| c[a] != half) {
                warm[axis] = if c[axis] > half {
                    c[axis] - 1
                } else {
                    c[axis] + 1
                };
            }
            let target = origin + Vector3::from([0, 1, 2].map(|a| into_tissue[a] * offset(c[a])));
            let qs = posture_ik(robot, &target, &q[index(&warm)], posture_stiffness)?;
            let os = robot.operational_space(&qs, &beatforce_d2m2::Vector5::zeros())?;
            let m = os.lambda_inv;
            let s = into_tissue;
            q[index(c)] = qs;
            k[index(c)] = [
                m[(0, 0)],
                m[(1, 1)],
                m[(2, 2)],
                s[0] * s[1] * m[(0, 1)],
                s[0] * s[2] * m[(0, 2)],
                s[1] * s[2] * m[(1, 2)],
            ];
        }
        Ok(Self {
            into_tissue,
            points,
            spacing_m: Self::SPACING_M,
            half_width_m: half as f64 * Self::SPACING_M,
            k,
        })
    }

    /// An upper bound of `K`'s largest eigenvalue over the cube (its
    /// largest absolute row sum), 1/kg.
    pub fn max_inverse_mass_per_kg(&self) -> f64 {
        self.k
            .iter()
            .map(|[xx, yy, zz, xy, xz, yz]| {
                (xx.abs() + xy.abs() + xz.abs())
                    .max(xy.abs() + yy.abs() + yz.abs())
                    .max(xz.abs() + yz.abs() + zz.abs())
            })
            .fold(0.0, f64::max)
    }

    /// `K` at the tool displacement `x_r` (trilinear; clamped to the cube),
    /// as a row-major 3×3.
    #[inline]
    pub fn coupling(&self, x_r: &[f64; 3]) -> [[f64; 3]; 3] {
        let top = (self.points - 1) as f64;
        let mut base = [0usize; 3];
        let mut frac = [0.0; 3];
        for a in 0..3 {
            let u = ((x_r[a] + self.half_width_m) / self.spacing_m).clamp(0.0, top);
            let u = if u.is_finite() { u } else { 0.0 };
            let i = (u.floor() as usize).min(self.points - 2);
            base[a] = i;
            frac[a] = u - i as f64;
        }
        let mut acc = [0.0; 6];
        for corner in 0..8 {
            let mut w = 1.0;
            let mut idx = 0;
            let mut stride = 1;
            for a in 0..3 {
                let bit = (corner >> a) & 1;
                w *= if bit == 1 { frac[a] } else { 1.0 - frac[a] };
                idx += (base[a] + bit) * stride;
                stride *= self.points;
            }
            if w != 0.0 {
                let v = &self.k[idx];
                for (o, x) in acc.iter_mut().zip(v) {
                    *o += w * x;
                }
            }
        }
        let [xx, yy, zz, xy, xz, yz] = acc;
        [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]
    }
}

const POSTURE_IK_ITERATIONS: usize = 200;

/// The posture that puts the tip at `target_m` and minimises
/// `½ (q − q_rest)ᵀ W (q − q_rest)` (W = diag(`stiffness`)): where the
/// null-space posture control comes to rest. Newton on the optimality
/// conditions from `q_initial`.
fn posture_ik(
    robot: &D2m2,
    target_m: &Vector3<f64>,
    q_initial: &beatforce_d2m2::Vector5,
    stiffness: &beatforce_d2m2::Vector5,
) -> Result<beatforce_d2m2::Vector5, beatforce_d2m2::D2m2Error> {
    let rest = robot.rest_rad();
    let w_inv = nalgebra::Matrix5::from_diagonal(&stiffness.map(|w| 1.0 / w));
    let mut q = *q_initial;
    // The constraint is restored in full each iteration; the descent of the
    // posture cost along the (W-weighted) null space is damped whenever it
    // stops shrinking, which keeps the iteration contracting where the
    // constraint's curvature is large.
    let mut gain = 1.0;
    let mut previous = f64::INFINITY;
    for _ in 0..POSTURE_IK_ITERATIONS {
        let os = robot.operational_space(&q, &beatforce_d2m2::Vector5::zeros())?;
        let j = os.jacobian;
        let e = target_m - os.tip_position;
        let a = j * w_inv * j.transpose();
        let Some(a_inv) = a.try_inverse() else {
            break;
        };
        let wjt = w_inv * j.transpose();
        let restore = wjt * (a_inv * e);
        let descend = wjt * (a_inv * (j * (q - rest))) - (q - rest);
        let size = descend.norm();
        if size > previous {
            gain *= 0.5;
        }
        previous = size;
        q += restore + descend * gain;
        if e.norm() < 1e-12 && size < 1e-9 {
            return Ok(q);
        }
    }
    Err(beatforce_d2m2::D2m2Error::IkNotConverged {
        iterations: POSTURE_IK_ITERATIONS,
        residual_m: (target_m - robot.tip_position(&q)).norm(),
        tolerance_m: 1e-12,
    })
}

/// How far the tool moves before the reduced plant re-reads `K` from the
/// map, m: `K` changes by about 0.04 % over it (15 % over 7 cm).
const MAP_HYSTERESIS_M: f64 = 2e-4;

/// Largest `h · rate` of an RK4 step of the reduced plant (its local error
/// is then of the order of 0.05⁵/120, below 1e-8 relative per step).
const MAX_STEP_RATE: f64 = 0.05;

/// Everything a reduced run needs, built once from a scenario.
#[derive(Clone, Debug)]
pub struct ReducedSimulation {
    scenario: Scenario,
    controller: AxisController,
    tissue: [KelvinBoltzmann; 3],
    /// The internal force's rate in contact, `ż = z_gain·x − z/α`:
    /// `(γ − β/α)/α` (N/(m·s)) and `1/α` (1/s); free, `ż = −(γ/β)·z`.
    z_gain: f64,
    inverse_alpha_per_s: f64,
    free_rate_per_s: f64,
    /// Per axis: the tissue pushes but never pulls.
    unilateral: [bool; 3],
    /// Per axis: no tissue.
    free: [bool; 3],
    /// `K = S Λ⁻¹ S` along the quasi-static posture, 1/kg.
    inertia: std::sync::Arc<TipInertiaMap>,
    sensor: Sensor,
    steps: usize,
    control_period_s: f64,
    /// The fewest RK4 steps per control period the run needs.
    steps_per_tick: usize,
}

/// The reduced plant's state: per axis (axis coordinates) the tool's
/// displacement into the tissue, its rate, and the tissue's internal force.
#[derive(Clone, Copy, Debug, Default)]
struct ReducedState {
    x_r: [f64; 3],
    v_r: [f64; 3],
    tissue: [f64; 3],
}

impl ReducedSimulation {
    /// The reduced loop of `scenario` on the true robot `robot`, whose tip
    /// inertia `inertia` tabulates ([`TipInertiaMap::for_scenario`]).
    pub fn new(
        scenario: &Scenario,
        robot: &D2m2,
        inertia: std::sync::Arc<TipInertiaMap>,
    ) -> Result<Self, ReducedError> {
        if scenario.console.is_some() {
            return Err(ReducedError::NotReducible(
                "a force-command scenario (this one is console-driven)",
            ));
        }
        if scenario.robot.model_mass_scale != 1.0 {
            return Err(ReducedError::NotReducible(
                "an exact robot model (robot.model_mass_scale = 1)",
            ));
        }
        if !scenario.robot.compensate_friction {
            return Err(ReducedError::NotReducible(
                "the friction compensated (robot.compensate_friction = true)",
            ));
        }
        let controller = build_controller(scenario, robot)?;
        let config = controller.config();
        let p = scenario.tissue_params();
        // The tissue's output equation (its discretisation is not used).
        let kb = KelvinBoltzmann::new(p, scenario.control_period_s).map_err(SimError::from)?;
        // The fastest rate of the loop: the contact's natural frequency on
        // the lightest tip direction, the tissue's relaxation, the free
        // surface's recovery. The fewest RK4 steps that keep h·rate ≤ 0.05.
        let rate = (inertia.max_inverse_mass_per_kg() * p.instantaneous_stiffness_n_per_m())
            .sqrt()
            .max(1.0 / p.alpha_s)
            .max(p.gamma_n_per_m / p.beta_n_s_per_m);
        let h = scenario.control_period_s;
        let steps_per_tick = ((h * rate / MAX_STEP_RATE).ceil() as usize).clamp(1, 1000);
        let mut unilateral = [false; 3];
        if let Some(i) = axis_index(&scenario.tissue.unilateral_axis) {
            unilateral[i] = true;
        }
        let free = if scenario.tissue.tangential == "free" {
            unilateral.map(|u| !u)
        } else {
            [false; 3]
        };
        if inertia.into_tissue != config.into_tissue {
            return Err(ReducedError::NotReducible(
                "a tip inertia map of the scenario's robot.into_tissue",
            ));
        }
        Ok(Self {
            scenario: scenario.clone(),
            controller: AxisController {
                laws: config.laws,
                guard: config.guard,
                s: config.into_tissue,
                period_s: controller.period_s(),
            },
            tissue: [kb; 3],
            z_gain: (p.gamma_n_per_m - p.beta_n_s_per_m / p.alpha_s) / p.alpha_s,
            inverse_alpha_per_s: 1.0 / p.alpha_s,
            free_rate_per_s: p.gamma_n_per_m / p.beta_n_s_per_m,
            unilateral,
            free,
            inertia,
            sensor: Sensor::new(scenario),
            steps: scenario_steps(scenario),
            control_period_s: h,
            steps_per_tick,
        })
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The fewest RK4 steps per control period the run needs (its
    /// [`ScenarioTable`] must have at least as many).
    pub fn steps_per_tick(&self) -> usize {
        self.steps_per_tick
    }

    /// The contact force per axis (positive pushes the tool out) at the
    /// displacement `x_r` with the heart at `heart_m` (base frame) and the
    /// tissue's internal force `z`, and whether the tool touches the tissue:
    /// the rule of [`crate::Plant::contact`].
    #[inline]
    fn contact(&self, x_r: &[f64; 3], heart_m: &[f64; 3], z: &[f64; 3]) -> ([f64; 3], [bool; 3]) {
        let s = &self.controller.s;
        let mut force = [0.0; 3];
        let mut touching = [true; 3];
        for i in 0..3 {
            let x = x_r[i] - s[i] * heart_m[i];
            let f = self.tissue[i].force_n(&z[i], Deformation::held(x));
            touching[i] = !self.free[i] && (!self.unilateral[i] || f > 0.0);
            force[i] = if touching[i] { f } else { 0.0 };
        }
        (force, touching)
    }

    /// The rates of the tool's velocity and of the tissue's internal force
    /// per axis under the held command `cmd`, with `K = kc`:
    /// `v̇ = u + K (F_used − F)` and, in contact, the Kelvin-Boltzmann
    /// `ż = (−z + (γ − β/α)·x)/α` (free: the surface recovers, `ż = −(γ/β)·z`).
    #[inline]
    fn rates(
        &self,
        cmd: &AxisCommand,
        kc: &[[f64; 3]; 3],
        x_r: &[f64; 3],
        z: &[f64; 3],
        heart_m: &[f64; 3],
    ) -> ([f64; 3], [f64; 3]) {
        let s = &self.controller.s;
        let (force, touching) = self.contact(x_r, heart_m, z);
        let z_rate = [0, 1, 2].map(|i| {
            if touching[i] {
                let x = x_r[i] - s[i] * heart_m[i];
                self.z_gain * x - self.inverse_alpha_per_s * z[i]
            } else {
                -self.free_rate_per_s * z[i]
            }
        });
        let e = [0, 1, 2].map(|i| cmd.force_used_n[i] - force[i]);
        let accel =
            [0, 1, 2].map(|i| cmd.u_m_s2[i] + kc[i][0] * e[0] + kc[i][1] * e[1] + kc[i][2] * e[2]);
        (accel, z_rate)
    }

    /// One control period under the held command `cmd` from tick `n`: RK4
    /// on (x_r, v_r, z) in the table's steps per tick, with `K = kc`.
    #[inline]
    fn advance(
        &self,
        st: &mut ReducedState,
        cmd: &AxisCommand,
        kc: &[[f64; 3]; 3],
        heart: &ScenarioTable,
        n: usize,
    ) {
        let m = heart.steps_per_tick;
        let h = self.control_period_s / m as f64;
        let add = |a: &[f64; 3], b: &[f64; 3], k: f64| [0, 1, 2].map(|i| a[i] + b[i] * k);
        for k in 0..m {
            let j = 2 * (n * m + k);
            let (hs0, hm, he) = (
                heart.position(j),
                heart.position(j + 1),
                heart.position(j + 2),
            );
            let (x0, v0, z0) = (st.x_r, st.v_r, st.tissue);
            let (a1, r1) = self.rates(cmd, kc, &x0, &z0, hs0);
            let (x2, v2, z2) = (
                add(&x0, &v0, h / 2.0),
                add(&v0, &a1, h / 2.0),
                add(&z0, &r1, h / 2.0),
            );
            let (a2, r2) = self.rates(cmd, kc, &x2, &z2, hm);
            let (x3, v3, z3) = (
                add(&x0, &v2, h / 2.0),
                add(&v0, &a2, h / 2.0),
                add(&z0, &r2, h / 2.0),
            );
            let (a3, r3) = self.rates(cmd, kc, &x3, &z3, hm);
            let (x4, v4, z4) = (add(&x0, &v3, h), add(&v0, &a3, h), add(&z0, &r3, h));
            let (a4, r4) = self.rates(cmd, kc, &x4, &z4, he);
            for i in 0..3 {
                st.x_r[i] = x0[i] + (v0[i] + v2[i] * 2.0 + v3[i] * 2.0 + v4[i]) * (h / 6.0);
                st.v_r[i] = v0[i] + (a1[i] + a2[i] * 2.0 + a3[i] * 2.0 + a4[i]) * (h / 6.0);
                st.tissue[i] = z0[i] + (r1[i] + r2[i] * 2.0 + r3[i] * 2.0 + r4[i]) * (h / 6.0);
            }
        }
    }

    /// Runs the scenario with the heart profile `heart` (built for this
    /// scenario's timing). Allocates only the trace.
    pub fn run(
        &self,
        heart: &ScenarioTable,
        opts: &SweepRunOptions,
    ) -> Result<RunResult, ReducedError> {
        if heart.key != TableKey::of(&self.scenario) {
            return Err(ReducedError::TableScenario);
        }
        if heart.steps != self.steps || heart.steps_per_tick < self.steps_per_tick {
            return Err(ReducedError::TableResolution {
                table_steps: heart.steps,
                table_steps_per_tick: heart.steps_per_tick,
                steps: self.steps,
                steps_per_tick: self.steps_per_tick,
            });
        }
        let sc = &self.scenario;
        let s = self.controller.s;
        let mut rng = ChaCha8Rng::seed_from_u64(sc.seed);
        let mut meter = MetricsMeter::default();
        let mut st = ReducedState::default();
        let mut ctrl = ControllerState::default();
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
            trace: Vec::with_capacity(
                self.steps
                    .checked_div(opts.trace_every)
                    .map_or(0, |n| n + 1),
            ),
        };
        let still = HeartSample::default();
        // K where the tool is, re-read from the map once the tool has moved
        // MAP_HYSTERESIS_M from where it was last read.
        let mut kc = self.inertia.coupling(&st.x_r);
        let mut kc_at = st.x_r;
        for n in 0..self.steps {
            let t = tick_time_s(sc, n);
            let heart_now = heart.tick(n);
            let heart_m: [f64; 3] = heart_now.position_m.into();
            let (force, _) = self.contact(&st.x_r, &heart_m, &st.tissue);
            let tip_force = [0, 1, 2].map(|i| -s[i] * force[i]);
            let measured = self.sensor.read(tip_force, &mut rng);
            let desired = heart.desired[n];
            meter.observe(heart.windows[n], &force, &desired);
            let heart_ff = match n.checked_sub(opts.heart_delay_ticks) {
                Some(m) => heart.tick(m),
                None => &still,
            };
            let cmd = self
                .controller
                .step(&mut ctrl, &st.x_r, &st.v_r, heart_ff, &measured, &desired);
            if cmd.guard_tripped && result.guard_tripped_at_s.is_none() {
                result.guard_tripped_at_s = Some(t);
            }
            if opts.trace_every > 0 && n % opts.trace_every == 0 {
                result.trace.push(TracePoint {
                    t_s: t,
                    force_n: force,
                    measured_n: [0, 1, 2].map(|i| -s[i] * measured[i]),
                    desired_n: desired,
                    heart_m: heart_now.position_m.into(),
                });
            }
            result.steps = n + 1;
            if (0..3).any(|i| (st.x_r[i] - kc_at[i]).abs() > MAP_HYSTERESIS_M) {
                kc = self.inertia.coupling(&st.x_r);
                kc_at = st.x_r;
            }
            self.advance(&mut st, &cmd, &kc, heart, n);
            if !st
                .x_r
                .iter()
                .chain(&st.v_r)
                .chain(&st.tissue)
                .all(|v| v.is_finite())
            {
                result.stopped = Some((t, "the reduced plant diverged (non-finite state)".into()));
                break;
            }
        }
        result.axes = meter.metrics();
        Ok(result)
    }
}

/// The full plant ([`Simulation`]) with the options of a sweep: the same
/// loop as [`Simulation::run`] (bit-identical without a heart delay:
/// tested), the laws' heart feed-forward delayed by
/// `opts.heart_delay_ticks`. Console-driven scenarios are refused.
pub fn run_full(
    sim: &Simulation,
    heart: Option<&dyn HeartMotion>,
    opts: &SweepRunOptions,
) -> Result<RunResult, SimError> {
    let sc = sim.scenario();
    if sc.console.is_some() {
        return Err(SimError::Console(
            "a sweep runs force-command scenarios, not console-driven ones".into(),
        ));
    }
    let robot = sim.plant().robot();
    let controller = build_controller(sc, robot)?;
    let origin = contact_origin_m(robot);
    let mut world = sim.world(heart);
    let steps = world.steps();
    let mut state = controller.initial_state();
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
        let ff = match n.checked_sub(opts.heart_delay_ticks) {
            Some(m) if m == n => sensed.heart,
            Some(m) => world.heart().sample(tick_time_s(sc, m)),
            None => HeartSample::default(),
        };
        let input = ControllerInput {
            q_rad: sensed.q_rad,
            qd_rad_s: sensed.qd_rad_s,
            tip_force_n: sensed.measured_n,
            heart: HeartInput {
                displacement_m: ff.position_m,
                velocity_m_s: ff.velocity_m_s,
                acceleration_m_s2: ff.acceleration_m_s2,
            },
            contact_origin_m: origin,
            force_desired_n: Vector3::from(sensed.desired_n),
        };
        let out = controller.step(&mut state, &input);
        if out.model_fault {
            result.model_faults += 1;
        }
        if robot.clamp_torque(&out.tau_nm) != out.tau_nm {
            result.torque_saturated_steps += 1;
        }
        if out.guard_tripped && result.guard_tripped_at_s.is_none() {
            result.guard_tripped_at_s = Some(t);
        }
        if opts.trace_every > 0 && n % opts.trace_every == 0 {
            let s = sc.robot.into_tissue;
            let m = sensed.measured_n;
            result.trace.push(TracePoint {
                t_s: t,
                force_n: sensed.contact.force_n.into(),
                measured_n: [0, 1, 2].map(|i| -s[i] * m[i]),
                desired_n: sensed.desired_n,
                heart_m: sensed.heart.position_m.into(),
            });
        }
        result.steps = n + 1;
        if let Err(e) = world.apply(&out.tau_nm) {
            result.stopped = Some((t, e.to_string()));
            break;
        }
    }
    result.axes = world.metrics();
    Ok(result)
}

/// The heart-feed-forward delay in whole control ticks closest to
/// `latency_s` for `scenario`'s period.
pub fn delay_ticks(scenario: &Scenario, latency_s: f64) -> usize {
    (latency_s.max(0.0) / scenario.control_period_s).round() as usize
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RunOptions;
    use beatforce_control::ForceController;
    use beatforce_heart::HeartSource;
    use proptest::prelude::{ProptestConfig, prop_assert, proptest};

    fn fig7() -> Scenario {
        Scenario::bundled("paper-fig7").unwrap().unwrap()
    }

    fn robot() -> D2m2 {
        D2m2::default_model().unwrap()
    }

    /// The map of paper-fig7's geometry, built once for every test.
    fn map() -> std::sync::Arc<TipInertiaMap> {
        static MAP: std::sync::OnceLock<std::sync::Arc<TipInertiaMap>> = std::sync::OnceLock::new();
        MAP.get_or_init(|| {
            std::sync::Arc::new(TipInertiaMap::for_scenario(&fig7(), &robot()).unwrap())
        })
        .clone()
    }

    fn reduced_sim(scenario: &Scenario) -> ReducedSimulation {
        ReducedSimulation::new(scenario, &robot(), map()).unwrap()
    }

    fn synthetic(scenario: &Scenario) -> HeartSource {
        HeartSource::load("synthetic", scenario.seed).unwrap()
    }

    fn reduced(scenario: &Scenario, heart: &HeartSource, opts: &SweepRunOptions) -> RunResult {
        let sim = reduced_sim(scenario);
        let table = ScenarioTable::new(scenario, heart.truth(), sim.steps_per_tick());
        sim.run(&table, opts).unwrap()
    }

    fn full(scenario: &Scenario, heart: &HeartSource, opts: &SweepRunOptions) -> RunResult {
        let sim = Simulation::new(scenario, &robot()).unwrap();
        run_full(&sim, heart.truth(), opts).unwrap()
    }

    /// The stated tolerance of the reduced plant against the full plant, on
    /// every axis and both phases: within 3 % of the full plant's RMS plus
    /// 2 mN (the heart feed-forward and the noise reach the tip through
    /// Λ⁻¹, which the reduced plant holds at the home posture).
    fn assert_close_to_full(what: &str, r: &RunResult, f: &RunResult) {
        assert_eq!(r.steps, f.steps, "{what}");
        assert_eq!(
            r.guard_tripped_at_s.is_some(),
            f.guard_tripped_at_s.is_some(),
            "{what}: guard {:?} vs {:?}",
            r.guard_tripped_at_s,
            f.guard_tripped_at_s
        );
        if f.guard_tripped_at_s.is_some() {
            return;
        }
        for i in 0..3 {
            for (name, a, b) in [
                ("phase2", r.axes[i].phase2_rms_n, f.axes[i].phase2_rms_n),
                ("phase3", r.axes[i].phase3_rms_n, f.axes[i].phase3_rms_n),
                ("peak", r.axes[i].peak_force_n, f.axes[i].peak_force_n),
            ] {
                assert!(
                    (a - b).abs() <= 0.03 * b.abs() + 2e-3,
                    "{what}, axis {i}, {name}: reduced {a} vs full {b}"
                );
            }
        }
    }

    #[test]
    fn reduced_matches_full_on_paper_fig7() {
        let sc = fig7();
        let heart = synthetic(&sc);
        for law in ["kb-dob", "paper", "paper-eq11", "elastic", "pi"] {
            let mut s = sc.clone();
            s.controller.law = law.into();
            let opts = SweepRunOptions::default();
            let (r, f) = (reduced(&s, &heart, &opts), full(&s, &heart, &opts));
            assert_eq!(f.torque_saturated_steps, 0, "{law}");
            assert_close_to_full(law, &r, &f);
        }
    }

    #[test]
    fn reduced_matches_full_on_the_robustness_variants_and_with_latency() {
        // Issue 3's robustness case: another tissue (γ ×3, β ×0.4, α ×0.35
        // of the paper's), the model wrong by 40 % (three sign patterns,
        // the eq-16-diverging one included), and a 10 ms heart latency.
        let base = fig7();
        let heart = synthetic(&base);
        let (g, b, a) = (100.65 * 3.0, 30.705 * 0.4, 0.0567 * 0.35);
        for (law, signs, delay) in [
            ("kb-dob", [1.0, 1.0, 1.0], 0),
            ("kb-dob", [-1.0, 1.0, -1.0], 0),
            ("paper", [-1.0, 1.0, -1.0], 0),
            ("paper", [1.0, -1.0, 1.0], 0),
            ("kb-dob", [1.0, -1.0, 1.0], 14),
        ] {
            let mut s = base.clone();
            s.controller.law = law.into();
            (
                s.tissue.gamma_n_per_m,
                s.tissue.beta_n_s_per_m,
                s.tissue.alpha_s,
            ) = (g, b, a);
            (
                s.controller.gamma_n_per_m,
                s.controller.beta_n_s_per_m,
                s.controller.alpha_s,
            ) = (
                g * (1.0 + 0.4 * signs[0]),
                b * (1.0 + 0.4 * signs[1]),
                a * (1.0 + 0.4 * signs[2]),
            );
            let opts = SweepRunOptions {
                trace_every: 0,
                heart_delay_ticks: delay,
            };
            let (r, f) = (reduced(&s, &heart, &opts), full(&s, &heart, &opts));
            assert_close_to_full(&format!("{law} {signs:?} delay {delay}"), &r, &f);
        }
    }

    #[test]
    fn run_full_without_delay_is_the_simulator_bit_for_bit() {
        let mut sc = fig7();
        sc.duration_s = 4.0;
        let heart = synthetic(&sc);
        let sim = Simulation::new(&sc, &robot()).unwrap();
        let ours = run_full(
            &sim,
            heart.truth(),
            &SweepRunOptions {
                trace_every: 7,
                heart_delay_ticks: 0,
            },
        )
        .unwrap();
        let theirs = sim.run(heart.truth(), &RunOptions { trace_every: 7 });
        assert_eq!(ours, theirs);
        // And a delay changes the run.
        let delayed = run_full(
            &sim,
            heart.truth(),
            &SweepRunOptions {
                trace_every: 7,
                heart_delay_ticks: 20,
            },
        )
        .unwrap();
        assert_ne!(delayed.axes, theirs.axes);
    }

    #[test]
    fn noise_draws_and_metrics_are_the_simulators() {
        let mut sc = fig7();
        sc.duration_s = 7.5;
        sc.sensor.bias_n = [0.1, -0.2, 0.05];
        let heart = synthetic(&sc);
        let opts = SweepRunOptions {
            trace_every: 1,
            heart_delay_ticks: 0,
        };
        for noise in ["uniform", "gaussian"] {
            sc.sensor.noise = noise.into();
            let (r, f) = (reduced(&sc, &heart, &opts), full(&sc, &heart, &opts));
            assert_eq!(r.trace.len(), f.trace.len());
            let s = sc.robot.into_tissue;
            for (a, b) in r.trace.iter().zip(&f.trace) {
                for (i, si) in s.iter().enumerate() {
                    // measured_n = F − s·(noise + bias): the same draw.
                    let na = si * (a.force_n[i] - a.measured_n[i]);
                    let nb = si * (b.force_n[i] - b.measured_n[i]);
                    assert!((na - nb).abs() < 1e-9, "{noise} t={} {na} vs {nb}", a.t_s);
                }
                assert_eq!(a.desired_n, b.desired_n);
                assert_eq!(a.t_s, b.t_s);
            }
            // The meter over the full run's own trace is the simulator's metrics.
            let windows = Windows::new(&sc);
            let mut meter = MetricsMeter::default();
            for p in &f.trace {
                meter.observe(windows.at(p.t_s), &p.force_n, &p.desired_n);
            }
            assert_eq!(meter.metrics(), f.axes, "{noise}");
        }
    }

    #[test]
    fn axis_wiring_is_the_force_controllers() {
        // Random joint states, forces (guard trips included), heart motion:
        // the laws and guard as wired here command what ForceController
        // commands.
        let robot = robot();
        let mut sc = fig7();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for law in ["kb-dob", "paper", "paper-eq11", "elastic", "pi"] {
            sc.controller.law = law.into();
            let fc: ForceController = build_controller(&sc, &robot).unwrap();
            let red = reduced_sim(&sc);
            let q0 = robot.home_rad();
            let origin = contact_origin_m(&robot);
            let (mut st_full, mut st_red) = (fc.initial_state(), ControllerState::default());
            for n in 0..400 {
                let mut q = q0;
                let mut qd = beatforce_d2m2::Vector5::zeros();
                for j in 0..5 {
                    q[j] += rng.random_range(-0.02..0.02);
                    qd[j] = rng.random_range(-0.1..0.1);
                }
                // From tick 300 a sustained 12 N into the tissue trips the guard.
                let push = if n >= 300 { 12.0 } else { 0.0 };
                let s = sc.robot.into_tissue;
                let f =
                    Vector3::from([0, 1, 2].map(|i| -s[i] * push + rng.random_range(-5.0..5.0)));
                let hs = HeartSample {
                    position_m: Vector3::from([0, 1, 2].map(|_| rng.random_range(-3e-3..3e-3))),
                    velocity_m_s: Vector3::from([0, 1, 2].map(|_| rng.random_range(-0.03..0.03))),
                    acceleration_m_s2: Vector3::from(
                        [0, 1, 2].map(|_| rng.random_range(-0.5..0.5)),
                    ),
                };
                let desired = [4.0, 4.0, 8.0];
                let out = fc.step(
                    &mut st_full,
                    &ControllerInput {
                        q_rad: q,
                        qd_rad_s: qd,
                        tip_force_n: f,
                        heart: HeartInput {
                            displacement_m: hs.position_m,
                            velocity_m_s: hs.velocity_m_s,
                            acceleration_m_s2: hs.acceleration_m_s2,
                        },
                        contact_origin_m: origin,
                        force_desired_n: Vector3::from(desired),
                    },
                );
                let (tip, tip_v) = robot.tip_position_velocity(&q, &qd);
                let x_r = [0, 1, 2].map(|i| s[i] * (tip[i] - origin[i]));
                let v_r = [0, 1, 2].map(|i| s[i] * tip_v[i]);
                let cmd = red
                    .controller
                    .step(&mut st_red, &x_r, &v_r, &hs, &f.into(), &desired);
                for i in 0..3 {
                    let tol = 1e-9 * (1.0 + out.u_m_s2[i].abs());
                    assert!(
                        (cmd.u_m_s2[i] - out.u_m_s2[i]).abs() < tol,
                        "{law} n={n} axis {i}: {} vs {}",
                        cmd.u_m_s2[i],
                        out.u_m_s2[i]
                    );
                    assert!((cmd.force_used_n[i] - out.force_used_n[i]).abs() < 1e-9);
                }
                assert_eq!(cmd.guard_tripped, out.guard_tripped, "{law} n={n}");
            }
            assert!(st_red.guard.tripped, "{law}: the guard case was exercised");
        }
    }

    #[test]
    fn refuses_what_it_does_not_model() {
        let robot = robot();
        let mut sc = fig7();
        sc.robot.model_mass_scale = 1.2;
        let e = ReducedSimulation::new(&sc, &robot, map())
            .unwrap_err()
            .to_string();
        assert!(e.contains("model_mass_scale"), "{e}");
        let mut sc = fig7();
        sc.robot.compensate_friction = false;
        assert!(ReducedSimulation::new(&sc, &robot, map()).is_err());
        let mut sc = fig7();
        sc.robot.into_tissue = [1.0, 1.0, 1.0];
        assert!(ReducedSimulation::new(&sc, &robot, map()).is_err());
        let sc = fig7();
        let mut other = sc.clone();
        other.command.pulse_width_s = 0.5;
        let table = ScenarioTable::new(&other, None, 1);
        let e = reduced_sim(&sc)
            .run(&table, &SweepRunOptions::default())
            .unwrap_err();
        assert_eq!(e, ReducedError::TableScenario);
        // A stiffer, faster tissue needs more RK4 steps than a table has.
        let mut stiff = sc.clone();
        stiff.tissue.beta_n_s_per_m = 400.0;
        stiff.tissue.alpha_s = 0.01;
        let sim = reduced_sim(&stiff);
        assert!(sim.steps_per_tick() > 1, "{}", sim.steps_per_tick());
        let e = sim
            .run(
                &ScenarioTable::new(&stiff, None, 1),
                &SweepRunOptions::default(),
            )
            .unwrap_err();
        assert!(matches!(e, ReducedError::TableResolution { .. }), "{e}");
        let ok = ScenarioTable::new(&stiff, None, sim.steps_per_tick());
        assert!(sim.run(&ok, &SweepRunOptions::default()).is_ok());
    }

    #[test]
    fn the_map_is_the_tip_inverse_inertia_at_the_posture_control_s_rest() {
        let robot = robot();
        let map = map();
        let s = fig7().robot.into_tissue;
        let sm = nalgebra::Matrix3::from_diagonal(&Vector3::from(s));
        let stiffness = beatforce_d2m2::PostureGains::default().stiffness_nm_per_rad;
        let origin = contact_origin_m(&robot);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // At home it is the home posture's; anywhere in the cube (between
        // grid points too) the tabulated K is symmetric positive definite
        // and within 0.2 % of S Λ⁻¹ S at the posture whose null-space
        // posture torque vanishes.
        let k0 = nalgebra::Matrix3::from_fn(|i, j| map.coupling(&[0.0; 3])[i][j]);
        let os = robot
            .operational_space(&robot.home_rad(), &beatforce_d2m2::Vector5::zeros())
            .unwrap();
        assert!((k0 - sm * os.lambda_inv * sm).norm() < 1e-9);
        for _ in 0..40 {
            let x = [0, 1, 2].map(|_| rng.random_range(-0.09..0.09));
            let k = nalgebra::Matrix3::from_fn(|i, j| map.coupling(&x)[i][j]);
            assert!((k - k.transpose()).norm() < 1e-12);
            assert!(k.symmetric_eigenvalues().iter().all(|e| *e > 0.0), "{k}");
            let target = origin + Vector3::from([0, 1, 2].map(|a| s[a] * x[a]));
            let q = posture_ik(&robot, &target, &robot.home_rad(), &stiffness).unwrap();
            let os = robot
                .operational_space(&q, &beatforce_d2m2::Vector5::zeros())
                .unwrap();
            // Nᵀ W (q − q_rest) = 0 at that posture.
            let tau = (q - robot.rest_rad()).component_mul(&stiffness);
            let residual = (os.null_projector_t * tau).norm();
            assert!(residual < 1e-7 * (1.0 + tau.norm()), "{residual}");
            let want = sm * os.lambda_inv * sm;
            assert!(
                (k - want).norm() < 2e-3 * want.norm(),
                "x={x:?}: {k} vs {want}"
            );
        }
        // Outside the cube it holds the edge's value.
        assert_eq!(
            map.coupling(&[0.5, 0.0, 0.0]),
            map.coupling(&[0.1, 0.0, 0.0])
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        /// No noise, no heart motion: the paper's eq 16 settles on the
        /// reduced plant where its analysis says (exactly F_d when the
        /// model is right, the biased `a1·F_d / (a1 − a2(1 − γ̂/γ)/α̂)`
        /// otherwise), and kb-dob on F_d.
        #[test]
        fn settles_where_the_analysis_says(
            gr in 0.7f64..1.3, br in 0.7f64..1.3, ar in 0.7f64..1.3,
            tissue_scale in 0.5f64..2.0, fd in 1.0f64..6.0,
        ) {
            let mut sc = fig7();
            sc.duration_s = 6.0;
            sc.heart.source = "none".into();
            sc.sensor.noise = "none".into();
            sc.command.force_n = [fd; 3];
            sc.command.pulse_amplitude_n = 0.0;
            sc.tissue.gamma_n_per_m *= tissue_scale;
            sc.controller.gamma_n_per_m = sc.tissue.gamma_n_per_m * gr;
            sc.controller.beta_n_s_per_m = sc.tissue.beta_n_s_per_m * br;
            sc.controller.alpha_s = sc.tissue.alpha_s * ar;
            let opts = SweepRunOptions { trace_every: 1, heart_delay_ticks: 0 };
            for law in ["paper", "kb-dob"] {
                sc.controller.law = law.into();
                let settings = build_controller(&sc, &robot()).unwrap().config().laws[0].settings().to_owned();
                // Long enough for the slowest closed-loop mode to decay by
                // e^-12 (< 1e-5 of the step): the paper's law is slow near
                // its stability edge (under-estimated γ and α: a 6 s run
                // left a 2.3e-3 error at (0.7, 1.24, 0.7), tissue γ × 0.5).
                let kind = beatforce_control::LawKind::from_name(law).unwrap();
                let abscissa = beatforce_control::analysis::spectral_abscissa(kind, &sc.tissue_params(), &settings);
                prop_assert!(abscissa < 0.0, "{} unstable: {}", law, abscissa);
                let settle_s = 12.0 / -abscissa;
                proptest::prop_assume!(settle_s <= 120.0, "too slow to settle in a test: {}", settle_s);
                sc.duration_s = settle_s.max(6.0);
                let table = ScenarioTable::new(&sc, None, 1);
                let red = reduced_sim(&sc);
                let r = red.run(&table, &opts).unwrap();
                let want = if law == "paper" {
                    beatforce_control::analysis::paper_steady_state_force_n(&sc.tissue_params(), &settings, fd)
                } else {
                    fd
                };
                prop_assert!(r.guard_tripped_at_s.is_none());
                let last = r.trace.last().unwrap();
                for i in 0..3 {
                    prop_assert!((last.force_n[i] - want).abs() < 1e-3 * want,
                        "{} axis {}: {} vs {}", law, i, last.force_n[i], want);
                }
            }
        }
    }
}
