//! The 3D force controller: three axis laws, the force guard, and the
//! feedback linearisation of the D2M2 (eq 6 / eq 17) with null-space posture
//! control of the two redundant joints.
//!
//! Frames: the controller works on three Cartesian axes of the robot's base
//! frame. `into_tissue[i]` (±1) is the direction of axis `i` that pushes
//! into the tissue. With `p` the tip, `p_c` the tip at first contact and `d`
//! the heart surface's displacement since then (base frame),
//!
//! ```text
//! x_r,i = s_i·(p_i − p_c,i)     tool displacement into the tissue
//! x_h,i = −s_i·d_i              heart displacement towards the tool
//! F_e,i = −s_i·f_i              contact force from the sensor's f (force ON the tip)
//! ```
//!
//! and the commanded tip acceleration is `ẍ_i = s_i·u_i`. Feedback
//! linearisation (eq 6) then asks for the task force
//! `F_a = Λ̂·ẍ + μ̂ + p̂ − f̂`, where `f̂` is the law's contact force (the
//! measurement, or the observer's estimate for kb-dob), and the joints get
//! `τ = Jᵀ·F_a + Nᵀ·(τ_posture + ĝ) + τ̂_friction`.

use crate::ControlError;
use crate::guard::{GuardSettings, GuardState};
use crate::law::{AxisInput, AxisLaw, AxisOutput, AxisState};
use beatforce_d2m2::{D2m2, PostureGains, Vector3, Vector5};

/// Fixed settings of the controller.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig {
    /// One law per Cartesian axis (x, y, z of the base frame).
    pub laws: [AxisLaw; 3],
    /// ±1 per axis: the direction that pushes into the tissue.
    pub into_tissue: [f64; 3],
    /// The force guard.
    pub guard: GuardSettings,
    /// Null-space posture gains.
    pub posture: PostureGains,
    /// Whether to compensate the model's joint friction.
    pub compensate_friction: bool,
}

/// The 3D controller: the robot model it believes and its settings. It holds
/// no state.
#[derive(Clone, Debug)]
pub struct ForceController {
    robot: D2m2,
    config: ControllerConfig,
}

/// What the controller carries between ticks. Start from
/// [`ForceController::initial_state`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControllerState {
    /// Each axis law's state.
    pub axes: [AxisState; 3],
    /// The force guard's state.
    pub guard: GuardState,
}

/// The heart point's motion as the controller knows it (an estimate),
/// base frame, relative to its position at first contact.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HeartInput {
    /// Displacement since first contact, m.
    pub displacement_m: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity_m_s: Vector3<f64>,
    /// Acceleration, m/s².
    pub acceleration_m_s2: Vector3<f64>,
}

/// One tick's inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerInput {
    /// Measured joint positions, rad.
    pub q_rad: Vector5,
    /// Measured joint velocities, rad/s.
    pub qd_rad_s: Vector5,
    /// Measured force on the tip (what the sensor reads), N, base frame.
    pub tip_force_n: Vector3<f64>,
    /// Heart motion.
    pub heart: HeartInput,
    /// Tip position at first contact, m, base frame.
    pub contact_origin_m: Vector3<f64>,
    /// Desired contact force per axis, N (positive pushes into the tissue).
    pub force_desired_n: Vector3<f64>,
}

/// One tick's outputs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControllerOutput {
    /// Joint torque command, N·m (not yet clamped to the torque limits).
    pub tau_nm: Vector5,
    /// The auxiliary control per axis, m/s² (axis coordinates).
    pub u_m_s2: Vector3<f64>,
    /// The contact force the linearisation cancelled per axis, N.
    pub force_used_n: Vector3<f64>,
    /// Tool displacement into the tissue per axis, m.
    pub x_r_m: Vector3<f64>,
    /// The guard has tripped.
    pub guard_tripped: bool,
    /// The operational-space model failed (singularity): the output is the
    /// safe hold (gravity compensation and joint damping).
    pub model_fault: bool,
}

impl ForceController {
    /// A controller on the robot model `robot` (the controller's estimate).
    pub fn new(robot: D2m2, config: ControllerConfig) -> Result<Self, ControlError> {
        for s in config.into_tissue {
            if s != 1.0 && s != -1.0 {
                return Err(ControlError::Gain {
                    name: "into_tissue",
                    value: s,
                    range: "{-1, 1}",
                });
            }
        }
        config.guard.validated()?;
        let period = config.laws[0].period_s();
        if config.laws.iter().any(|l| l.period_s() != period) {
            return Err(ControlError::Model(
                "all axis laws must share one period".into(),
            ));
        }
        Ok(Self { robot, config })
    }

