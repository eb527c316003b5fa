//! Campaign files: Monte Carlo draws and grid axes over any scenario key, for
//! `puma-supervisor sweep` (README, "Campaigns").
//!
//! ```toml
//! base = "joint-uncertain"            # a scenario name or file
//! controllers = ["ansmc", "smc"]
//! seed = 7
//! samples = 500                       # Monte Carlo draws per grid point
//! [vary]                              # any scenario key, dotted
//! "plant.delta_m" = { uniform = [-0.3, 0.5] }
//! "controller.ansmc.eta" = [10.0, 20.0, 30.0]   # a list: a grid axis
//! [[fault]]                           # like a scenario's, with drawn values
//! kind = "payload"
//! mass = { uniform = [0.0, 2.0] }
//! at = 0.0
//! ```
//!
//! Runs are numbered: `index = (point * samples + sample) * controllers + controller`, where
//! `point` walks the grid (the last axis fastest). Every random value of a run comes from a
//! generator seeded with the campaign's `seed` and the draw `point * samples + sample` alone, so
//! any subset of the rows (a shard) reproduces the same rows, and both controllers of a draw see
//! the same plant.

use puma_model::disturbance::{splitmix64, unit_uniform};
use puma_scenario::{ControllerChoice, Scenario, ScenarioError};
use puma_stack::scenarios;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// What is wrong with a campaign file: the file, the key, what is accepted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("campaign {}: {key}: {message}", file.display())]
pub struct CampaignError {
    /// The file.
    pub file: PathBuf,
    /// The key (dotted), or `-` for the file as a whole.
    pub key: String,
    /// What is wrong and what is accepted.
    pub message: String,
}

/// Worst-joint max error above which a run counts as diverged, rad (default).
pub const DIVERGED_MAX_RAD: f64 = 0.5;
/// Worst-joint RMS error at or below which a run tracks (the summary's criterion), rad.
pub const TRACKING_RMS_RAD: f64 = 3e-4;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CampaignFile {
    base: String,
    #[serde(default = "both_controllers")]
    controllers: Vec<String>,
    #[serde(default)]
    seed: u64,
    #[serde(default = "one")]
    samples: u64,
    #[serde(default)]
    vary: toml::Table,
    #[serde(default)]
    fault: Vec<toml::Table>,
    #[serde(default)]
    diverged_max_rad: Option<f64>,
    #[serde(default)]
    tracking_rms_rad: Option<f64>,
}

fn both_controllers() -> Vec<String> {
    vec!["ansmc".into(), "smc".into()]
}

fn one() -> u64 {
    1
}

/// How a varied key takes its values.
#[derive(Debug, Clone, PartialEq)]
pub enum Spec {
    /// A grid axis: these values, in order.
    Grid(Vec<toml::Value>),
    /// Drawn uniformly from `[lo, hi]`.
    Uniform(f64, f64),
    /// Drawn from a normal distribution (mean, standard deviation).
    Normal(f64, f64),
}

/// Where a varied value goes.
#[derive(Debug, Clone, PartialEq)]
enum Target {
    /// A scenario key (dotted).
    Key(String),
    /// A key of the campaign's fault table `index`.
    Fault { index: usize, key: String },
}

/// A varied key: a column of `results.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// Its name: the dotted key, or `fault[i].key` for the campaign's fault table `i`.
    pub name: String,
    /// How it varies.
    pub spec: Spec,
    target: Target,
}

/// A campaign, checked.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// The file.
    pub path: PathBuf,
    /// Its text.
    pub text: String,
    /// The base scenario.
    pub base: Scenario,
    /// The controllers, in order.
    pub controllers: Vec<ControllerChoice>,
    /// Seed of every draw.
    pub seed: u64,
    /// Draws per grid point.
    pub samples: u64,
    /// The varied keys, in the file's order ([vary] first, then the fault tables).
    pub columns: Vec<Column>,
    /// Keys of [vary] set to one value.
    constants: Vec<(String, toml::Value)>,
    /// The campaign's fault tables (their varied keys are filled in per run).
    faults: Vec<toml::Table>,
    /// A run whose worst-joint max error exceeds this diverged, rad.
    pub diverged_max_rad: f64,
    /// The summary's tracking criterion: worst-joint RMS at most this, rad.
    pub tracking_rms_rad: f64,
}

/// One run of a campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Its row.
    pub index: u64,
    /// The controller.
    pub controller: ControllerChoice,
    /// The value of every column.
    pub values: Vec<toml::Value>,
}

