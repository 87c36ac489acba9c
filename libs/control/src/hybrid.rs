//! The blended position / contact-force controller the surgeon's console
//! drives: [`HybridController`].
//!
//! Per Cartesian axis a desired tip acceleration (base frame) from one of
//! two laws, blended by the [`crate::modes`] machine's weights:
//!
//! * **position** (every tangential axis; the normal axis outside Contact):
//!   computed-torque PD on the mode machine's reference `r` (relative to
//!   the heart point) plus the weighted heart motion `w_h·d`,
//!   `ẍ = w_h·d̈ + kp·(r + w_h·d − p) + kd·(ṙ + w_h·ḋ + ẇ_h·d − ṗ)`;
//! * **force** (the normal axis in Contact): the per-axis law
//!   ([`crate::AxisLaw`], kb-dob by default) at the machine's rate-limited
//!   desired force.
//!
//! The normal axis commands `(1 − w_f)·ẍ_position + w_f·ẍ_force`, `w_f`
//! the machine's C¹ force weight. Both laws are continuous in the state, so
//! the blend is continuous in time.
//!
//! **Bumpless entry.** On the tick Contact is entered the contact origin is
//! latched (the tip minus the heart displacement, so the law's deformation
//! starts at 0) and the law's state is initialised from the filtered
//! measured force: `F̂` = that force and `ŵ` such that the estimated `Ḟ` is
//! 0 — the law's output starts at what the measurement says, not at the
//! zero state's large error. The law is stepped only while `w_f > 0`.
//!
//! **Linearisation.** Eq (6) as in [`crate::ForceController`] (the same
//! code: posture control and gravity in the null space, friction model).
//! The contact force it cancels is the law's (`F̂` for kb-dob) weighted by
//! `w_f`, and elsewhere the force guard's 5 ms low-pass of the measurement
//! (the raw measurement would feed the sensor noise straight into the
//! torque).
//!
//! **Safety.** The force guard of [`crate::guard`] observes every tick and,
//! once tripped, overrides every axis (retreat, then hold) as in
//! `ForceController`; the machine then latches Fault, and leaving Fault
//! (`Reset`) clears the guard. A model failure (singularity) gives the safe
//! hold and latches Fault.
//!
//! Allocation-free; state is the caller's [`HybridState`]; the first tick
//! is the mode machine's (Hold at the measured tip).

use crate::ControlError;
use crate::controller::{ControllerConfig, ForceController, HeartInput};
use crate::guard::GuardState;
use crate::law::{AxisInput, AxisState, LawKind};
use crate::modes::{Mode, ModeConfig, ModeInputs, ModeMachine, ModeOutput, ModeRequest, ModeState};
use beatforce_d2m2::{D2m2, Vector3, Vector5};

/// Gains of the computed-torque position law (per unit mass).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionGains {
    /// Stiffness, 1/s² (default 60² : 60 rad/s).
    pub kp_per_s2: f64,
    /// Damping, 1/s (default 120: critically damped).
    pub kd_per_s: f64,
}

impl Default for PositionGains {
    fn default() -> Self {
        Self {
            kp_per_s2: 3600.0,
            kd_per_s: 120.0,
        }
    }
}

/// Fixed settings of the hybrid controller.
#[derive(Clone, Debug, PartialEq)]
pub struct HybridConfig {
    /// The force controller's settings: the laws (the normal axis's is
    /// used), directions into the tissue, guard, posture, friction.
    pub force: ControllerConfig,
    /// The mode machine.
    pub modes: ModeConfig,
    /// The position law.
    pub position: PositionGains,
}

/// The blended controller. Holds no state.
#[derive(Clone, Debug)]
pub struct HybridController {
    inner: ForceController,
    machine: ModeMachine,
    position: PositionGains,
}

