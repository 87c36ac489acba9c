//! The processes' settings files: strict TOML, one-line errors that name
//! the file, range checks that name the file, the key and the range.

use anyhow::{Context, Result, bail};
use serde::de::DeserializeOwned;
use std::path::Path;

/// Parses `text` as TOML into `T`; an error is one line,
/// `<file>: <toml's message, its white space folded>`.
pub fn parse_toml<T: DeserializeOwned>(text: &str, file: &str) -> Result<T> {
    toml::from_str(text).map_err(|e| {
        anyhow::anyhow!(
            "{file}: {}",
            e.to_string()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ")
        )
    })
}

/// `v` in `(lo, hi]` (and finite), else the error
/// `<file>: <key> = <v> is out of range (<lo>, <hi>]`.
pub fn check_range(file: &str, key: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if !(v.is_finite() && v > lo && v <= hi) {
        bail!("{file}: {key} = {v} is out of range ({lo}, {hi}]");
    }
    Ok(())
}

/// `v` in `[lo, hi]` (and finite), else the error
/// `<file>: <key> = <v> is out of range [<lo>, <hi>]`.
pub fn check_range_closed(file: &str, key: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if !(v.is_finite() && (lo..=hi).contains(&v)) {
        bail!("{file}: {key} = {v} is out of range [{lo}, {hi}]");
    }
    Ok(())
}

/// Reads the file at `path` (error `<path>: cannot read`) and parses it
/// with `parse(text, shown)`, `shown` being the path as errors name it.
pub fn read_toml<T>(path: &Path, parse: impl FnOnce(&str, &str) -> Result<T>) -> Result<T> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).with_context(|| format!("{shown}: cannot read"))?;
    parse(&text, &shown)
}

/// [`read_toml`] of the file at `path`, or `T::default()` without one.
pub fn load_toml<T: Default>(
    path: Option<&Path>,
    parse: impl FnOnce(&str, &str) -> Result<T>,
) -> Result<T> {
    match path {
        Some(path) => read_toml(path, parse),
        None => Ok(T::default()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_errors_name_the_file_the_key_and_the_range() {
        assert!(check_range("f", "k", 3600.0, 0.0, 3600.0).is_ok());
        let e = check_range("f.toml", "k", 0.0, 0.0, 0.1).unwrap_err();
        assert_eq!(e.to_string(), "f.toml: k = 0 is out of range (0, 0.1]");
        let e = check_range("f.toml", "k", f64::NAN, 0.0, 1.0).unwrap_err();
        assert_eq!(e.to_string(), "f.toml: k = NaN is out of range (0, 1]");
        assert!(check_range_closed("f", "k", 0.0, 0.0, 0.9).is_ok());
        let e = check_range_closed("f.toml", "k", 11.0, 0.001, 10.0).unwrap_err();
        assert_eq!(e.to_string(), "f.toml: k = 11 is out of range [0.001, 10]");
    }

    #[test]
    fn a_missing_file_names_itself_and_no_file_is_the_default() {
        let parse = |t: &str, f: &str| parse_toml::<std::collections::BTreeMap<String, f64>>(t, f);
        assert!(load_toml(None, parse).unwrap().is_empty());
        let e = load_toml(Some(Path::new("/no/such/x.toml")), parse).unwrap_err();
        assert!(
            e.to_string().starts_with("/no/such/x.toml: cannot read"),
            "{e}"
        );
        let e = parse("a = \n", "x.toml").unwrap_err().to_string();
        assert!(e.starts_with("x.toml: ") && !e.contains('\n'), "{e}");
    }
}