    /// The state of the first tick.
    pub fn initial_state(&self) -> ControllerState {
        ControllerState::default()
    }

    /// The settings.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The control period, s.
    pub fn period_s(&self) -> f64 {
        self.config.laws[0].period_s()
    }

    /// The robot model the controller believes.
    pub fn robot(&self) -> &D2m2 {
        &self.robot
    }

    /// One tick: `τ[n]` from the state and the inputs at `t_n`; the state
    /// advances to `t_{n+1}`. Allocation-free.
    pub fn step(&self, state: &mut ControllerState, input: &ControllerInput) -> ControllerOutput {
        let robot = &self.robot;
        let cfg = &self.config;
        let q = &input.q_rad;
        let qd = &input.qd_rad_s;
        let os = match robot.operational_space(q, qd) {
            Ok(os) => os,
            Err(_) => return self.safe_hold(q, qd),
        };
        let s = Vector3::from(cfg.into_tissue);
        let x_r = s.component_mul(&(os.tip_position - input.contact_origin_m));
        let v_r = s.component_mul(&os.tip_velocity);
        let force = -s.component_mul(&input.tip_force_n);
        state.guard.observe(&cfg.guard, &force, self.period_s());

        let mut out = ControllerOutput {
            x_r_m: x_r,
            ..Default::default()
        };
        for i in 0..3 {
            let axis_in = AxisInput {
                x_r_m: x_r[i],
                v_r_m_s: v_r[i],
                x_h_m: -s[i] * input.heart.displacement_m[i],
                v_h_m_s: -s[i] * input.heart.velocity_m_s[i],
                a_h_m_s2: -s[i] * input.heart.acceleration_m_s2[i],
                force_n: force[i],
                force_desired_n: input.force_desired_n[i],
            };
            let AxisOutput {
                u_m_s2,
                force_feedforward_n,
            } = cfg.laws[i].step(&mut state.axes[i], &axis_in);
            let (u, f_used) = if state.guard.tripped {
                (
                    state.guard.override_u(&cfg.guard, i, x_r[i], v_r[i]),
                    force[i],
                )
            } else {
                (u_m_s2, force_feedforward_n)
            };
            out.u_m_s2[i] = u;
            out.force_used_n[i] = f_used;
        }
        out.guard_tripped = state.guard.tripped;

        // Eq (6): F_a = Λ̂ẍ + μ̂ + p̂ + F̂_e, with F̂_e = s∘F (force ON the tissue).
        let accel = s.component_mul(&out.u_m_s2);
        let contact = s.component_mul(&out.force_used_n);
        out.tau_nm = self.linearised_torque(&os, q, qd, &accel, &contact);
        out
    }

    /// Eq (6) and the null space: the joint torque giving the tip the
    /// acceleration `accel` (base frame) against the contact force on the
    /// tissue `contact_n` (base frame), with posture control and gravity in
    /// the null space and the friction model. Shared with
    /// [`crate::hybrid::HybridController`].
    pub(crate) fn linearised_torque(
        &self,
        os: &beatforce_d2m2::OperationalSpace,
        q: &Vector5,
        qd: &Vector5,
        accel: &Vector3<f64>,
        contact_n: &Vector3<f64>,
    ) -> Vector5 {
        let cfg = &self.config;
        let f_task = os.lambda * accel + os.mu + os.p + contact_n;
        let tau_null = self.robot.posture_torque(q, qd, &cfg.posture) + os.gravity_torque;
        let mut tau = os.joint_torque(&f_task, &tau_null);
        if cfg.compensate_friction {
            tau += self.robot.friction_torque(qd);
        }
        tau
    }

    /// Gravity compensation plus joint damping: what the controller commands
    /// when its model cannot be evaluated.
    pub(crate) fn safe_hold(&self, q: &Vector5, qd: &Vector5) -> ControllerOutput {
        let damping = self.config.posture.damping_nm_s_per_rad.component_mul(qd);
        let tau = if q.iter().chain(qd.iter()).all(|v| v.is_finite()) {
            self.robot.gravity_torque(q) - damping
        } else {
            Vector5::zeros()
        };
        ControllerOutput {
            tau_nm: tau,
            model_fault: true,
            ..Default::default()
        }
    }
}
