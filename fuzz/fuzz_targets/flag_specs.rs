//! The command-line values with a grammar of their own, each parser on the
//! same text: tissue specifications (`--tissue maxwell:K,B`, …, then the
//! model discretised at the D2M2's 0.7 ms and simulated, as `relaxation
//! synth` does), heart sources (`--heart none | synthetic[:BPM[:HRV]]`;
//! any other text is a file path, covered by the CSV and MCAP targets) and
//! session prefixes (`--prefix`).
#![no_main]

use beatforce_heart::HeartSource;
use beatforce_tissue::TissueSpec;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let Some(text) = beatforce_fuzz::text(bytes) else {
        return;
    };
    match text.parse::<TissueSpec>() {
        Ok(spec) => {
            let x_m = [0.0, 1e-3, 1e-3, 2e-3];
            let x_dot_m_s = [0.0, 1.0, 0.0, 1.0];
            if let Err(e) = spec.simulate(0.7e-3, &x_m, &x_dot_m_s) {
                beatforce_fuzz::assert_one_line(e);
            }
            // The textual form reads back.
            assert_eq!(spec.to_string().parse::<TissueSpec>().ok(), Some(spec));
        }
        Err(e) => beatforce_fuzz::assert_one_line(e),
    }
    if text == "none" || text.starts_with("synthetic") {
        match HeartSource::load(text, 1) {
            Ok(source) => {
                if let Some(truth) = source.truth() {
                    let _ = truth.sample(0.5);
                }
            }
            Err(e) => beatforce_fuzz::assert_one_line(e),
        }
    }
    if let Err(e) = beatforce_ipc::validate_prefix(text) {
        beatforce_fuzz::assert_one_line(e);
    }
});
