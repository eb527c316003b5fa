//! The scenario of a run: loaded ([`puma_scenario::builtin::load`]: a file or a built-in name)
//! and checked against the controllers' own limits ([`puma_controller::stability::check`]).

use puma_scenario::{Scenario, ScenarioError};

pub use puma_scenario::builtin::{BUILTIN, DEFAULT_SCENARIO};

/// Load a scenario named on the command line: an existing file, or a built-in name. The file
/// must be valid and pass the controllers' own limits ([`puma_controller::stability::check`]).
pub fn resolve(arg: Option<&str>) -> Result<Scenario, ScenarioError> {
    let s = puma_scenario::builtin::load(arg)?;
    puma_controller::stability::check(&s)?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn every_builtin_scenario_is_within_the_controllers_limits() {
        for (name, text) in BUILTIN {
            let s = Scenario::from_toml(text, Path::new(name)).unwrap();
            assert_eq!(
                puma_controller::stability::check(&s).unwrap(),
                Vec::<String>::new()
            );
        }
    }

    #[test]
    fn unknown_names_list_the_builtins() {
        let e = resolve(Some("no-such-scenario")).unwrap_err();
        assert!(e.to_string().contains("joint-uncertain"), "{e}");
        assert_eq!(resolve(None).unwrap().name, "joint-uncertain");
    }
}
