//! Changing a loaded scenario from the command line: `--duration` ([`Scenario::with_duration`])
//! and `--set KEY=VALUE` ([`parse_set`], [`Scenario::with_overrides`]): the effective
//! configuration with the values replaced, loaded again so that every check of the loader
//! applies.

use crate::faults;
use crate::{Scenario, ScenarioError};
use std::path::PathBuf;

impl Scenario {
    /// Override the duration (e.g. `--duration`), re-validating it.
    pub fn with_duration(mut self, duration_s: f64, origin: &str) -> Result<Self, ScenarioError> {
        self.duration_s = duration_s;
        self.validate().map_err(|mut e| {
            if e.key == "duration_s" {
                e.key = origin.to_string();
            }
            e
        })?;
        Ok(self)
    }

    /// This scenario with `KEY=VALUE` overrides (see [`parse_set`]) applied in order, then
    /// loaded again so every check of the loader applies. A key must be one the effective
    /// configuration has (or an optional one the loader accepts: `plant.initial_q`, `model.km`,
    /// `model.ke`, `model.ra`, a fault kind's keys); an integer where a number is expected is
    /// taken as that number. `origin` (e.g. `--set`) names the overrides in errors. The result
    /// keeps the name and path; its `source` is the overridden TOML.
    pub fn with_overrides(
        &self,
        sets: &[(String, toml::Value)],
        origin: &str,
    ) -> Result<Scenario, ScenarioError> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let set_err = |key: &str, message: String| ScenarioError {
            file: PathBuf::from(origin),
            key: key.to_string(),
            message,
        };
        let effective = self.try_effective_toml().map_err(|e| {
            set_err(
                "-",
                format!("cannot write the effective configuration: {e}"),
            )
        })?;
        let mut table: toml::Table = effective.parse().map_err(|e: toml::de::Error| {
            set_err(
                "-",
                format!(
                    "cannot read the effective configuration back: {}",
                    e.message()
                ),
            )
        })?;
        for (key, value) in sets {
            let path = parse_key(key).map_err(|m| set_err(key, m))?;
            set_in(&mut table, &path, "", value.clone()).map_err(|m| set_err(key, m))?;
        }
        let text = toml::to_string(&table).map_err(|e| {
            set_err(
                "-",
                format!("cannot write the overridden configuration: {e}"),
            )
        })?;
        Scenario::from_toml(&text, &self.path).map_err(|mut e| {
            // Line numbers would point into the generated text, not into anything the user wrote.
            e.message = strip_line(&e.message).to_string();
            if let Some((k, v)) = sets.iter().rev().find(|(k, _)| related(k, &e.key)) {
                e.message = format!("{} (given by {origin} {k}={v})", e.message);
            }
            e
        })
    }
}

/// What `--set` accepts.
const SET_ACCEPTED: &str = "accepted KEY=VALUE, e.g. controller.ansmc.eta=10 or fault[0].mass=1.5 \
                            (KEY: dotted names of [A-Za-z0-9_-], an index as name[N]; VALUE: a TOML \
                            value, or else a bare string)";

/// Parse one `KEY=VALUE` override (`--set`): split at the first `=`; KEY is a dotted path of
/// names (`[A-Za-z0-9_-]+`, each optionally indexed as `name[N]`, e.g. `fault[0].mass`);
/// VALUE is a TOML value (`10`, `10.5`, `[1, 2, 3, 4, 5, 6]`, `true`, `"text"`), or else a bare
/// string (`controller.kind=smc`). `origin` (e.g. `--set`) names it in errors.
pub fn parse_set(text: &str, origin: &str) -> Result<(String, toml::Value), ScenarioError> {
    let err = |key: &str, message: String| ScenarioError {
        file: PathBuf::from(origin),
        key: key.to_string(),
        message,
    };
    let Some((key, value)) = text.split_once('=') else {
        return Err(err(text, format!("no `=`: {SET_ACCEPTED}")));
    };
    let key = key.trim();
    parse_key(key).map_err(|m| err(if key.is_empty() { text } else { key }, m))?;
    let value = value.trim();
    let parsed = format!("v = {value}")
        .parse::<toml::Table>()
        .ok()
        .filter(|t| t.len() == 1)
        .and_then(|mut t| t.remove("v"));
    let value = parsed.unwrap_or_else(|| toml::Value::String(value.to_string()));
    Ok((key.to_string(), value))
}

/// One name of a dotted key, with its index if any (`fault[0]`).
#[derive(Debug, Clone, PartialEq)]
struct KeySegment {
    name: String,
    index: Option<usize>,
}

