//! Where a scenario comes from: a file, or one of the four built-in scenarios of the paper
//! (the files of `scenarios/`, compiled in, so `puma-supervisor run` works from anywhere).

use crate::{Scenario, ScenarioError};
use std::path::{Path, PathBuf};

/// The scenario `run` uses when none is named.
pub const DEFAULT_SCENARIO: &str = "joint-uncertain";

/// The built-in scenarios: name and file text.
pub const BUILTIN: [(&str, &str); 4] = [
    (
        "joint-nominal",
        include_str!("../../../scenarios/joint-nominal.toml"),
    ),
    (
        "joint-uncertain",
        include_str!("../../../scenarios/joint-uncertain.toml"),
    ),
    (
        "butterfly-nominal",
        include_str!("../../../scenarios/butterfly-nominal.toml"),
    ),
    (
        "butterfly-uncertain",
        include_str!("../../../scenarios/butterfly-uncertain.toml"),
    ),
];

/// Load a scenario named on the command line: an existing file, or a built-in name. The file
/// must be valid; the controllers' own limits are checked by `puma_stack::scenarios::resolve`.
pub fn load(arg: Option<&str>) -> Result<Scenario, ScenarioError> {
    let arg = arg.unwrap_or(DEFAULT_SCENARIO);
    let path = Path::new(arg);
    if path.exists() {
        return Scenario::load(path);
    }
    // `scenarios/joint-uncertain.toml` from another directory, or a bare name.
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or(arg);
    let looks_builtin =
        path.extension().is_none() || path.parent().is_some_and(|p| p.ends_with("scenarios"));
    match BUILTIN.iter().find(|(name, _)| *name == stem) {
        Some((name, text)) if looks_builtin => {
            Scenario::from_toml(text, &PathBuf::from(format!("scenarios/{name}.toml")))
        }
        _ => Err(ScenarioError {
            file: path.to_path_buf(),
            key: "-".into(),
            message: format!(
                "no such file; built-in scenarios are {}",
                BUILTIN
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_scenario_is_valid() {
        for (name, text) in BUILTIN {
            let s = Scenario::from_toml(text, Path::new(name)).unwrap();
            assert_eq!(s.name, name);
        }
    }

    #[test]
    fn unknown_names_list_the_builtins() {
        let e = load(Some("no-such-scenario")).unwrap_err();
        assert!(e.to_string().contains("joint-uncertain"), "{e}");
        assert_eq!(load(None).unwrap().name, "joint-uncertain");
    }
}
