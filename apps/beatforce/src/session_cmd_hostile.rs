//! Hostile session files (issue 7): arbitrary text, and random edits of
//! the shipped `config/session.toml`, become a session file or a one-line
//! error, never a panic. `SessionFile` is private to the `beatforce` binary,
//! out of reach of the fuzz targets in `fuzz/`, so it is checked here with
//! proptest instead (docs/FUZZING.md).

use super::SessionFile;
use proptest::prelude::*;

const SHIPPED: &str = include_str!("../../../config/session.toml");

/// Parses `text`; an error must print as one line without control
/// characters (as `beatforce_app::finish` prints it).
fn check(text: &str) {
    if let Err(e) = SessionFile::parse(text, "session.toml") {
        let shown = beatforce_app::one_line(&e);
        assert!(!shown.chars().any(char::is_control), "{shown:?}");
    }
}

/// `edits` applied to the characters of `text`: (where, what, piece) with
/// what = 0 insert, 1 delete as many characters as `piece` has, 2 replace.
fn edited(text: &str, edits: &[(prop::sample::Index, u8, String)]) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    for (at, what, piece) in edits {
        let i = at.index(chars.len() + 1);
        let n = piece.chars().count().min(chars.len() - i);
        match what {
            0 => drop(chars.splice(i..i, piece.chars())),
            1 => drop(chars.drain(i..i + n)),
            _ => drop(chars.splice(i..i + n, piece.chars())),
        }
    }
    chars.into_iter().collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4096))]

    #[test]
    fn arbitrary_text_is_a_session_file_or_one_line(text in any::<String>()) {
        check(&text);
    }

    #[test]
    fn edits_of_the_shipped_file_are_a_session_file_or_one_line(
        edits in prop::collection::vec(
            (any::<prop::sample::Index>(), 0u8..3, "[-+.0-9a-z_=\\[\\]{}\"'#, \n]{0,12}"),
            1..8,
        )
    ) {
        check(&edited(SHIPPED, &edits));
    }
}
