//! The plant: the D2M2's joint-space dynamics in contact with Kelvin-Boltzmann
//! tissue on the moving heart surface.
//!
//! Over one control period the joint torque is held (zero-order hold) and the
//! period is split into `substeps`. In each substep the robot's state
//! `(q, q̇)` is integrated with classical RK4; in every RK4 stage the contact
//! force is the tissue's output equation at that stage's deformation with the
//! tissue's internal state frozen at the substep start, and after the
//! substep the tissue state advances with its exact ramp discretisation
//! (the `TissueModel` of `beatforce-tissue`, discretised for the substep).
//!
//! Contact, per Cartesian axis `i` (non-coupled, as in the paper): the
//! deformation is `x_i = s_i·(p − p_c − d(t))_i` with `p` the tip, `p_c` the
//! tip at first contact, `d` the heart surface's displacement and `s_i` the
//! direction into the tissue. Along the unilateral axis (the surface normal)
//! the tissue pushes but never pulls: where the Kelvin-Boltzmann output
//! `F = z + (β/α)·x` would be negative the tool has left the surface, the
//! contact force is zero, and the free tissue recovers on its own — with no
//! force on it, `γ·x_s + β·ẋ_s = 0`, so its internal force decays as
//! `z ← z·e^(−h·γ/β)` and the free surface sits at `x_s = −α·z/β`. Contact
//! resumes exactly when the tool is deeper than that surface (`F > 0`).

use beatforce_d2m2::{D2m2, D2m2Error, Vector3, Vector5};
use beatforce_heart::{HeartMotion, HeartSample};
use beatforce_tissue::{
    Deformation, KelvinBoltzmann, KelvinBoltzmannParams, ParamError, TissueModel,
};

/// The plant's state at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantState {
    /// Time, s.
    pub t_s: f64,
    /// Joint positions, rad.
    pub q_rad: Vector5,
    /// Joint velocities, rad/s.
    pub qd_rad_s: Vector5,
    /// The tissue's internal force per axis (`TissueModel::State`), N.
    pub tissue: [f64; 3],
}

/// The plant: the true robot, the true tissue, the contact geometry.
#[derive(Clone, Debug)]
pub struct Plant {
    robot: D2m2,
    tissue: [KelvinBoltzmann; 3],
    into_tissue: Vector3<f64>,
    unilateral: [bool; 3],
    /// Per axis: no tissue at all (the tool slides freely).
    free: [bool; 3],
    contact_origin_m: Vector3<f64>,
    substeps: usize,
    sub_period_s: f64,
    /// Per axis, e^(−h·γ/β): the free tissue's recovery over a substep.
    free_decay: [f64; 3],
}

/// Where the tip is and what the tissue does to it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Contact {
    /// Tip position, m.
    pub tip_m: Vector3<f64>,
    /// Deformation per axis, m.
    pub deformation_m: Vector3<f64>,
    /// Its rate, m/s.
    pub deformation_rate_m_s: Vector3<f64>,
    /// Per axis: the tool touches the tissue (always true on bilateral axes).
    pub touching: [bool; 3],
    /// Contact force per axis (positive pushes the tool out), N.
    pub force_n: Vector3<f64>,
    /// The same force as a vector on the tip, base frame, N.
    pub tip_force_n: Vector3<f64>,
}

impl Plant {
    /// A plant stepped at `control_period_s / substeps`.
    pub fn new(
        robot: D2m2,
        tissue: [KelvinBoltzmannParams; 3],
        into_tissue: [f64; 3],
        unilateral: [bool; 3],
        contact_origin_m: Vector3<f64>,
        control_period_s: f64,
        substeps: usize,
    ) -> Result<Self, ParamError> {
        let substeps = substeps.max(1);
        let sub_period_s = control_period_s / substeps as f64;
        let mk = |p| KelvinBoltzmann::new(p, sub_period_s);
        let free_decay = tissue.map(|p| (-sub_period_s * p.gamma_n_per_m / p.beta_n_s_per_m).exp());
        Ok(Self {
            free_decay,
            robot,
            tissue: [mk(tissue[0])?, mk(tissue[1])?, mk(tissue[2])?],
            into_tissue: Vector3::from(into_tissue),
            unilateral,
            free: [false; 3],
            contact_origin_m,
            substeps,
            sub_period_s,
        })
    }

    /// The same plant with no tissue force on the axes marked `free` (the
    /// tool slides on the surface along them).
    pub fn with_free_axes(mut self, free: [bool; 3]) -> Self {
        self.free = free;
        self
    }

    /// The surface point at rest (the tip where contact begins), m.
    pub fn contact_origin_m(&self) -> Vector3<f64> {
        self.contact_origin_m
    }

    /// The true robot.
    pub fn robot(&self) -> &D2m2 {
        &self.robot
    }