fn spec_of(v: &toml::Value) -> Result<Option<Spec>, String> {
    let pair = |x: &toml::Value| -> Option<(f64, f64)> {
        let a = x.as_array()?;
        let n = |v: &toml::Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
        match a.as_slice() {
            [lo, hi] => Some((n(lo)?, n(hi)?)),
            _ => None,
        }
    };
    match v {
        toml::Value::Array(values) => {
            if values.is_empty() {
                return Err("an empty list; accepted: a list of values (a grid axis), { uniform = [lo, hi] }, { normal = [mean, sd] } or one value".into());
            }
            Ok(Some(Spec::Grid(values.clone())))
        }
        toml::Value::Table(t) if t.len() == 1 && t.contains_key("uniform") => {
            match pair(&t["uniform"]) {
                Some((lo, hi)) if lo.is_finite() && hi.is_finite() && lo <= hi => {
                    Ok(Some(Spec::Uniform(lo, hi)))
                }
                _ => Err("uniform: accepted [lo, hi], two finite numbers, lo <= hi".into()),
            }
        }
        toml::Value::Table(t) if t.len() == 1 && t.contains_key("normal") => {
            match pair(&t["normal"]) {
                Some((m, sd)) if m.is_finite() && sd.is_finite() && sd >= 0.0 => {
                    Ok(Some(Spec::Normal(m, sd)))
                }
                _ => Err("normal: accepted [mean, sd], two finite numbers, sd >= 0".into()),
            }
        }
        toml::Value::Table(t) => Err(format!(
            "a table with {:?}; accepted: {{ uniform = [lo, hi] }}, {{ normal = [mean, sd] }}, a list of values (a grid axis), or one value",
            t.keys().collect::<Vec<_>>()
        )),
        _ => Ok(None),
    }
}

impl Campaign {
    /// Read and check a campaign file.
    pub fn load(path: &Path) -> Result<Self, CampaignError> {
        let text = std::fs::read_to_string(path).map_err(|e| CampaignError {
            file: path.to_path_buf(),
            key: "-".into(),
            message: format!("cannot be read: {e}"),
        })?;
        Self::from_toml(&text, path)
    }

