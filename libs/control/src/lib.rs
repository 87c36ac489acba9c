//! # beatforce-control: force control on the beating heart
//!
//! The control laws of Liu et al. Section III and beatforce's own, as pure
//! step functions over caller-owned state: the code the force-controller
//! process runs every 0.7 ms and the offline simulator runs in lockstep.
//!
//! * [`law`]: the auxiliary control `u` per axis — the paper's eq (16)
//!   (`paper`) and eq (11) with a filtered force derivative (`paper-eq11`),
//!   two baselines (`elastic`: an elastic model `F = k·x` with motion
//!   feed-forward as in Yuen et al. 2010; `pi`: PI force control without
//!   heart-motion feed-forward), and **`kb-dob`**, the law the product ships.
//! * [`gains`]: `a1`, `a2`, the stability condition and critical damping.
//! * [`controller`]: three axes, the force guard and the feedback
//!   linearisation of the D2M2 (eq 6/17) with null-space posture control.
//! * [`guard`]: the law-independent force limit.
//! * [`modes`]: the console's mode machine (Free, Approach, Contact,
//!   Retract, Hold, Fault) with C¹ blends of every transition.
//! * [`hybrid`]: the blended position / contact-force controller the
//!   console drives: PD position control tangentially (and along the normal
//!   outside Contact), the force law along the normal in Contact, bumpless
//!   entry, the same linearisation and guard as [`controller`].
//! * [`analysis`]: the linearised closed loop and its eigenvalues.
//!
//! ## kb-dob: why it is unbiased, and why it is stable
//!
//! Eq (16) replaces the measured `Ḟ` of eq (11) by the model's
//! `(γ̂x + β̂ẋ − F)/α̂` (eq 15). When the model is wrong that replacement is
//! wrong by `w = Ḟ − (γ̂x + β̂ẋ − F)/α̂`, which at rest is
//! `w = (F − γ̂x)/α̂ ≠ 0`, and the loop settles where the error in eq (11)
//! balances it: `F = a1·F_d / (a1 − a2·(1 − γ̂/γ)/α̂)`, 3.44 N instead of
//! 4 N in the paper's robustness case ([`analysis::paper_steady_state_force_n`]).
//!
//! kb-dob estimates that error instead of ignoring it. A Luenberger
//! observer of the Kelvin-Boltzmann force with `w` as a constant
//! disturbance state,
//!
//! ```text
//! dF̂/dt = (γ̂x + β̂ẋ − F̂)/α̂ + ŵ + l1·(F_m − F̂)
//! dŵ/dt = l2·(F_m − F̂),        l1 = 2ωo − 1/α̂,  l2 = ωo²
//! ```
//!
//! has error dynamics `s² + 2ωo·s + ωo²` when the model is right, and is fed
//! by the noisy measurement `F_m` only through the gains `l1`, `l2` (a
//! second-order low-pass of bandwidth ωo = 60 rad/s by default). The law is
//! eq (11) on its outputs:
//!
//! ```text
//! u = −ẍ_h − (γ̂/β̂)ẋ − (a1/β̂)(F̂ − F_d) − (a2/β̂)·[(γ̂x + β̂ẋ − F̂)/α̂ + ŵ]
//! ```
//!
//! so no measured `Ḟ` is differentiated (eq 16's advantage is kept), and the
//! linearisation (eq 6) cancels `F̂` rather than the noisy `F_m`. **No bias:**
//! at any equilibrium `Ḟ̂ = 0` and `ŵ̇ = 0` give `F̂ = F_m` (the integral action
//! hidden in `ŵ`), the bracket vanishes and `u = 0` requires `F̂ = F_d`, so
//! `F = F_d` whatever `(γ̂, β̂, α̂)`. **Stability:** with exact feedback
//! linearisation and the heart motion known, the laws cancel `ẍ_h` and the
//! axis is linear in `(x, ẋ, F, F̂, ŵ)`; [`analysis::closed_loop_matrix`]
//! builds its matrix and [`analysis::worst_over_box`] scans the model over
//! `±50 %` of each parameter (11 points per axis, corners included). On the
//! paper's tissue and on a stiffer, faster one (γ×3, β×0.4, α×0.35) every
//! point is stable (spectral abscissa below −1/s: tested), while eq (16)
//! diverges on the second tissue when every parameter is under-estimated.
//! **Limits** (tested): it is not unconditionally robust — ten times the
//! paper's a1 with its a2 (a1 = 300, a2 = 1, a lightly damped force loop)
//! goes unstable inside the box, the
//! anti-windup bound on `ŵ` caps the model error it can absorb, and the
//! argument assumes the feedback linearisation is exact and the heart motion
//! known; the simulator checks what sampling, the robot's full dynamics,
//! noise and estimated heart motion do to it.
//!
//! ## Invariants
//! - SI units (m, s, N, rad); axis coordinates as in the paper (`x_r` into
//!   the tissue, `x_h` towards the tool, `F` pushing the tool out).
//! - Controllers and laws hold parameters only; state is a `Copy` value the
//!   caller owns; `step` never allocates, locks or does I/O.
//! - The force guard overrides every law above its limit.
//!
//! ## Example
//! ```
//! use beatforce_control::{AxisInput, AxisLaw, AxisState, LawKind, LawSettings};
//! use beatforce_tissue::KelvinBoltzmannParams;
//!
//! let law = AxisLaw::new(LawKind::KbDob, LawSettings::new(KelvinBoltzmannParams::PAPER_MISMATCHED_MODEL), 0.7e-3)?;
//! let mut state = AxisState::default();
//! let out = law.step(&mut state, &AxisInput { force_desired_n: 4.0, ..Default::default() });
//! assert!(out.u_m_s2 > 0.0, "no force yet: push into the tissue");
//! # Ok::<(), beatforce_control::ControlError>(())
//! ```

pub mod analysis;
pub mod controller;
pub mod gains;
pub mod gate;
pub mod guard;
pub mod hybrid;
pub mod law;
pub mod modes;

pub use controller::{
    ControllerConfig, ControllerInput, ControllerOutput, ControllerState, ForceController,
    HeartInput,
};
pub use gains::ForceGains;
pub use gate::FeedForwardGate;
pub use guard::{GuardSettings, GuardState};
pub use hybrid::{
    HybridConfig, HybridController, HybridInput, HybridOutput, HybridState, PositionGains,
};
pub use law::{AxisInput, AxisLaw, AxisOutput, AxisState, LawKind, LawSettings};
pub use modes::{
    Mode, ModeConfig, ModeConfigError, ModeInputs, ModeMachine, ModeOutput, ModeRequest, ModeState,
};

/// Why a controller cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A gain or setting out of range.
    #[error("{name} = {value} is out of range {range}")]
    Gain {
        /// Setting name.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// Allowed range.
        range: &'static str,
    },
    /// The controller's model is unusable.
    #[error("controller model: {0}")]
    Model(String),
    /// The mode machine's settings are unusable.
    #[error("{0}")]
    Modes(#[from] ModeConfigError),
}
