//! Hostile edits of text files, for property tests of the parsers the fuzz
//! targets cannot reach (settings types private to a binary).
//!
//! An edit is `(where, what, piece)`: at character `where` (an index into
//! the text, end included), `what` = 0 inserts `piece`, 1 deletes as many
//! characters as `piece` has, 2 replaces that many with `piece`. [`edits`]
//! draws 1–7 of them with pieces of TOML's punctuation, digits and
//! lower-case letters, which reach the parsers' range and type checks far
//! more often than arbitrary text.

use proptest::prelude::*;

/// One edit: where, what (0 insert, 1 delete, 2 replace), the piece.
pub type Edit = (prop::sample::Index, u8, String);

/// 1–7 random edits of a TOML file.
pub fn edits() -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec(
        (
            any::<prop::sample::Index>(),
            0u8..3,
            "[-+.0-9a-z_=\\[\\]{}\"'#, \n]{0,12}",
        ),
        1..8,
    )
}

/// `text` with `edits` applied in order (on characters, never splitting
/// one).
pub fn edited(text: &str, edits: &[Edit]) -> String {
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

#[cfg(test)]
mod tests {
    use super::*;

    proptest! {
        /// An edit keeps the text before it, and changes the length by
        /// what it inserts and removes.
        #[test]
        fn an_edit_keeps_its_prefix_and_adds_up(
            text in ".{0,40}",
            e in (any::<prop::sample::Index>(), 0u8..3, ".{0,5}"),
        ) {
            let out = edited(&text, std::slice::from_ref(&e));
            let len = text.chars().count();
            let at = e.0.index(len + 1);
            let piece = e.2.chars().count();
            let removed = piece.min(len - at);
            let want = match e.1 {
                0 => len + piece,
                1 => len - removed,
                _ => len - removed + piece,
            };
            prop_assert_eq!(out.chars().count(), want);
            let kept: String = text.chars().take(at).collect();
            prop_assert!(out.starts_with(&kept));
            if e.1 != 1 {
                let inserted: String = out.chars().skip(at).take(piece).collect();
                prop_assert_eq!(inserted, e.2.clone());
            }
        }
    }
}