/// What the hybrid controller carries between ticks.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HybridState {
    /// The mode machine's state.
    pub modes: ModeState,
    /// The force law's state per axis (the normal axis's is used).
    pub axes: [AxisState; 3],
    /// The force guard.
    pub guard: GuardState,
    /// Contact origin (tip minus heart displacement at contact), base frame, m.
    pub contact_origin_m: Vector3<f64>,
    /// Whether the origin has been set (first tick: the measured tip).
    pub origin_set: bool,
}

/// One tick's inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HybridInput {
    /// Measured joint positions, rad.
    pub q_rad: Vector5,
    /// Measured joint velocities, rad/s.
    pub qd_rad_s: Vector5,
    /// Measured force on the tip, base frame, N.
    pub tip_force_n: Vector3<f64>,
    /// Heart motion (already gated by its confidence), base frame.
    pub heart: HeartInput,
    /// The console's request.
    pub request: ModeRequest,
    /// Deadman held.
    pub deadman: bool,
    /// Clutch engaged.
    pub clutch: bool,
    /// The surgeon's tip setpoint (relative to the heart point), base frame, m.
    pub tip_setpoint_m: Vector3<f64>,
    /// Desired normal contact force, N.
    pub desired_force_n: f64,
    /// The console command is stale or absent.
    pub console_stale: bool,
    /// Another input is stale.
    pub input_stale: bool,
    /// The heart-motion feed-forward is unusable (see
    /// `ModeInputs::heart_lost`).
    pub heart_lost: bool,
}

/// One tick's outputs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HybridOutput {
    /// Joint torque command, N·m (not yet clamped).
    pub tau_nm: Vector5,
    /// Commanded tip acceleration, base frame, m/s².
    pub accel_m_s2: Vector3<f64>,
    /// The mode machine's output of this tick.
    pub modes: ModeOutput,
    /// The guard has tripped.
    pub guard_tripped: bool,
    /// The operational-space model failed: safe hold.
    pub model_fault: bool,
}