fn parse_key(key: &str) -> Result<Vec<KeySegment>, String> {
    if key.is_empty() {
        return Err(format!("empty key: {SET_ACCEPTED}"));
    }
    let name_ok = |n: &str| {
        !n.is_empty()
            && n.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    };
    key.split('.')
        .map(|seg| {
            let (name, index) = match seg.split_once('[') {
                None => (seg, None),
                Some((name, rest)) => {
                    let digits = rest
                        .strip_suffix(']')
                        .filter(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()));
                    let index = digits.and_then(|d| d.parse::<usize>().ok());
                    match index {
                        Some(i) => (name, Some(i)),
                        None => {
                            return Err(format!("bad index in `{seg}`: {SET_ACCEPTED}"));
                        }
                    }
                }
            };
            if name_ok(name) {
                Ok(KeySegment {
                    name: name.to_string(),
                    index,
                })
            } else {
                Err(format!("bad name `{seg}`: {SET_ACCEPTED}"))
            }
        })
        .collect()
}

/// Keys the loader accepts at a level (indices left out: `fault` for a `[[fault]]` table) that
/// the effective configuration leaves out when unset, and whether they take numbers.
fn optional_keys(level: &str, table: &toml::Table) -> (Vec<&'static str>, bool) {
    match level {
        "" => (vec!["fault"], false),
        "plant" => (vec!["initial_q"], true),
        "model" => (vec!["km", "ke", "ra"], true),
        "fault" => {
            let kind = table.get("kind").and_then(toml::Value::as_str);
            let keys = faults::KINDS
                .iter()
                .find(|k| Some(k.kind) == kind)
                .map(|k| k.keys.iter().map(|d| d.key).collect())
                .unwrap_or_default();
            (keys, false)
        }
        _ => (Vec::new(), false),
    }
}

/// Set `path` (relative to `table`, which sits at `shown`, e.g. `controller.ansmc` or
/// `fault[0]`) to `value`. The error is a message; the caller names the key.
fn set_in(
    table: &mut toml::Table,
    path: &[KeySegment],
    shown: &str,
    value: toml::Value,
) -> Result<(), String> {
    let Some((seg, rest)) = path.split_first() else {
        return Err(format!("empty key: {SET_ACCEPTED}"));
    };
    let here = if shown.is_empty() {
        seg.name.clone()
    } else {
        format!("{shown}.{}", seg.name)
    };
    if !table.contains_key(&seg.name) {
        let (optional, numeric) = optional_keys(&level_of(shown), table);
        if !optional.contains(&seg.name.as_str()) {
            return Err(no_such_key(table, &optional, shown));
        }
        if let Some(i) = seg.index {
            return Err(format!(
                "index {i} is out of range: the scenario has no {} entries",
                seg.name
            ));
        }
        if rest.is_empty() {
            let value = if numeric { to_float(value) } else { value };
            table.insert(seg.name.clone(), value);
            return Ok(());
        }
        table.insert(seg.name.clone(), toml::Value::Table(toml::Table::new()));
    }
    let mut slot = table
        .get_mut(&seg.name)
        .ok_or_else(|| "no such key".to_string())?;
    let mut here = here;
    if let Some(i) = seg.index {
        slot = index_into(slot, i, &here)?;
        here = format!("{here}[{i}]");
    }
    if rest.is_empty() {
        *slot = if takes_float(slot) {
            to_float(value)
        } else {
            value
        };
        return Ok(());
    }
    match slot {
        toml::Value::Table(inner) => set_in(inner, rest, &here, value),
        other => Err(format!(
            "{here} is {}, not a table: it has no keys below it",
            type_words(other)
        )),
    }
}

/// The level of a place as [`optional_keys`] names it: its names without indices
/// (`fault[0]` is `fault`).
fn level_of(shown: &str) -> String {
    shown
        .split('.')
        .filter(|s| !s.is_empty())
        .map(|s| s.split('[').next().unwrap_or(s))
        .collect::<Vec<_>>()
        .join(".")
}

/// The error of a key that `table` (at `shown`) does not have and does not accept: every key
/// it accepts there.
fn no_such_key(table: &toml::Table, optional: &[&str], shown: &str) -> String {
    let mut accepted: Vec<&str> = table.keys().map(String::as_str).collect();
    accepted.extend(optional.iter().copied());
    accepted.sort_unstable();
    accepted.dedup();
    let place = match shown {
        "" => "at the top level".to_string(),
        s if s.contains('[') => format!("in {s}"),
        s => format!("in [{s}]"),
    };
    format!("no such key; accepted {place}: {}", accepted.join(", "))
}

