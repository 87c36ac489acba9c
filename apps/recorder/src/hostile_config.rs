//! Hostile settings files (issue 7): arbitrary text, and random edits of
//! the shipped `config/recorder.toml`, become settings or a one-line error,
//! never a panic. The recorder's `Config` is private to this binary, out of
//! reach of the fuzz targets in `fuzz/`, so it is checked here with
//! proptest instead (docs/FUZZING.md).

use super::Config;
use beatforce_testkit::hostile;
use proptest::prelude::*;

const SHIPPED: &str = include_str!("../../../config/recorder.toml");

/// Parses `text`; an error must print as one line without control
/// characters (as `beatforce_app::finish` prints it).
fn check(text: &str) {
    if let Err(e) = Config::from_toml(text, "recorder.toml") {
        let shown = beatforce_app::one_line(&e);
        assert!(!shown.chars().any(char::is_control), "{shown:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4096))]

    #[test]
    fn arbitrary_text_is_settings_or_one_line(text in any::<String>()) {
        check(&text);
    }

    #[test]
    fn edits_of_the_shipped_file_are_settings_or_one_line(
        edits in hostile::edits()
    ) {
        check(&hostile::edited(SHIPPED, &edits));
    }
}
