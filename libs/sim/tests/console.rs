//! The console-driven run: the blended controller on the simulated plant.

use beatforce_control::{HybridInput, Mode, ModeRequest};
use beatforce_d2m2::{D2m2, Vector3};
use beatforce_sim::{RunOptions, Scenario, Simulation, build_hybrid_controller, contact_origin_m};

fn scenario() -> Scenario {
    Scenario::bundled("console-contact").unwrap().unwrap()
}

#[test]
fn free_mode_tracks_a_setpoint_step() {
    // 10 mm along x and 5 mm up at t = 0.2 s; still heart.
    let sc = scenario();
    let robot = D2m2::default_model().unwrap();
    let sim = Simulation::new(&sc, &robot).unwrap();
    let hybrid = build_hybrid_controller(&sc, &robot).unwrap();
    let mut st = hybrid.initial_state();
    let mut world = sim.world(None);
    let origin = contact_origin_m(&robot);
    let goal = origin + Vector3::new(0.01, 0.0, 0.005);
    let mut worst_after = 0.0f64;
    for n in 0..1430 {
        let s = world.sense();
        let sp = if s.t_s < 0.2 { origin } else { goal };
        let out = hybrid.step(
            &mut st,
            &HybridInput {
                q_rad: s.q_rad,
                qd_rad_s: s.qd_rad_s,
                tip_force_n: s.measured_n,
                heart: Default::default(),
                request: ModeRequest::Position,
                deadman: true,
                clutch: false,
                tip_setpoint_m: sp,
                desired_force_n: 0.0,
                console_stale: false,
                input_stale: false,
                heart_lost: false,
            },
        );
        assert_eq!(out.modes.mode, Mode::Free, "tick {n}");
        if s.t_s >= 0.7 {
            worst_after = worst_after.max((s.contact.tip_m - goal).norm());
        }
        world.apply(&out.tau_nm).unwrap();
    }
    // Settled within 0.5 s of the step (the reference's speed and
    // acceleration limits, 50 mm/s and 0.5 m/s², take ~0.25 s).
    assert!(worst_after < 1e-3, "{worst_after} m from the setpoint");
}

#[test]
fn the_contact_task_is_continuous_and_meets_its_targets() {
    // Still heart (the synthetic and in vivo runs are reported by
    // `beatforce simulate`); the shipped script end to end.
    let mut sc = scenario();
    sc.heart.source = "none".into();
    let robot = D2m2::default_model().unwrap();
    let sim = Simulation::new(&sc, &robot).unwrap();
    let r = sim.run(None, &RunOptions { trace_every: 0 });
    assert!(r.stopped.is_none() && r.guard_tripped_at_s.is_none());
    let c = r.contact.expect("a console run reports contact metrics");
    let modes: Vec<Mode> = c.transitions.iter().map(|(_, m)| *m).collect();
    assert_eq!(
        modes,
        [
            Mode::Free,
            Mode::Approach,
            Mode::Contact,
            Mode::Retract,
            Mode::Free
        ]
    );
    // The bound: the largest per-tick change of any joint torque over the
    // whole Free → Approach → Contact → Retract → Free sequence, with
    // ±1.2 N sensor noise, stays below 0.3 N·m (measured 0.12 N·m).
    assert!(c.max_torque_step_nm < 0.3, "{}", c.max_torque_step_nm);
    assert!(c.normal_force_rms_n < 0.1, "{}", c.normal_force_rms_n);
    assert!(
        c.tangential_tracking_rms_mm < 0.5,
        "{}",
        c.tangential_tracking_rms_mm
    );
    assert!(c.peak_force_n < 5.0, "{}", c.peak_force_n);
    assert!(c.peak_force_rate_n_s < 50.0, "{}", c.peak_force_rate_n_s);
}

#[test]
fn scenarios_without_a_console_report_no_contact_metrics() {
    let mut sc = Scenario::bundled("paper-fig6").unwrap().unwrap();
    sc.duration_s = 0.1;
    let robot = D2m2::default_model().unwrap();
    let r = Simulation::new(&sc, &robot)
        .unwrap()
        .run(None, &RunOptions::default());
    assert!(r.contact.is_none());
}