impl HybridController {
    /// A controller on the robot model `robot`.
    pub fn new(robot: D2m2, config: HybridConfig) -> Result<Self, ControlError> {
        let machine = ModeMachine::new(config.modes)?;
        let n = config.modes.normal_axis;
        if config.force.into_tissue[n] != config.modes.into_tissue {
            return Err(ControlError::Model(format!(
                "modes.into_tissue = {} differs from into_tissue[{n}] = {}",
                config.modes.into_tissue, config.force.into_tissue[n]
            )));
        }
        for (name, v) in [
            ("kp_per_s2", config.position.kp_per_s2),
            ("kd_per_s", config.position.kd_per_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ControlError::Gain {
                    name,
                    value: v,
                    range: "(0, inf)",
                });
            }
        }
        Ok(Self {
            inner: ForceController::new(robot, config.force)?,
            machine,
            position: config.position,
        })
    }

    /// The state of the first tick.
    pub fn initial_state(&self) -> HybridState {
        HybridState::default()
    }

    /// The mode machine.
    pub fn machine(&self) -> &ModeMachine {
        &self.machine
    }

    /// The control period, s.
    pub fn period_s(&self) -> f64 {
        self.inner.period_s()
    }

    /// One tick: `τ[n]` from the state and the inputs at `t_n`.
    pub fn step(&self, state: &mut HybridState, input: &HybridInput) -> HybridOutput {
        let h = self.period_s();
        let cfg = self.inner.config();
        let q = &input.q_rad;
        let qd = &input.qd_rad_s;
        let d = &input.heart;
        let mut mi = ModeInputs {
            request: input.request,
            deadman: input.deadman,
            clutch: input.clutch,
            tip_setpoint_m: input.tip_setpoint_m.into(),
            desired_force_n: input.desired_force_n,
            heart_m: d.displacement_m.into(),
            heart_velocity_m_s: d.velocity_m_s.into(),
            console_stale: input.console_stale,
            input_stale: input.input_stale,
            heart_lost: input.heart_lost,
            ..Default::default()
        };
        let os = match self.inner.robot().operational_space(q, qd) {
            Ok(os) => os,
            Err(_) => {
                mi.fault = true;
                let modes = self.machine.step(&mut state.modes, &mi, h);
                let mut out = self.inner.safe_hold(q, qd);
                out.guard_tripped = state.guard.tripped;
                return HybridOutput {
                    tau_nm: out.tau_nm,
                    modes,
                    guard_tripped: state.guard.tripped,
                    model_fault: true,
                    ..Default::default()
                };
            }
        };
        let s = Vector3::from(cfg.into_tissue);
        let n = self.machine.config().normal_axis;
        let p = os.tip_position;
        let v = os.tip_velocity;
        if !state.origin_set {
            state.contact_origin_m = p;
            state.origin_set = true;
        }
        let force = -s.component_mul(&input.tip_force_n);
        state.guard.observe(&cfg.guard, &force, h);
        mi.measured_force_n = force[n];
        mi.tip_m = p.into();
        mi.tip_velocity_m_s = v.into();
        mi.guard_tripped = state.guard.tripped;
        let modes = self.machine.step(&mut state.modes, &mi, h);
        if modes.reset_guard {
            state.guard = GuardState::default();
            state.guard.observe(&cfg.guard, &force, h);
        }

        // Bumpless entry into the force law.
        let law = &cfg.laws[n];
        if modes.entered && modes.mode == Mode::Contact {
            state.contact_origin_m = p - d.displacement_m;
            let m = law.settings().model;
            let f0 = modes.filtered_force_n;
            let xd = s[n] * (v[n] - d.velocity_m_s[n]);
            let limit = law.settings().disturbance_limit_n_s;
            let w0 = if law.kind() == LawKind::KbDob {
                (-(m.beta_n_s_per_m * xd - f0) / m.alpha_s).clamp(-limit, limit)
            } else {
                0.0
            };
            state.axes[n] = AxisState {
                force_estimate_n: f0,
                disturbance_n_s: w0,
                previous_force_n: f0,
                started: true,
                ..AxisState::default()
            };
        }

        let wh = modes.heart_weight;
        let whd = modes.heart_weight_rate_per_s;
        let g = &self.position;
        let mut accel = Vector3::zeros();
        for i in 0..3 {
            let target = modes.reference_m[i] + wh * d.displacement_m[i];
            let v_target = modes.reference_velocity_m_s[i]
                + wh * d.velocity_m_s[i]
                + whd * d.displacement_m[i];
            accel[i] = wh * d.acceleration_m_s2[i]
                + g.kp_per_s2 * (target - p[i])
                + g.kd_per_s * (v_target - v[i]);
        }
        // The contact force eq (6) cancels, on the tissue (s∘F).
        let mut contact = s.component_mul(&state.guard.filtered_force_n);
        let wf = modes.force_weight;
        if wf > 0.0 {
            let o = law.step(
                &mut state.axes[n],
                &AxisInput {
                    x_r_m: s[n] * (p[n] - state.contact_origin_m[n]),
                    v_r_m_s: s[n] * v[n],
                    x_h_m: -s[n] * d.displacement_m[n],
                    v_h_m_s: -s[n] * d.velocity_m_s[n],
                    a_h_m_s2: -s[n] * d.acceleration_m_s2[n],
                    force_n: force[n],
                    force_desired_n: modes.force_command_n,
                },
            );
            accel[n] = (1.0 - wf) * accel[n] + wf * s[n] * o.u_m_s2;
            contact[n] =
                s[n] * ((1.0 - wf) * state.guard.filtered_force_n[n] + wf * o.force_feedforward_n);
        }
        if state.guard.tripped {
            for i in 0..3 {
                let x_r = s[i] * (p[i] - state.contact_origin_m[i]);
                accel[i] = s[i] * state.guard.override_u(&cfg.guard, i, x_r, s[i] * v[i]);
            }
        }
        HybridOutput {
            tau_nm: self.inner.linearised_torque(&os, q, qd, &accel, &contact),
            accel_m_s2: accel,
            modes,
            guard_tripped: state.guard.tripped,
            model_fault: false,
        }
    }
}