    /// Parse and check a campaign's text (`path` names it in errors and locates a relative
    /// `base` file).
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, CampaignError> {
        let err = |key: &str, message: String| CampaignError {
            file: path.to_path_buf(),
            key: key.to_string(),
            message,
        };
        let de = toml::Deserializer::parse(text)
            .map_err(|e| err("-", format!("TOML syntax error: {}", e.message())))?;
        let raw: CampaignFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            let key = if key == "." { "-".to_string() } else { key };
            err(&key, e.into_inner().message().to_string())
        })?;
        // A relative base file is next to the campaign; a name is a built-in scenario.
        let near = path.parent().map(|d| d.join(&raw.base));
        let base_arg = match near {
            Some(p) if p.exists() => p.display().to_string(),
            _ => raw.base.clone(),
        };
        let base = scenarios::resolve(Some(&base_arg)).map_err(|e| err("base", format!("{e}")))?;
        if raw.controllers.is_empty() {
            return Err(err(
                "controllers",
                format!("empty; accepted: a list of {}", ControllerChoice::NAMES),
            ));
        }
        let mut controllers = Vec::new();
        for (i, c) in raw.controllers.iter().enumerate() {
            controllers.push(match ControllerChoice::from_name(c) {
                Some(choice) => choice,
                None => {
                    return Err(err(
                        &format!("controllers[{i}]"),
                        format!(
                            "{c:?} is not a control law; accepted: {}",
                            ControllerChoice::NAMES
                        ),
                    ))
                }
            });
        }
        if raw.samples == 0 {
            return Err(err("samples", "0; accepted: an integer >= 1".into()));
        }
        let mut columns = Vec::new();
        let mut constants = Vec::new();
        for (key, v) in &raw.vary {
            match spec_of(v).map_err(|m| err(&format!("vary.\"{key}\""), m))? {
                Some(spec) => columns.push(Column {
                    name: key.clone(),
                    spec,
                    target: Target::Key(key.clone()),
                }),
                None => constants.push((key.clone(), v.clone())),
            }
        }
        for (i, table) in raw.fault.iter().enumerate() {
            for (key, v) in table {
                if let Some(spec) = spec_of(v).map_err(|m| err(&format!("fault[{i}].{key}"), m))? {
                    columns.push(Column {
                        name: format!("fault[{i}].{key}"),
                        spec,
                        target: Target::Fault {
                            index: i,
                            key: key.clone(),
                        },
                    });
                }
            }
        }
        let positive = |key: &str, v: Option<f64>, default: f64| match v {
            None => Ok(default),
            Some(x) if x.is_finite() && x > 0.0 => Ok(x),
            Some(x) => Err(err(key, format!("{x} is out of range: accepted > 0 (rad)"))),
        };
        let c = Campaign {
            path: path.to_path_buf(),
            text: text.to_string(),
            base,
            controllers,
            seed: raw.seed,
            samples: raw.samples,
            columns,
            constants,
            faults: raw.fault,
            diverged_max_rad: positive("diverged_max_rad", raw.diverged_max_rad, DIVERGED_MAX_RAD)?,
            tracking_rms_rad: positive("tracking_rms_rad", raw.tracking_rms_rad, TRACKING_RMS_RAD)?,
        };
        c.check()?;
        Ok(c)
    }

    /// Every grid value and both ends of every range give a valid scenario (the loader's
    /// checks, naming the key), so that no run fails for its configuration.
    fn check(&self) -> Result<(), CampaignError> {
        let first = self.run_spec(0);
        let mut probes = vec![first.values.clone()];
        for (i, col) in self.columns.iter().enumerate() {
            let ends: Vec<toml::Value> = match &col.spec {
                Spec::Grid(v) => v.clone(),
                Spec::Uniform(lo, hi) => vec![(*lo).into(), (*hi).into()],
                Spec::Normal(m, _) => vec![(*m).into()],
            };
            for v in ends {
                let mut p = first.values.clone();
                p[i] = v;
                probes.push(p);
            }
        }
        for values in probes {
            let spec = RunSpec {
                values,
                ..first.clone()
            };
            self.scenario(&spec).map_err(|e| {
                let col = self
                    .columns
                    .iter()
                    .zip(&spec.values)
                    .map(|(c, v)| format!("{} = {v}", c.name))
                    .collect::<Vec<_>>()
                    .join(", ");
                CampaignError {
                    file: self.path.clone(),
                    key: e.key.clone(),
                    message: format!("{} (a run of the campaign with {col})", e.message),
                }
            })?;
        }
        Ok(())
    }

    /// Grid points.
    pub fn points(&self) -> u64 {
        self.columns
            .iter()
            .map(|c| match &c.spec {
                Spec::Grid(v) => v.len() as u64,
                _ => 1,
            })
            .product()
    }

    /// Runs in the campaign.
    pub fn runs(&self) -> u64 {
        self.points() * self.samples * self.controllers.len() as u64
    }

    /// Run `index`: its controller and the value of every column.
    pub fn run_spec(&self, index: u64) -> RunSpec {
        let nc = self.controllers.len() as u64;
        let controller = self.controllers[(index % nc) as usize];
        let draw = index / nc;
        let mut point = draw / self.samples;
        // The generator of this draw: the campaign's seed and the draw alone.
        let mut mix = self.seed ^ draw.wrapping_mul(0xD134_2543_DE82_EF95);
        let mut rng = splitmix64(&mut mix);
        // Grid coordinates, last axis fastest.
        let mut coord = vec![0usize; self.columns.len()];
        for (i, c) in self.columns.iter().enumerate().rev() {
            if let Spec::Grid(v) = &c.spec {
                let n = v.len() as u64;
                coord[i] = (point % n) as usize;
                point /= n;
            }
        }
        let values = self
            .columns
            .iter()
            .enumerate()
            .map(|(i, c)| match &c.spec {
                Spec::Grid(v) => v[coord[i]].clone(),
                Spec::Uniform(lo, hi) => {
                    toml::Value::Float(lo + (hi - lo) * unit_uniform(&mut rng))
                }
                Spec::Normal(m, sd) => {
                    // Box-Muller.
                    let u1 = 1.0 - unit_uniform(&mut rng);
                    let u2 = unit_uniform(&mut rng);
                    let z = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
                    toml::Value::Float(m + sd * z)
                }
            })
            .collect();
        RunSpec {
            index,
            controller,
            values,
        }
    }

    /// The scenario of a run: the base with the constants, the varied values and the
    /// campaign's fault tables (after the base's own).
    pub fn scenario(&self, spec: &RunSpec) -> Result<Scenario, ScenarioError> {
        let mut sets = self.constants.clone();
        let mut faults = self.faults.clone();
        for (c, v) in self.columns.iter().zip(&spec.values) {
            match &c.target {
                Target::Key(k) => sets.push((k.clone(), v.clone())),
                Target::Fault { index, key } => {
                    faults[*index].insert(key.clone(), v.clone());
                }
            }
        }
        if !faults.is_empty() {
            let base = self.base.effective_toml();
            let mut all: Vec<toml::Value> = toml::from_str::<toml::Table>(&base)
                .ok()
                .and_then(|t| t.get("fault").and_then(|f| f.as_array().cloned()))
                .unwrap_or_default();
            all.extend(faults.into_iter().map(toml::Value::Table));
            sets.push(("fault".into(), toml::Value::Array(all)));
        }
        self.base.with_overrides(&sets, "campaign")
    }

    /// A short hash of the campaign's text (shards of one campaign carry the same).
    pub fn fingerprint(&self) -> String {
        fingerprint_of(self.text.as_bytes())
    }

    /// A short hash of the resolved base scenario (its effective TOML: every key, after the
    /// base file or built-in name was resolved), which the campaign's text alone does not
    /// pin: the same `base = "file.toml"` may name files of different content.
    pub fn base_fingerprint(&self) -> String {
        fingerprint_of(self.base.effective_toml().as_bytes())
    }
}

