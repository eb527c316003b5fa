//! The ADALINE learning-rate stability limit of the ANSMC, owned by the crate that owns the law
//! it protects. A scenario file is valid as a file without it (`puma_scenario`); a run
//! of the ANSMC also needs [`check`] (the supervisor calls it on every scenario it runs).
//!
//! `docs/paper.md` ("learning rate") derives both limits.

use puma_model::dynamics::mass_matrix;
use puma_model::{Puma560, N_JOINTS};
use puma_scenario::{Scenario, ScenarioError};

/// The learning-rate limit per joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearningRateLimit {
    /// Largest `(M_hat^-1 K)_ii` along the reference.
    pub h_max: [f64; N_JOINTS],
    /// The hard limit `2 / (Ts h_max^2)`: larger values are rejected.
    pub eta_max: [f64; N_JOINTS],
    /// The refined limit `2 / (Ts h_max^2 (1 + Ts D))`: larger values are accepted with a
    /// warning (the loop is expected to diverge).
    pub eta_practical: [f64; N_JOINTS],
}

/// The ADALINE learning-rate stability limits of a scenario.
///
/// The hard discrete-time limit is `Ts eta h^2 < 2`, `h = (M_hat^-1 K)_ii` (the largest `h`
/// along the reference is taken). Because `sigma_dot` is a backward difference, a change of the
/// command moves `sigma_dot + D sigma` by `(1 + Ts D) GB` times it, which lowers the limit to
/// `Ts eta h^2 (1 + Ts D) < 2`: on `joint-uncertain` this predicts 32.8 for joint 3 and the loop
/// diverges between eta = 32 and 33.
pub fn learning_rate_limit(scenario: &Scenario, model: &Puma560) -> LearningRateLimit {
    let reference = scenario.reference.reference();
    let mut h_max = [0.0f64; N_JOINTS];
    // Along the reference over the run (at most its first hour: the references repeat or hold).
    let ticks = scenario.ticks().min((3600.0 / scenario.dt_s) as u64);
    let stride = (ticks / 200).max(1);
    for k in (0..ticks).step_by(stride as usize) {
        let Ok(r) = reference.sample(model, k as f64 * scenario.dt_s) else {
            continue;
        };
        let m = mass_matrix(model, &r.q);
        if let Some(inv) = m.try_inverse() {
            for i in 0..N_JOINTS {
                h_max[i] = h_max[i].max(inv[(i, i)] * model.actuators.gain[i]);
            }
        }
    }
    let eta_max = h_max.map(|h| 2.0 / (scenario.dt_s * h * h));
    let d = scenario.controller.ansmc.d.0;
    let eta_practical = core::array::from_fn(|i| eta_max[i] / (1.0 + scenario.dt_s * d[i]));
    LearningRateLimit {
        h_max,
        eta_max,
        eta_practical,
    }
}

/// Check `controller.ansmc.eta` against the limits: an error beyond the hard limit (naming the
/// file, the key and the accepted values), else the warnings for values above the practical one.
pub fn check(scenario: &Scenario) -> Result<Vec<String>, ScenarioError> {
    let limit = learning_rate_limit(scenario, &scenario.nominal_model());
    let eta = scenario.controller.ansmc.eta.0;
    let mut warnings = Vec::new();
    for i in 0..N_JOINTS {
        if eta[i] >= limit.eta_max[i] {
            return Err(ScenarioError {
                file: scenario.path.clone(),
                key: "controller.ansmc.eta".into(),
                message: format!(
                    "joint {} = {} is beyond the discrete-time stability limit Ts*eta*h^2 < 2 \
                     (h = (M_hat^-1 K)_{}{} up to {:.3} along the reference, Ts = {} s): accepted eta < {:.1} \
                     (and below {:.1} to stay stable with this D)",
                    i + 1,
                    eta[i],
                    i + 1,
                    i + 1,
                    limit.h_max[i],
                    scenario.dt_s,
                    limit.eta_max[i],
                    limit.eta_practical[i]
                ),
            });
        }
        if eta[i] >= limit.eta_practical[i] {
            warnings.push(format!(
                "scenario {}: controller.ansmc.eta: joint {} = {} is above the practical stability \
                 limit Ts*eta*h^2*(1 + Ts*D) < 2 (eta < {:.1}); the ANSMC is expected to diverge",
                scenario.path.display(),
                i + 1,
                eta[i],
                limit.eta_practical[i]
            ));
        }
    }
    Ok(warnings)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn parse(eta: &str) -> Scenario {
        let text = format!(
            "duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\neta = {eta}\n"
        );
        Scenario::from_toml(&text, Path::new("edge.toml")).unwrap()
    }

    #[test]
    fn a_learning_rate_beyond_the_hard_limit_is_rejected_naming_the_key() {
        let e = check(&parse("1000")).unwrap_err();
        assert_eq!(e.key, "controller.ansmc.eta");
        assert!(e.message.contains("stability limit"), "{e}");
        assert!(e.to_string().contains("edge.toml"), "{e}");
    }

    #[test]
    fn the_paper_gain_passes_without_warnings() {
        assert_eq!(check(&parse("20")).unwrap(), Vec::<String>::new());
    }
}