    /// The state at rest: the tip at the contact point, unloaded tissue.
    pub fn initial_state(&self, q_rad: Vector5) -> PlantState {
        PlantState {
            t_s: 0.0,
            q_rad,
            qd_rad_s: Vector5::zeros(),
            tissue: [0.0; 3],
        }
    }

    /// The contact at the robot state `(q, q̇)` and heart motion `heart`,
    /// with the tissue state `tissue`.
    pub fn contact(
        &self,
        q: &Vector5,
        qd: &Vector5,
        heart: &HeartSample,
        tissue: &[f64; 3],
    ) -> Contact {
        let (tip, tip_v) = self.robot.tip_position_velocity(q, qd);
        let s = &self.into_tissue;
        let x = s.component_mul(&(tip - self.contact_origin_m - heart.position_m));
        let xd = s.component_mul(&(tip_v - heart.velocity_m_s));
        let mut force = Vector3::zeros();
        let mut touching = [true; 3];
        for i in 0..3 {
            let f = self.tissue[i].force_n(&tissue[i], Deformation::new(x[i], xd[i]));
            touching[i] = !self.free[i] && (!self.unilateral[i] || f > 0.0);
            force[i] = if touching[i] { f } else { 0.0 };
        }
        Contact {
            tip_m: tip,
            deformation_m: x,
            deformation_rate_m_s: xd,
            touching,
            force_n: force,
            tip_force_n: -s.component_mul(&force),
        }
    }

    /// Advances `state` over one control period under the held torque
    /// `tau_nm` (clamped to the robot's limits) and the heart motion.
    pub fn advance(
        &self,
        state: &mut PlantState,
        tau_nm: &Vector5,
        heart: &dyn HeartMotion,
    ) -> Result<(), D2m2Error> {
        let tau = self.robot.clamp_torque(tau_nm);
        let h = self.sub_period_s;
        // The heart at the substep's start, middle and end: each RK4 stage
        // time once, and each substep's end is the next one's start.
        let mut heart_start = heart.sample(state.t_s);
        for _ in 0..self.substeps {
            let t0 = state.t_s;
            let z = state.tissue;
            let heart_mid = heart.sample(t0 + h / 2.0);
            let heart_end = heart.sample(t0 + h);
            let accel =
                |hs: &HeartSample, q: &Vector5, qd: &Vector5| -> Result<Vector5, D2m2Error> {
                    let c = self.contact(q, qd, hs, &z);
                    self.robot.forward_dynamics(q, qd, &tau, &c.tip_force_n)
                };
            let (q, qd) = (state.q_rad, state.qd_rad_s);
            let c0 = self.contact(&q, &qd, &heart_start, &z);
            let k1v = self
                .robot
                .forward_dynamics(&q, &qd, &tau, &c0.tip_force_n)?;
            let k1q = qd;
            let q2 = q + k1q * (h / 2.0);
            let qd2 = qd + k1v * (h / 2.0);
            let k2v = accel(&heart_mid, &q2, &qd2)?;
            let q3 = q + qd2 * (h / 2.0);
            let qd3 = qd + k2v * (h / 2.0);
            let k3v = accel(&heart_mid, &q3, &qd3)?;
            let q4 = q + qd3 * h;
            let qd4 = qd + k3v * h;
            let k4v = accel(&heart_end, &q4, &qd4)?;
            state.q_rad = q + (k1q + qd2 * 2.0 + qd3 * 2.0 + qd4) * (h / 6.0);
            state.qd_rad_s = qd + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
            heart_start = heart_end;

            // The tissue over the substep, on the deformation ramp at its start.
            for i in 0..3 {
                if c0.touching[i] {
                    let d = Deformation::new(c0.deformation_m[i], c0.deformation_rate_m_s[i]);
                    self.tissue[i].advance(&mut state.tissue[i], d);
                } else {
                    state.tissue[i] *= self.free_decay[i];
                }
            }
            state.t_s = t0 + h;
        }
        Ok(())
    }

    /// Advances `state` over one control period with every joint held by
    /// its power-off brake (the robot disabled): the joints do not move
    /// (`q` kept, `q̇ = 0`), the heart moves under the still tool, and the
    /// tissue's state follows the deformation that motion imposes. An
    /// idealisation of spring-applied brakes that hold within one period and
    /// never slip (see `d2m2-driver`'s hardware docs).
    pub fn advance_braked(&self, state: &mut PlantState, heart: &dyn HeartMotion) {
        let h = self.sub_period_s;
        state.qd_rad_s = Vector5::zeros();
        for _ in 0..self.substeps {
            let c = self.contact(
                &state.q_rad,
                &state.qd_rad_s,
                &heart.sample(state.t_s),
                &state.tissue,
            );
            for i in 0..3 {
                if c.touching[i] {
                    let d = Deformation::new(c.deformation_m[i], c.deformation_rate_m_s[i]);
                    self.tissue[i].advance(&mut state.tissue[i], d);
                } else {
                    state.tissue[i] *= self.free_decay[i];
                }
            }
            state.t_s += h;
        }
    }
}
