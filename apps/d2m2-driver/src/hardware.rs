//! What a D2M2 backend implements, and the simulated backend.

use beatforce_d2m2::Vector5;
use beatforce_heart::HeartSample;
use beatforce_ipc::ControllerState;
use beatforce_sim::{AxisMetrics, ContactMeter, ContactMetrics, Sensed, Simulation, World};

/// Why the hardware refused or failed.
#[derive(Debug, Clone, PartialEq)]
pub enum HardwareError {
    /// The plant (or, on the real robot, the amplifiers) failed.
    Fault(String),
}

impl core::fmt::Display for HardwareError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            HardwareError::Fault(why) => write!(f, "hardware fault: {why}"),
        }
    }
}

impl std::error::Error for HardwareError {}

/// The D2M2 as the driver sees it, one servo cycle at a time: read the
/// encoders and the force sensor, write the joint torques (held until the
/// next write). A real backend talks to the amplifiers; [`SimBackend`] is
/// the simulator's world.
pub trait HardwareInterface {
    /// Powers the amplifiers; torques written before are ignored.
    fn enable(&mut self) -> Result<(), HardwareError>;
    /// Zero torque, amplifiers off, power-off brakes engaged (a direct-drive
    /// arm without its amplifiers would otherwise fall onto the tissue
    /// under its own weight).
    fn disable(&mut self);
    /// Emergency stop: zero torque at once, and from then on until restart.
    fn estop(&mut self);
    /// Joint positions (rad) and velocities (rad/s) of this cycle.
    fn read_encoders(&mut self) -> Result<(Vector5, Vector5), HardwareError>;
    /// The force sensor's reading on the tip, base frame, N.
    fn read_force_sensor(&mut self) -> Result<[f64; 3], HardwareError>;
    /// Joint torques for this cycle, N·m (clamped to the limits), held over
    /// the period; ends the cycle.
    fn write_torques(&mut self, tau_nm: &Vector5) -> Result<(), HardwareError>;
    /// The gravity torque at `q`, N·m, from the backend's own model: the
    /// safe hold compensates it, so that a robot whose commands stopped does
    /// not sag onto the tissue under its own weight.
    fn gravity_torque(&self, q_rad: &Vector5) -> Vector5;
}

/// The simulated D2M2: the plant, the force sensor and the heart's ground
/// truth of a scenario ([`beatforce_sim::World`]); a write advances the
/// plant over one control period. Disabled (or emergency-stopped), the
/// amplifiers are off and the simulated power-off brakes hold every joint
/// (`World::apply_braked`: the joints stop within the period and never
/// slip, an idealisation); the heart keeps moving under the still tool, so
/// the contact force then varies by the tissue's response to the heart's
/// excursion only.
pub struct SimBackend<'a> {
    world: World<'a>,
    sensed: Option<Sensed>,
    enabled: bool,
    estopped: bool,
    task: Option<TaskMeter>,
}

/// A console scenario's task metrics from the plant's truth: the truth of
/// the last [`TaskMeter::RING`] ticks waits for the controller state
/// answering it (`controller/operating_state` arrives after the tick).
struct TaskMeter {
    meter: ContactMeter,
    ring: Box<[Option<TickTruth>]>,
    /// Controller states whose tick had left the ring or never was.
    unmatched: u64,
}

impl TaskMeter {
    const RING: usize = 1024;
}

/// The truth of one tick: the tick, its time (s), the true normal force
/// (N), the tip relative to the true heart point (m).
type TickTruth = (u64, f64, f64, [f64; 3]);

impl<'a> SimBackend<'a> {
    /// The world of `sim` with the heart source `heart`, at tick 0.
    pub fn new(sim: &'a Simulation, heart: Option<&'a dyn beatforce_heart::HeartMotion>) -> Self {
        Self {
            world: sim.world(heart),
            sensed: None,
            enabled: false,
            estopped: false,
            task: sim.contact_meter().map(|meter| TaskMeter {
                meter,
                ring: vec![None; TaskMeter::RING].into_boxed_slice(),
                unmatched: 0,
            }),
        }
    }