/// Entry `i` of the array `slot` (the value of `here`).
fn index_into<'a>(
    slot: &'a mut toml::Value,
    i: usize,
    here: &str,
) -> Result<&'a mut toml::Value, String> {
    let toml::Value::Array(items) = slot else {
        return Err(format!(
            "{here} is {}, not an array: an index is accepted only on arrays",
            type_words(slot)
        ));
    };
    let n = items.len();
    items.get_mut(i).ok_or_else(|| {
        format!(
            "index {i} is out of range: {here} has {n} entries (accepted {})",
            if n == 0 {
                "none".to_string()
            } else {
                format!("{here}[0] to {here}[{}]", n - 1)
            }
        )
    })
}

/// The value is a number, or an array of numbers (a per-joint gain, a joint vector).
fn takes_float(v: &toml::Value) -> bool {
    match v {
        toml::Value::Float(_) => true,
        toml::Value::Array(a) => !a.is_empty() && a.iter().all(toml::Value::is_float),
        _ => false,
    }
}

/// Integers (alone or in an array) as floats.
fn to_float(v: toml::Value) -> toml::Value {
    match v {
        toml::Value::Integer(n) => toml::Value::Float(n as f64),
        toml::Value::Array(a) => toml::Value::Array(
            a.into_iter()
                .map(|x| match x {
                    toml::Value::Integer(n) => toml::Value::Float(n as f64),
                    other => other,
                })
                .collect(),
        ),
        other => other,
    }
}

fn type_words(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) | toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// One key is the other, or lies below it (`fault[0]` and `fault[0].at`).
fn related(a: &str, b: &str) -> bool {
    let below = |x: &str, y: &str| {
        x.strip_prefix(y)
            .is_some_and(|rest| rest.starts_with('.') || rest.starts_with('['))
    };
    a == b || below(a, b) || below(b, a)
}

/// A loader message without its ` (line N)` suffix.
fn strip_line(message: &str) -> &str {
    if let Some(i) = message.rfind(" (line ") {
        let tail = &message[i + " (line ".len()..];
        if let Some(digits) = tail.strip_suffix(')') {
            if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
                return &message[..i];
            }
        }
    }
    message
}

#[cfg(test)]
mod tests {
    use crate::faults;
    use crate::test_support::{assert_same, built_in, set, with_faults};
    use crate::*;
    use std::path::Path;

