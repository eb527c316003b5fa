//! What the unit tests of several modules share: a minimal scenario, the built-in scenario
//! files, a scenario with `[[fault]]` tables, and `--set` applied the way the supervisor does.

use crate::{parse_set, Scenario, ScenarioError};
use std::path::Path;

pub(crate) const MINIMAL: &str = r#"
duration_s = 2.0
[reference]
kind = "joint-elliptic"
"#;

pub(crate) fn parse(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml(text, Path::new("test.toml"))
}

pub(crate) const BUILT_IN: [(&str, &str); 4] = [
    (
        "scenarios/joint-nominal.toml",
        include_str!("../../../scenarios/joint-nominal.toml"),
    ),
    (
        "scenarios/joint-uncertain.toml",
        include_str!("../../../scenarios/joint-uncertain.toml"),
    ),
    (
        "scenarios/butterfly-nominal.toml",
        include_str!("../../../scenarios/butterfly-nominal.toml"),
    ),
    (
        "scenarios/butterfly-uncertain.toml",
        include_str!("../../../scenarios/butterfly-uncertain.toml"),
    ),
];

const PAYLOAD: &str = "\n[[fault]]\nkind = \"payload\"\nmass = 2.5\nat = 3\n\n[[fault]]\nkind = \"disturbance\"\njoint = 2\nprofile = \"step\"\namp = 15\nstart = 2\nend = 3\n";

pub(crate) fn built_in(i: usize) -> Scenario {
    let (path, text) = BUILT_IN[i];
    Scenario::from_toml(text, Path::new(path)).unwrap()
}

pub(crate) fn with_faults() -> Scenario {
    let (path, text) = BUILT_IN[0];
    Scenario::from_toml(&format!("{text}{PAYLOAD}"), Path::new(path)).unwrap()
}

pub(crate) fn set(s: &Scenario, sets: &[&str]) -> Result<Scenario, ScenarioError> {
    let sets = sets
        .iter()
        .map(|t| parse_set(t, "--set"))
        .collect::<Result<Vec<_>, _>>()?;
    s.with_overrides(&sets, "--set")
}

/// Every field but `source`.
pub(crate) fn assert_same(a: &Scenario, b: &Scenario) {
    let mut b = b.clone();
    b.source = a.source.clone();
    assert_eq!(*a, b);
}