    /// Feeds the controller state of a past tick to the console task's
    /// metrics (no-op without a `[console]` scenario).
    pub fn observe_controller(&mut self, state: &ControllerState) {
        let Some(task) = self.task.as_mut() else {
            return;
        };
        let step = state.answers_step;
        match (task.ring[step as usize % TaskMeter::RING], state.mode()) {
            (Some((n, t_s, force_n, tip_rel_m)), Some(mode)) if n == step => {
                let mode = beatforce_app::machine_mode(mode);
                let axis = task.meter.normal_axis();
                task.meter.observe_mode(
                    t_s,
                    mode,
                    state.requested_force_n[axis],
                    force_n,
                    tip_rel_m,
                    state.setpoint_m,
                );
            }
            _ => task.unmatched += 1,
        }
    }

    /// The console task's metrics so far and the controller states that
    /// matched no tick (`None` without a `[console]` scenario).
    pub fn task_metrics(&self) -> Option<(ContactMetrics, u64)> {
        self.task
            .as_ref()
            .map(|t| (t.meter.clone().finish(), t.unmatched))
    }

    /// Ticks the scenario asks for.
    pub fn steps(&self) -> usize {
        self.world.steps()
    }

    /// Ticks completed.
    pub fn tick(&self) -> usize {
        self.world.tick()
    }

    /// The true heart motion of this cycle (simulation only: the real
    /// robot has no ground truth).
    pub fn heart_truth(&mut self) -> HeartSample {
        self.latch().heart
    }

    /// The metrics of the true contact force so far.
    pub fn metrics(&self) -> [AxisMetrics; 3] {
        self.world.metrics()
    }

    /// This cycle's measurement, taken once (one draw of the sensor noise).
    fn latch(&mut self) -> Sensed {
        match self.sensed {
            Some(s) => s,
            None => {
                let s = self.world.sense();
                self.sensed = Some(s);
                s
            }
        }
    }
}

impl HardwareInterface for SimBackend<'_> {
    fn enable(&mut self) -> Result<(), HardwareError> {
        if self.estopped {
            return Err(HardwareError::Fault("emergency stop is latched".into()));
        }
        self.enabled = true;
        Ok(())
    }

    fn disable(&mut self) {
        self.enabled = false;
    }

    fn estop(&mut self) {
        self.estopped = true;
        self.enabled = false;
    }

    fn read_encoders(&mut self) -> Result<(Vector5, Vector5), HardwareError> {
        let s = self.latch();
        Ok((s.q_rad, s.qd_rad_s))
    }

    fn read_force_sensor(&mut self) -> Result<[f64; 3], HardwareError> {
        Ok(self.latch().measured_n.into())
    }

    fn gravity_torque(&self, q_rad: &Vector5) -> Vector5 {
        self.world.plant().robot().gravity_torque(q_rad)
    }

    fn write_torques(&mut self, tau_nm: &Vector5) -> Result<(), HardwareError> {
        // The cycle is sensed exactly once, even if nobody read it.
        let s = self.latch();
        self.sensed = None;
        let enabled = self.enabled && !self.estopped;
        let tau = if enabled { *tau_nm } else { Vector5::zeros() };
        if let Some(task) = self.task.as_mut() {
            let axis = task.meter.normal_axis();
            let f = s.contact.force_n[axis];
            task.meter
                .observe_plant(f, &self.world.plant().robot().clamp_torque(&tau));
            task.ring[s.n % TaskMeter::RING] = Some((
                s.n as u64,
                s.t_s,
                f,
                (s.contact.tip_m - s.heart.position_m).into(),
            ));
        }
        if enabled {
            self.world
                .apply(&tau)
                .map_err(|e| HardwareError::Fault(e.to_string()))
        } else {
            self.world.apply_braked();
            Ok(())
        }
    }
}