    #[test]
    fn set_changes_exactly_that_value() {
        let s = built_in(1);
        let (key, value) = parse_set(" controller.ansmc.eta = 10 ", "--set").unwrap();
        assert_eq!(key, "controller.ansmc.eta");
        assert_eq!(value, toml::Value::Integer(10));
        let r = s.with_overrides(&[(key, value)], "--set").unwrap();
        let mut expected = s.clone();
        expected.controller.ansmc.eta = JointGains::uniform(10.0);
        assert_same(&expected, &r);
        assert_ne!(r.source, s.source);
        assert_same(&Scenario::from_toml(&r.source, &s.path).unwrap(), &r);

        let r = set(
            &s,
            &[
                "controller.smc.k=[1,2,3,4,5,6]",
                "controller.ansmc.lambda[3]=7",
                "controller.kind=smc",
                "plant.delta_m=0.25",
                "plant.initial_q=[0, 0.1, 0, 0, 0, 0]",
                "model.km=[0.2082, 0.2060, 0.2020, 0.0752, 0.0713, 0.0686]",
                "reference.alpha=0.25",
                "description=\"a = b\"",
            ],
        )
        .unwrap();
        let mut expected = s.clone();
        expected.controller.smc.k = JointGains([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        expected.controller.ansmc.lambda.0[3] = 7.0;
        expected.controller.kind = ControllerChoice::Smc;
        expected.plant.delta_m = 0.25;
        expected.plant.initial_q = Some([0.0, 0.1, 0.0, 0.0, 0.0, 0.0]);
        expected.model.km = Some([0.2082, 0.2060, 0.2020, 0.0752, 0.0713, 0.0686]);
        if let ReferenceSpec::JointElliptic(j) = &mut expected.reference {
            j.alpha = 0.25;
        }
        expected.description = "a = b".into();
        assert_same(&expected, &r);

        let r = set(&s, &["duration_s=inf"]).unwrap();
        assert_eq!(r.duration_s, f64::INFINITY);
    }

    #[test]
    fn fault_table_keys_are_overridden() {
        let s = with_faults();
        let r = set(&s, &["fault[0].mass=1.5"]).unwrap();
        assert_eq!(
            r.faults[0],
            faults::parse_inject("payload:mass=1.5,at=3", s.seed).unwrap()
        );
        assert_eq!(r.faults[1], s.faults[1]);
        // A key of the kind the table leaves out.
        let r = set(&s, &["fault[0].com=0.1", "fault[1].end=3.5"]).unwrap();
        assert_eq!(
            r.faults[0],
            faults::parse_inject("payload:mass=2.5,at=3,com=0.1", s.seed).unwrap()
        );
        assert_eq!(r.faults[1].interval(), (2.0, 3.5));
        // The fault grammar's own check, naming the key.
        let e = set(&s, &["fault[0].mass=100"]).unwrap_err();
        assert_eq!(e.key, "fault[0].mass", "{e}");
        assert!(
            e.message.contains("(given by --set fault[0].mass=100)"),
            "{e}"
        );
        let e = set(&s, &["fault[0].at=9"]).unwrap_err();
        assert_eq!(e.key, "fault[0]", "{e}");
        assert!(
            e.message.contains("after the end of the run")
                && e.message.ends_with("(given by --set fault[0].at=9)"),
            "{e}"
        );
    }

    #[test]
    fn override_errors_name_the_key() {
        let plain = built_in(1);
        let faulty = with_faults();
        let cases: [(&Scenario, &str, &str, &str, &str); 11] = [
            (
                &plain,
                "controller.ansmc.etaa=10",
                "--set",
                "controller.ansmc.etaa",
                "no such key; accepted in [controller.ansmc]: d, eta, friction_epsilon, \
                 friction_feedforward, gravity_feedforward, lambda",
            ),
            (
                &plain,
                "bogus=1",
                "--set",
                "bogus",
                "accepted at the top level: controller, description, dt_s, duration_s, fault,",
            ),
            (
                &faulty,
                "fault[0].masss=1",
                "--set",
                "fault[0].masss",
                "accepted in fault[0]: at, com, inertia, kind, mass",
            ),
            (
                &faulty,
                "fault[2].mass=1",
                "--set",
                "fault[2].mass",
                "index 2 is out of range: fault has 2 entries (accepted fault[0] to fault[1])",
            ),
            (
                &plain,
                "fault[0].mass=1",
                "--set",
                "fault[0].mass",
                "out of range: the scenario has no fault entries",
            ),
            (
                &plain,
                "controller.smc.k[6]=1",
                "--set",
                "controller.smc.k[6]",
                "out of range",
            ),
            (
                &plain,
                "dt_s[0]=1",
                "--set",
                "dt_s[0]",
                "dt_s is a number, not an array",
            ),
            (
                &plain,
                "dt_s.x=1",
                "--set",
                "dt_s.x",
                "dt_s is a number, not a table",
            ),
            (
                &plain,
                "dt_s=\"x\"",
                "scenarios/joint-uncertain.toml",
                "dt_s",
                "invalid type: string \"x\", expected f64 (given by --set dt_s=\"x\")",
            ),
            (
                &plain,
                "controller.kind=pid",
                "scenarios/joint-uncertain.toml",
                "controller.kind",
                "unknown variant `pid`",
            ),
            (
                &plain,
                "plant.disturbance=3",
                "scenarios/joint-uncertain.toml",
                "plant.disturbance",
                "wanted string or table (given by --set plant.disturbance=3)",
            ),
        ];
        let mut failures = Vec::new();
        for (s, text, file, key, needle) in cases {
            match set(s, &[text]) {
                Ok(_) => failures.push(format!("{text}: accepted")),
                Err(e) => {
                    if e.key != key
                        || e.file != Path::new(file)
                        || !e.message.contains(needle)
                        || e.message.contains("(line ")
                    {
                        failures.push(format!(
                            "{text}: expected {file}, {key}, {needle:?}; got {e}"
                        ));
                    }
                }
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }

    #[test]
    fn out_of_range_values_give_the_loaders_error() {
        let s = built_in(1);
        for (text, key, needle) in [
            (
                "dt_s=-0.001",
                "dt_s",
                "-0.001 is out of range: accepted 0.0001 to 0.01 s (0.1 to 10 ms)",
            ),
            (
                "plant.delta_m=-5",
                "plant.delta_m",
                "accepted -0.9 < delta_m <= 10",
            ),
            (
                "controller.ansmc.eta=0",
                "controller.ansmc.eta",
                "accepted a finite number > 0",
            ),
            (
                "realtime.priority_plant=0",
                "realtime.priority_plant",
                "accepted 1..=99",
            ),
            ("duration_s=0", "duration_s", "accepted > 0 s"),
        ] {
            let e = set(&s, &[text]).unwrap_err();
            assert_eq!(e.key, key, "{e}");
            assert_eq!(e.file, s.path, "{e}");
            assert!(e.message.contains(needle), "{e}");
            assert!(
                e.message.contains(&format!("(given by --set {text})")),
                "{e}"
            );
        }
    }

    #[test]
    fn set_syntax() {
        for (text, key, value) in [
            (
                "plant.delta_m=0.1",
                "plant.delta_m",
                toml::Value::Float(0.1),
            ),
            ("seed = 7", "seed", toml::Value::Integer(7)),
            (
                "realtime.pin=false",
                "realtime.pin",
                toml::Value::Boolean(false),
            ),
            (
                "controller.kind=smc",
                "controller.kind",
                toml::Value::String("smc".into()),
            ),
            (
                "description=\"x=y\"",
                "description",
                toml::Value::String("x=y".into()),
            ),
            (
                "description=x=y",
                "description",
                toml::Value::String("x=y".into()),
            ),
            (
                "description=",
                "description",
                toml::Value::String(String::new()),
            ),
            (
                "fault[0].value=nan",
                "fault[0].value",
                toml::Value::Float(f64::NAN),
            ),
            (
                "controller.smc.k=[1,2,3,4,5,6]",
                "controller.smc.k",
                toml::Value::Array((1..=6).map(toml::Value::Integer).collect()),
            ),
        ] {
            let (k, v) = parse_set(text, "--set").unwrap();
            assert_eq!(k, key);
            // NaN != NaN: compare the TOML text.
            assert_eq!(v.to_string(), value.to_string(), "{text}");
        }
        for (text, key) in [
            ("controller.ansmc.eta", "controller.ansmc.eta"),
            ("=10", "=10"),
            (" =10", " =10"),
            ("controller..eta=10", "controller..eta"),
            ("controller.ansmc.=10", "controller.ansmc."),
            ("fault[x].mass=1", "fault[x].mass"),
            ("fault[0.mass=1", "fault[0.mass"),
            ("fault[].mass=1", "fault[].mass"),
            ("fault[0]x.mass=1", "fault[0]x.mass"),
            (
                "fault[99999999999999999999999].mass=1",
                "fault[99999999999999999999999].mass",
            ),
            ("plant delta_m=1", "plant delta_m"),
            ("plant.délta=1", "plant.délta"),
        ] {
            let e = parse_set(text, "--set").unwrap_err();
            assert_eq!(e.file, Path::new("--set"), "{e}");
            assert_eq!(e.key, key, "{e}");
            assert!(
                e.message
                    .contains("KEY=VALUE, e.g. controller.ansmc.eta=10"),
                "{e}"
            );
        }
    }

    #[test]
    fn odd_overrides_do_not_panic() {
        let plain = built_in(2);
        let faulty = with_faults();
        let values = [
            "1",
            "-1",
            "1e400",
            "nan",
            "-inf",
            "\"\"",
            "[]",
            "[1, \"a\"]",
            "{}",
            "{a = 1}",
            "[[1]]",
            "1979-05-27",
            "true",
            "x",
            "[{kind = \"payload\", mass = 1}]",
        ];
        let keys = [
            "name",
            "seed",
            "duration_s",
            "dt_s",
            "reference",
            "reference.kind",
            "plant",
            "plant.initial_q",
            "model",
            "model.ke",
            "controller.ansmc.d[0]",
            "realtime",
            "realtime.core_plant",
            "fault",
            "fault[0]",
            "fault[0].kind",
            "fault[1].at",
        ];
        // Deep nesting: refused or taken as a string, never a crash.
        for deep in [
            "[".repeat(100_000),
            format!("{}{}", "[".repeat(200), "]".repeat(200)),
        ] {
            let parsed = parse_set(&format!("seed={deep}"), "--set");
            if let Ok(sets) = parsed {
                let _ = plain.with_overrides(&[sets], "--set");
            }
        }
        for s in [&plain, &faulty] {
            for k in keys {
                for v in values {
                    if let Ok(sets) = parse_set(&format!("{k}={v}"), "--set") {
                        let _ = s.with_overrides(&[sets], "--set");
                    }
                }
            }
        }
    }
}
