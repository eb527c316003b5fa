//! Reading a scenario file: [`Scenario::load`] and [`Scenario::from_toml`] turn TOML text into
//! a validated [`Scenario`]. A syntax error, an unknown key, a wrong type or a bad `[[fault]]`
//! table names the key (dotted) and, where TOML knows it, the line.

use crate::faults::{self, FaultSpec};
use crate::scenario::ScenarioFile;
use crate::{Scenario, ScenarioError};
use std::collections::BTreeMap;
use std::path::Path;

impl Scenario {
    /// Read and validate a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: path.to_path_buf(),
            key: "-".into(),
            message: format!("cannot read the file: {e}"),
        })?;
        Self::from_toml(&text, path)
    }

    /// Parse and validate scenario text; `path` names it in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let raw = read_file(text, path)?;
        let faults = read_faults(&raw.fault, raw.seed, path)?;
        let name = raw.name.unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scenario".into())
        });
        let scenario = Scenario {
            name,
            description: raw.description.unwrap_or_default(),
            path: path.to_path_buf(),
            source: text.to_string(),
            duration_s: raw.duration_s,
            dt_s: raw.dt_s,
            seed: raw.seed,
            reference: raw.reference,
            plant: raw.plant,
            model: raw.model,
            controller: raw.controller,
            realtime: raw.realtime,
            faults,
            fault_tables: raw.fault,
        };
        scenario.validate()?;
        Ok(scenario)
    }
}

/// An error of the file at `path`.
fn error(path: &Path, key: String, message: String) -> ScenarioError {
    ScenarioError {
        file: path.to_path_buf(),
        key,
        message,
    }
}

/// The file's keys, typed (defaults filled in): a syntax error is the file's (`-`) with its
/// line; an unknown key, a wrong type or a missing key is the key's, with its line.
fn read_file(text: &str, path: &Path) -> Result<ScenarioFile, ScenarioError> {
    let de = toml::Deserializer::parse(text).map_err(|e| {
        error(
            path,
            "-".into(),
            format!("TOML syntax error{}", toml_detail(text, &e)),
        )
    })?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        let key = match key.as_str() {
            "." => "-".to_string(),
            // An empty key name (`'' = 1`), written as TOML writes it.
            _ => key
                .split('.')
                .map(|k| if k.is_empty() { "''" } else { k })
                .collect::<Vec<_>>()
                .join("."),
        };
        error(
            path,
            key,
            format!("{}{}", inner.message(), line_of(text, inner.span())),
        )
    })
}

/// The `[[fault]]` tables as faults, in order, by the grammar of `--inject`
/// ([`faults::parse_table`]); `seed` is the scenario's. An error names `fault[i].key`.
fn read_faults(
    tables: &[BTreeMap<String, toml::Value>],
    seed: u64,
    path: &Path,
) -> Result<Vec<FaultSpec>, ScenarioError> {
    let mut faults = Vec::new();
    for (i, table) in tables.iter().enumerate() {
        let map = fault_table_text(table)
            .map_err(|(k, message)| error(path, format!("fault[{i}].{k}"), message))?;
        let f = faults::parse_table(&map, seed)
            .map_err(|e| error(path, format!("fault[{i}].{}", e.key), e.message))?;
        faults.push(f);
    }
    Ok(faults)
}

/// A `[[fault]]` table with each value as the text `--inject` would give it; the error is the
/// key and the message of the first value that is neither a number nor a string.
fn fault_table_text(
    table: &BTreeMap<String, toml::Value>,
) -> Result<BTreeMap<String, String>, (String, String)> {
    let mut map = BTreeMap::new();
    for (k, v) in table {
        let text = match v {
            toml::Value::String(s) => s.clone(),
            toml::Value::Integer(n) => n.to_string(),
            toml::Value::Float(x) => x.to_string(),
            other => {
                return Err((
                    k.clone(),
                    format!("{other} is not accepted: a fault key takes a number or a string"),
                ))
            }
        };
        map.insert(k.clone(), text);
    }
    Ok(map)
}

fn line_of(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    match span {
        Some(s) => {
            let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
            format!(" (line {line})")
        }
        None => String::new(),
    }
}

fn toml_detail(text: &str, e: &toml::de::Error) -> String {
    format!("{}: {}", line_of(text, e.span()), e.message().trim())
}

#[cfg(test)]
mod tests {
    use crate::faults;
    use crate::test_support::{parse, MINIMAL};
    use crate::{AnsmcGains, Scenario};
    use std::path::Path;

    #[test]
    fn defaults_are_the_notes_values() {
        let s = parse(MINIMAL).unwrap();
        assert_eq!(s.dt_s, 1e-3);
        assert_eq!(s.controller.ansmc, AnsmcGains::default());
        assert_eq!(s.controller.smc.k.0, [5.0, 5.0, 5.0, 30.0, 30.0, 30.0]);
        assert_eq!(s.plant.v_max, 40.0);
        assert_eq!(s.ticks(), 2000);
        assert_eq!(s.name, "test");
        // The effective configuration parses back to the same scenario.
        let again = parse(&s.effective_toml()).unwrap();
        assert_eq!(again.reference, s.reference);
        assert_eq!(again.controller, s.controller);
    }