/// The fingerprint of some bytes (FNV-1a, 64 bits, as 16 hex digits).
fn fingerprint_of(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn campaign(text: &str) -> Result<Campaign, CampaignError> {
        Campaign::from_toml(text, Path::new("test.toml"))
    }

    const TEXT: &str = r#"
base = "joint-uncertain"
controllers = ["ansmc", "smc"]
seed = 7
samples = 4
[vary]
"plant.delta_m" = { uniform = [-0.3, 0.5] }
"controller.ansmc.eta" = [10.0, 20.0, 30.0]
"duration_s" = 0.2
[[fault]]
kind = "payload"
mass = { uniform = [0.0, 2.0] }
at = 0.0
"#;

    #[test]
    fn runs_are_numbered_and_drawn_from_their_index_alone() {
        let c = campaign(TEXT).unwrap();
        assert_eq!(c.points(), 3);
        assert_eq!(c.runs(), 3 * 4 * 2);
        let names: Vec<&str> = c.columns.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            ["plant.delta_m", "controller.ansmc.eta", "fault[0].mass"]
        );
        // Both controllers of a draw see the same values.
        let (a, b) = (c.run_spec(6), c.run_spec(7));
        assert_eq!(a.values, b.values);
        assert_eq!(a.controller, ControllerChoice::Ansmc);
        assert_eq!(b.controller, ControllerChoice::Smc);
        // Draw 3 is sample 3 of point 0 (eta 10); draw 4 is sample 0 of point 1 (eta 20).
        assert_eq!(c.run_spec(6).values[1], toml::Value::Float(10.0));
        assert_eq!(c.run_spec(8).values[1], toml::Value::Float(20.0));
        // Another campaign object gives the same draws.
        let again = campaign(TEXT).unwrap();
        for i in 0..c.runs() {
            assert_eq!(c.run_spec(i), again.run_spec(i));
            let m = c.run_spec(i).values[0].as_float().unwrap();
            assert!((-0.3..=0.5).contains(&m));
        }
        let s = c.scenario(&c.run_spec(5)).unwrap();
        assert_eq!(s.plant.delta_m, c.run_spec(5).values[0].as_float().unwrap());
        assert_eq!(s.duration_s, 0.2);
        assert!(!s.faults.is_empty());
    }

    #[test]
    fn bad_campaigns_name_the_key() {
        let cases = [
            ("base = \"nope\"", "base"),
            ("base = \"joint-nominal\"\ncolour = 1", "colour"),
            (
                "base = \"joint-nominal\"\ncontrollers = [\"pid\"]",
                "controllers[0]",
            ),
            ("base = \"joint-nominal\"\nsamples = 0", "samples"),
            (
                "base = \"joint-nominal\"\n[vary]\n\"plant.delta_m\" = { uniform = [1, 0] }",
                "vary.\"plant.delta_m\"",
            ),
            (
                "base = \"joint-nominal\"\n[vary]\n\"plant.delta_m\" = { between = [0, 1] }",
                "vary.\"plant.delta_m\"",
            ),
            (
                "base = \"joint-nominal\"\n[vary]\n\"plant.delta_mm\" = [0.1]",
                "plant.delta_mm",
            ),
            (
                "base = \"joint-nominal\"\n[vary]\n\"plant.delta_m\" = { uniform = [-2, 0] }",
                "plant.delta_m",
            ),
        ];
        for (text, key) in cases {
            let e = campaign(text).expect_err(text);
            assert!(e.key.contains(key), "{text}: {e}");
            assert!(e.to_string().starts_with("campaign test.toml"), "{e}");
        }
    }
}
