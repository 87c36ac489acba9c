//! `beatforce identify --train F --validate F`: the relaxation-test CSV
//! (`t,x,f`), read by `RelaxationData::from_csv` over the file's raw bytes.
#![no_main]

use beatforce_tissue::RelaxationData;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    match RelaxationData::from_csv(bytes) {
        Ok(data) => {
            // What identification reads of a valid test.
            assert!(data.len() >= beatforce_tissue::relaxation::MIN_SAMPLES);
            let _ = (data.period_s(), data.x_dot_m_s(), data.to_csv());
        }
        Err(e) => beatforce_fuzz::assert_one_line(e),
    }
});
