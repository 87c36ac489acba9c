//! Session recordings (`beatforce replay F.mcap`, and every reader of a
//! session's MCAP): the strict reader `Recording::from_bytes` (the same code
//! as `Recording::read` on a file), and the recovery of a killed recorder's
//! file, `Recording::recover_from_bytes` (as `Recording::read_recovered`).
#![no_main]

use beatforce_recording::Recording;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    match Recording::from_bytes(bytes, "fuzz.mcap") {
        Ok(rec) => {
            for channel in beatforce_ipc::Channel::ALL {
                let _ = rec.count(channel);
            }
        }
        Err(e) => beatforce_fuzz::assert_one_line(e),
    }
    if let Err(e) = Recording::recover_from_bytes(bytes, "fuzz.mcap") {
        beatforce_fuzz::assert_one_line(e);
    }
});
