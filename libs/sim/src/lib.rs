//! # beatforce-sim: the closed loop, offline
//!
//! The D2M2's joint-space dynamics (RK4 at a finer step than the
//! controller) in contact with Kelvin-Boltzmann tissue per Cartesian axis
//! (non-coupled, as in the paper; unilateral along the surface normal) on
//! the moving heart surface; a force sensor with noise, bias and
//! quantisation; the controller of `beatforce-control` at its own period
//! with zero-order hold; torque limits. Scenarios are TOML
//! (`config/scenarios/`), and a run reports the paper's per-axis metrics.
//!
//! ## Invariants
//! - Deterministic for a scenario and seed: the same inputs give
//!   bit-identical results (ChaCha8 noise).
//! - The controller is `beatforce_control::ForceController`, the same code
//!   the force-controller process runs.
//! - No I/O, no clocks: the caller reads files and passes the heart source.
//! - The metrics use the *true* contact force, not the measurement.
//!
//! ## Console-driven runs
//!
//! A scenario with a `[console]` table (`config/scenarios/console-contact.toml`)
//! runs the surgeon's timeline ([`console`], the same model and TOML format
//! as the `console` process, which re-exports it) in process against
//! `beatforce_control::HybridController` instead of the force controller on
//! the `[command]`. Decisions: the surface starts `surface_gap_m` below the
//! tool along the normal (the plant's contact origin moves, the robot still
//! starts at home); `tissue.tangential = "free"` removes the tissue along
//! the other axes (the tool slides on the surface); the contact origin the
//! force law uses is latched by the controller at contact detection, not
//! given; the run reports [`ContactMetrics`] from the true force and tip
//! (`RunResult::contact`), with Contact's entry counted as a force change
//! that starts after the entry blend.
//!
//! ## Example
//! ```
//! use beatforce_sim::{RunOptions, Scenario, Simulation};
//! let text = include_str!("../../../config/scenarios/paper-fig6.toml");
//! let mut scenario = Scenario::from_toml(text, "paper-fig6.toml").unwrap();
//! scenario.duration_s = 2.0; // the 4 N step only
//! let robot = beatforce_d2m2::D2m2::default_model().unwrap();
//! let result = Simulation::new(&scenario, &robot).unwrap().run(None, &RunOptions::default());
//! let last = result.trace.last().unwrap();
//! assert!((last.force_n[2] - 4.0).abs() < 0.05);
//! ```

pub mod console;
pub mod contact_meter;
pub mod heart_profile;
pub mod plant;
pub mod reduced;
pub mod run;
pub mod scenario;

pub use contact_meter::{ContactMeter, ContactMetrics};
pub use heart_profile::HeartProfile;
pub use plant::{Contact, Plant, PlantState};
pub use run::{
    AxisMetrics, EstimatedHeart, RunOptions, RunResult, Sensed, SimError, Simulation, TracePoint,
    World, build_controller, build_hybrid_controller, console_hybrid_input, console_timeline,
    contact_origin_m, estimate_input, tick_ns, tick_time_s, tracking_emulation,
};
pub use scenario::{Console, Scenario, ScenarioError};