    #[test]
    fn integers_are_accepted_for_numbers() {
        let s = parse("duration_s = 2\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\neta = 10\n").unwrap();
        assert_eq!(s.duration_s, 2.0);
        assert_eq!(s.controller.ansmc.eta.0, [10.0; 6]);
    }

    #[test]
    fn errors_name_the_file_and_key() {
        let cases = [
            ("duration_s = 2.0\nbogus = 1\n[reference]\nkind = \"joint-elliptic\"\n", "bogus", "unknown field `bogus`"),
            ("''.a = 0\n", "''", "unknown field"),
            ("duration_s = \"long\"\n[reference]\nkind = \"joint-elliptic\"\n", "duration_s", "invalid type"),
            ("duration_s = -1.0\n[reference]\nkind = \"joint-elliptic\"\n", "duration_s", "accepted > 0"),
            ("duration_s = 1.0\ndt_s = 0\n[reference]\nkind = \"joint-elliptic\"\n", "dt_s", "accepted 0.0001 to 0.01 s"),
            // A step so small the run would never end (issue #26): refused, naming the range.
            ("duration_s = 1.0\ndt_s = 5e-324\n[reference]\nkind = \"joint-elliptic\"\n", "dt_s", "accepted 0.0001 to 0.01 s (0.1 to 10 ms)"),
            ("duration_s = 1.0\n[reference]\nkind = \"spiral\"\n", "reference.kind", "unknown variant `spiral`"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\nalpha = 1.5\n", "reference.alpha", "0 < alpha < 1"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\neta = [1, 2]\n", "controller.ansmc.eta", "array of 6 numbers"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nd = -3\n", "controller.ansmc.d", "accepted a finite number > 0"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller]\nkind = \"pid\"\n", "controller.kind", "unknown variant `pid`"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_feedforward = \"magic\"\n", "controller.ansmc.friction_feedforward", "unknown variant `magic`, expected one of `none`, `model`, `smooth`, `desired`"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\ngravity_feedforward = \"yes\"\n", "controller.ansmc.gravity_feedforward", "unknown variant `yes`, expected `none` or `desired`"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_feedforward = 1\n", "controller.ansmc.friction_feedforward", "wanted string or table (line 5)"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_epsilon = 0\n", "controller.ansmc.friction_epsilon", "joint 1 = 0 is out of range: accepted a finite number > 0"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_epsilon = [0.01, 0.01, -1, 0.01, 0.01, 0.01]\n", "controller.ansmc.friction_epsilon", "joint 3 = -1 is out of range"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_epsilon = nan\n", "controller.ansmc.friction_epsilon", "joint 1 = NaN is out of range"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_epsilon = inf\n", "controller.ansmc.friction_epsilon", "joint 1 = inf is out of range"),
            ("duration_s = 1.0\n[reference]\nkind = \"butterfly\"\ncentre_x_m = 2.0\n", "reference", "out of the arm's reach"),
            ("duration_s = 1.0\n[reference\n", "-", "TOML syntax error (line 2)"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[plant]\ndisturbance = \"storm\"\n", "plant.disturbance", "unknown variant `storm`"),
        ];
        let mut failures = Vec::new();
        for (text, key, needle) in cases {
            let e = parse(text).expect_err(text);
            let msg = e.to_string();
            if e.key != key || !msg.contains("test.toml") || !msg.contains(needle) {
                failures.push(format!(
                    "{text:?}: expected key {key} and {needle:?}, got {msg}"
                ));
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }

    #[test]
    fn fault_tables_use_the_inject_grammar() {
        let text = "duration_s = 4.0\n[reference]\nkind = \"joint-elliptic\"\n\n[[fault]]\nkind = \"disturbance\"\njoint = 2\nprofile = \"step\"\namp = 15\nstart = 2\nend = 3\n\n[[fault]]\nkind = \"voltage-corrupt\"\nvalue = \"nan\"\nat = 1.5\n";
        let s = Scenario::from_toml(text, Path::new("f.toml")).unwrap();
        assert_eq!(s.faults.len(), 2);
        assert_eq!(
            s.faults[0],
            faults::parse_inject("disturbance:joint=2,profile=step,amp=15,start=2,end=3", 0)
                .unwrap()
        );
        // The effective configuration keeps them.
        let again = Scenario::from_toml(&s.effective_toml(), Path::new("g.toml")).unwrap();
        assert_eq!(again.faults.len(), 2);
        for (bad, key) in [
            (
                "[[fault]]\nkind = \"disturbance\"\njoint = 9\nprofile = \"step\"\n",
                "fault[0].joint",
            ),
            ("[[fault]]\nkind = \"meteor\"\n", "fault[0].kind"),
            (
                "[[fault]]\nkind = \"controller-kill\"\nat = 9.0\n",
                "fault[0]",
            ),
            (
                "[[fault]]\nkind = \"controller-kill\"\nat = true\n",
                "fault[0].at",
            ),
        ] {
            let t = format!("duration_s = 4.0\n[reference]\nkind = \"joint-elliptic\"\n{bad}");
            let e = Scenario::from_toml(&t, Path::new("f.toml")).unwrap_err();
            assert_eq!(e.key, key, "{e}");
        }
    }
}
