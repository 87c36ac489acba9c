//! Simulation scenarios (`beatforce simulate --scenario PATH`, every
//! session process's `--scenario`): `Scenario::from_toml`, then what the
//! simulator derives from a valid scenario before it runs (the command's
//! edges and profile, the tissue and model parameters, the law, the
//! scenario an estimated heart motion runs).
#![no_main]

use beatforce_sim::Scenario;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let Some(text) = beatforce_fuzz::text(bytes) else {
        return;
    };
    match Scenario::from_toml(text, "fuzz.toml") {
        Ok(s) => {
            let edges = s.command_edges_s();
            for t_s in edges.iter().take(16) {
                let _ = s.force_desired_n(*t_s);
            }
            let _ = s.force_desired_n(s.duration_s);
            let _ = (s.tissue_params(), s.model_params(), s.law());
            let est = s.for_estimated_heart();
            assert!(est.controller.a1 > 0.0 && est.controller.a2 > 0.0);
        }
        Err(e) => beatforce_fuzz::assert_one_line(e),
    }
});
