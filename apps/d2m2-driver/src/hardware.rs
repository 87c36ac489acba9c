//! What a D2M2 backend implements, and the simulated backend.

use beatforce_d2m2::Vector5;
use beatforce_heart::HeartSample;
use beatforce_sim::{AxisMetrics, Sensed, Simulation, World};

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
    /// Zero torque, amplifiers off.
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
/// plant over one control period.
pub struct SimBackend<'a> {
    world: World<'a>,
    sensed: Option<Sensed>,
    enabled: bool,
    estopped: bool,
}

impl<'a> SimBackend<'a> {
    /// The world of `sim` with the heart source `heart`, at tick 0.
    pub fn new(sim: &'a Simulation, heart: Option<&'a dyn beatforce_heart::HeartMotion>) -> Self {
        Self {
            world: sim.world(heart),
            sensed: None,
            enabled: false,
            estopped: false,
        }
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
        self.latch();
        self.sensed = None;
        let tau = if self.enabled {
            *tau_nm
        } else {
            Vector5::zeros()
        };
        self.world
            .apply(&tau)
            .map_err(|e| HardwareError::Fault(e.to_string()))
    }
}
