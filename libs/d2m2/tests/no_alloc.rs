//! The per-step functions must not touch the heap: the control loop calls
//! them every 0.7 ms. A counting global allocator (this test binary only)
//! checks it.

use beatforce_d2m2::{D2m2, PostureGains, Vector3, Vector5};

use beatforce_testkit::{CountingAllocator, measured};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// One control step's worth of calls; returns a checksum so nothing is
/// optimised away.
fn control_step(robot: &D2m2, q: &Vector5, qd: &Vector5) -> f64 {
    let zero3 = Vector3::zeros();
    let push = Vector3::new(0.0, 0.0, 1.5);
    let pose = robot.forward_kinematics(q);
    let jacobian = robot.tip_jacobian(q);
    let (tip, tip_velocity) = robot.tip_position_velocity(q, qd);
    let tip_separately = robot.tip_position(q) + robot.tip_velocity(q, qd);
    let bias = robot.tip_bias_acceleration(q, qd);
    let mass = robot.mass_matrix(q);
    let coriolis = robot.coriolis_torque(q, qd);
    let coriolis_matrix = robot.coriolis_matrix(q, qd);
    let gravity = robot.gravity_torque(q);
    let friction = robot.friction_torque(qd);
    let os = match robot.operational_space(q, qd) {
        Ok(os) => os,
        Err(e) => panic!("{e}"),
    };
    let tau0 = robot.posture_torque(q, qd, &PostureGains::default()) + os.gravity_torque;
    let tau = robot.clamp_torque(&os.joint_torque(&(os.p + push), &tau0));
    let qdd = match robot.forward_dynamics(q, qd, &tau, &zero3) {
        Ok(qdd) => qdd,
        Err(e) => panic!("{e}"),
    };
    let tau_back = robot.inverse_dynamics(q, qd, &qdd, &push);
    let energy = robot.kinetic_energy(q, qd) + robot.potential_energy(q);
    pose.position_m.sum()
        + pose.rotation.sum()
        + jacobian.sum()
        + tip.sum()
        + tip_velocity.sum()
        + tip_separately.sum()
        + bias.sum()
        + mass.sum()
        + coriolis.sum()
        + coriolis_matrix.sum()
        + gravity.sum()
        + friction.sum()
        + tau_back.sum()
        + os.tip_acceleration(&push).sum()
        + energy
}

#[test]
fn per_step_functions_do_not_allocate() {
    let robot = match D2m2::default_model() {
        Ok(robot) => robot,
        Err(e) => panic!("{e}"),
    };
    let q = robot.home_rad() + Vector5::new(0.05, -0.1, 0.1, 0.2, -0.1);
    let qd = Vector5::new(0.3, -0.2, 0.5, 1.0, -0.7);
    let mut checksum = control_step(&robot, &q, &qd); // warm-up
    let ((), ops) = measured(|| {
        for k in 0..100 {
            checksum += control_step(&robot, &(q * (1.0 + 1e-3 * f64::from(k))), &qd);
        }
    });
    assert!(checksum.is_finite());
    assert_eq!(ops, 0, "{ops} heap operations in 100 control steps");
}
