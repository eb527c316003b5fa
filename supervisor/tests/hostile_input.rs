//! Hostile input, property-based (issue #13, point 7): scenario files and `--inject` strings,
//! valid ones mutated (extreme numbers, wrong types, unknown keys) and random ones.
//!
//! Properties: parsing never panics; every rejection names a key (and, for a scenario, the
//! file); every accepted scenario that passes the ANSMC stability check runs 50 ms in-process
//! with a finite state on every tick, or stops with an error that says what failed.

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use puma_controller::stability;
use puma_plant::PlantError;
use puma_record::schedule::Schedule;
use puma_scenario::faults::{parse_inject, FaultSpec, KINDS};
use puma_scenario::{ControllerChoice, Scenario, ScenarioError};
use puma_stack::inprocess::{run_with, InprocessError};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// Simulated time of every run, s.
const RUN_S: f64 = 0.05;
/// Runs are at most this many ticks (a tiny accepted `dt_s` makes 50 ms very long).
const MAX_RUN_TICKS: u64 = 1000;

/// The shipped scenarios: (path, text).
fn sources() -> &'static [(PathBuf, String)] {
    static S: OnceLock<Vec<(PathBuf, String)>> = OnceLock::new();
    S.get_or_init(|| {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        let mut v: Vec<(PathBuf, String)> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .map(|p| {
                let t = std::fs::read_to_string(&p).unwrap();
                (p, t)
            })
            .collect();
        v.sort();
        assert!(!v.is_empty(), "no scenarios in {}", dir.display());
        v
    })
}

/// Every key a scenario file knows: (table, key); "" is the top level.
const KNOWN_KEYS: &[(&str, &str)] = &[
    ("", "name"),
    ("", "description"),
    ("", "duration_s"),
    ("", "dt_s"),
    ("", "seed"),
    ("reference", "kind"),
    ("reference", "q0"),
    ("reference", "qf"),
    ("reference", "alpha"),
    ("reference", "t0_s"),
    ("reference", "period_s"),
    ("reference", "scale_m"),
    ("reference", "centre_x_m"),
    ("reference", "centre_y_m"),
    ("reference", "z_above_shoulder_m"),
    ("reference", "rate_rad_per_s"),
    ("reference", "reach"),
    ("reference", "elbow"),
    ("plant", "delta_m"),
    ("plant", "delta_h"),
    ("plant", "v_max"),
    ("plant", "disturbance"),
    ("plant", "initial_q"),
    ("model", "km"),
    ("model", "ke"),
    ("model", "ra"),
    ("controller", "kind"),
    ("controller.ansmc", "lambda"),
    ("controller.ansmc", "d"),
    ("controller.ansmc", "eta"),
    ("controller.smc", "lambda"),
    ("controller.smc", "k"),
    ("realtime", "max_consecutive_misses"),
    ("realtime", "sched_fifo"),
    ("realtime", "priority_supervisor"),
    ("realtime", "priority_plant"),
    ("realtime", "priority_controller"),
    ("realtime", "pin"),
    ("realtime", "core_supervisor"),
    ("realtime", "core_plant"),
    ("realtime", "core_controller"),
    ("realtime", "mlockall"),
    ("realtime", "timer_slack"),
    ("realtime", "pm_qos"),
    ("realtime", "wake_lead_us"),
];

const TABLES: &[&str] = &[
    "",
    "reference",
    "plant",
    "model",
    "controller",
    "controller.ansmc",
    "controller.smc",
    "realtime",
    "nonsense",
    "controller.nonsense",
];

/// A float as TOML writes it (`nan`, `inf`, `-inf`, else Rust's round-trip form).
fn toml_f64(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x:?}")
    }
}

/// A number as text, TOML-valid or not: extreme literals, random floats and integers.
fn extreme_number() -> impl Strategy<Value = String> {
    let literals: Vec<&'static str> = vec![
        "nan",
        "+nan",
        "-nan",
        "inf",
        "+inf",
        "-inf",
        "1e308",
        "-1e308",
        "1.7976931348623157e308",
        "1e309",
        "5e-324",
        "-5e-324",
        "2.2250738585072014e-308",
        "1e-300",
        "1e30",
        "-1e30",
        "18446744073709551616",
        "18446744073709551615",
        "9223372036854775807",
        "-9223372036854775808",
        "4294967296",
        "4294967295",
        "2147483648",
        "0",
        "0.0",
        "-0.0",
        "-1",
        "-1.0",
        "-1e-9",
        "1",
        "2",
        "1000",
        "1024",
        "0.001",
        "0x7fffffff",
        "0b1",
        "1_000",
        "1e",
        ".5",
    ];
    prop_oneof![
        4 => prop::sample::select(literals).prop_map(String::from),
        2 => any::<f64>().prop_map(toml_f64),
        1 => any::<i64>().prop_map(|i| i.to_string()),
        1 => any::<u64>().prop_map(|i| i.to_string()),
        2 => (-100.0..100.0f64).prop_map(toml_f64),
        1 => (-1e6..1e6f64).prop_map(toml_f64),
    ]
}

/// A value of a wrong (or odd) type.
fn wrong_type() -> impl Strategy<Value = String> {
    let literals: Vec<&'static str> = vec![
        "\"text\"",
        "\"\"",
        "\"nan\"",
        "\"1.0\"",
        "\"ansmc\"",
        "\"all\"",
        "'single'",
        "true",
        "false",
        "[]",
        "[1.0]",
        "[1.0, 2.0, 3.0, 4.0, 5.0]",
        "[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]",
        "[\"a\", \"b\", \"c\", \"d\", \"e\", \"f\"]",
        "[[1.0], [2.0]]",
        "[true, false]",
        "{}",
        "{ a = 1 }",
        "{ kind = \"butterfly\" }",
        "1979-05-27T07:32:00Z",
        "07:32:00",
    ];
    prop::sample::select(literals).prop_map(String::from)
}

/// An array of `n` numbers, extreme or ordinary.
fn array(n: impl Into<prop::collection::SizeRange>) -> impl Strategy<Value = String> {
    prop::collection::vec(
        prop_oneof![2 => extreme_number(), 3 => (-1.0..1.0f64).prop_map(toml_f64)],
        n,
    )
    .prop_map(|v| format!("[{}]", v.join(", ")))
}

/// Any replacement value.
fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        5 => extreme_number(),
        2 => wrong_type(),
        2 => array(6),
        1 => array(0..9),
    ]
}

/// A line `key = value`?
fn key_of(line: &str) -> Option<&str> {
    let t = line.trim_start();
    if t.starts_with('#') || t.starts_with('[') {
        return None;
    }
    let (k, _) = t.split_once('=')?;
    Some(k.trim())
}

/// Insert `key = value` into `table` (created at the end if the file has none).
fn insert_key(text: &str, table: &str, key: &str, value: &str) -> String {
    let line = format!("{key} = {value}");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    if table.is_empty() {
        lines.insert(0, line);
    } else if let Some(i) = lines.iter().position(|l| l.trim() == format!("[{table}]")) {
        lines.insert(i + 1, line);
    } else {
        lines.push(format!("[{table}]"));
        lines.push(line);
    }
    lines.join("\n") + "\n"
}

#[derive(Debug, Clone)]
enum Mutation {
    /// Replace the value of the n-th `key = value` line.
    Replace(prop::sample::Index, String),
    /// Set a known key (maybe absent from the file, maybe given twice).
    Known(usize, String),
    /// Add an unknown key to a table.
    Unknown(usize, String, String),
    /// Append a `[[fault]]` table.
    Fault(String),
    /// Delete the n-th line.
    Delete(prop::sample::Index),
}

fn ident() -> impl Strategy<Value = String> {
    prop::collection::vec(
        prop::sample::select(b"abcdefghijklmnopqrstuvwxyz_0123456789".to_vec()),
        1..14,
    )
    .prop_map(|v| String::from_utf8(v).unwrap())
}

/// A fault value: as the fault grammar wants it, or hostile.
fn fault_value() -> impl Strategy<Value = String> {
    let words: Vec<&'static str> = vec![
        "all",
        "1",
        "2",
        "3",
        "6",
        "7",
        "0",
        "-1",
        "paper",
        "paper-literal",
        "step",
        "sine",
        "impulse",
        "ramp",
        "noise",
        "0.01",
        "0.02",
        "0.5",
        "2",
        "50",
        "51",
        "10000",
        "10001",
        "1000",
        "1001",
        "",
    ];
    prop_oneof![
        3 => prop::sample::select(words).prop_map(String::from),
        3 => extreme_number(),
        1 => ident(),
    ]
}

/// A `[[fault]]` table built from the real kinds and keys (some omitted, some unknown).
fn fault_table() -> impl Strategy<Value = String> {
    let kinds: Vec<&'static str> = KINDS.iter().map(|k| k.kind).chain(["nonsense"]).collect();
    (
        prop::sample::select(kinds),
        prop::collection::vec(
            (
                prop::sample::Index::arbitrary(),
                prop_oneof![
                    3 => fault_value().prop_map(|v| format!("{v:?}")),
                    2 => value(),
                ],
            ),
            0..6,
        ),
        prop::bool::weighted(0.1),
    )
        .prop_map(|(kind, kv, no_kind)| {
            let all_keys: Vec<&str> = KINDS
                .iter()
                .flat_map(|k| k.keys.iter().map(|d| d.key))
                .chain(["kind", "nonsense", "\"\""])
                .collect();
            let own: Vec<&str> = KINDS
                .iter()
                .find(|k| k.kind == kind)
                .map(|k| k.keys.iter().map(|d| d.key).collect())
                .unwrap_or_default();
            let mut s = String::from("\n[[fault]]\n");
            if !no_kind {
                s.push_str(&format!("kind = {kind:?}\n"));
            }
            let mut seen = std::collections::BTreeSet::new();
            for (i, v) in kv {
                let keys = if own.is_empty() || i.index(4) == 0 {
                    &all_keys
                } else {
                    &own
                };
                let k = *i.get(keys);
                if seen.insert(k) {
                    s.push_str(&format!("{k} = {v}\n"));
                }
            }
            s
        })
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        6 => (any::<prop::sample::Index>(), value()).prop_map(|(i, v)| Mutation::Replace(i, v)),
        4 => (0..KNOWN_KEYS.len(), value()).prop_map(|(i, v)| Mutation::Known(i, v)),
        1 => (0..TABLES.len(), ident(), value()).prop_map(|(t, k, v)| Mutation::Unknown(t, k, v)),
        2 => fault_table().prop_map(Mutation::Fault),
        1 => any::<prop::sample::Index>().prop_map(Mutation::Delete),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    match m {
        Mutation::Replace(i, v) => {
            let lines: Vec<&str> = text.lines().collect();
            let keyed: Vec<usize> = (0..lines.len())
                .filter(|&n| key_of(lines[n]).is_some())
                .collect();
            if keyed.is_empty() {
                return text.to_string();
            }
            let n = *i.get(&keyed);
            let k = key_of(lines[n]).unwrap();
            let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
            out[n] = format!("{k} = {v}");
            out.join("\n") + "\n"
        }
        Mutation::Known(i, v) => {
            let (t, k) = KNOWN_KEYS[*i];
            // Replace the key where the file has it, else insert it.
            let lines: Vec<&str> = text.lines().collect();
            let mut table = "";
            for (n, l) in lines.iter().enumerate() {
                let tl = l.trim();
                if tl.starts_with("[[") {
                    table = "\u{0}";
                } else if tl.starts_with('[') {
                    table = tl.trim_matches(|c| c == '[' || c == ']');
                } else if table == t && key_of(l) == Some(k) {
                    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
                    out[n] = format!("{k} = {v}");
                    return out.join("\n") + "\n";
                }
            }
            insert_key(text, t, k, v)
        }
        Mutation::Unknown(t, k, v) => insert_key(text, TABLES[*t], &format!("x{k}"), v),
        Mutation::Fault(f) => format!("{text}{f}"),
        Mutation::Delete(i) => {
            let lines: Vec<&str> = text.lines().collect();
            if lines.is_empty() {
                return String::new();
            }
            let n = i.index(lines.len());
            let mut out = lines.clone();
            out.remove(n);
            out.join("\n") + "\n"
        }
    }
}

/// One numeric mutation of a shipped scenario (extreme numbers, also as six equal ones): more
/// of these are accepted, for the runs.
fn numeric_mutated_scenario() -> impl Strategy<Value = (PathBuf, String)> {
    let number = || {
        prop_oneof![
            3 => extreme_number(),
            2 => extreme_number().prop_map(|v| format!("[{v}, {v}, {v}, {v}, {v}, {v}]")),
            1 => array(6),
        ]
    };
    let m = prop_oneof![
        1 => (any::<prop::sample::Index>(), number()).prop_map(|(i, v)| Mutation::Replace(i, v)),
        2 => (0..KNOWN_KEYS.len(), number()).prop_map(|(i, v)| Mutation::Known(i, v)),
    ];
    (0..sources().len(), prop::collection::vec(m, 1..3)).prop_map(|(i, ms)| {
        let (p, t) = &sources()[i];
        let mut text = t.clone();
        for m in &ms {
            text = apply(&text, m);
        }
        (p.clone(), text)
    })
}

/// A mutated scenario: (path, text).
fn mutated_scenario() -> impl Strategy<Value = (PathBuf, String)> {
    (0..sources().len(), prop::collection::vec(mutation(), 1..4)).prop_map(|(i, ms)| {
        let (p, t) = &sources()[i];
        let mut text = t.clone();
        for m in &ms {
            text = apply(&text, m);
        }
        (p.clone(), text)
    })
}

/// A random text: bytes, ASCII, or `key = value` lines under random tables.
fn random_scenario() -> impl Strategy<Value = String> {
    let line = (
        prop::bool::weighted(0.2),
        prop_oneof![
            3 => prop::sample::select(KNOWN_KEYS.to_vec()).prop_map(|(_, k)| k.to_string()),
            1 => ident(),
        ],
        prop::sample::select(TABLES.to_vec()),
        value(),
    )
        .prop_map(|(header, k, t, v)| {
            if header && !t.is_empty() {
                format!("[{t}]\n{k} = {v}")
            } else {
                format!("{k} = {v}")
            }
        });
    prop_oneof![
        1 => prop::collection::vec(any::<u8>(), 0..300)
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        1 => prop::collection::vec(prop::char::range(' ', '~'), 0..300)
            .prop_map(|c| c.into_iter().collect()),
        1 => prop::collection::vec(
            prop::sample::select(b"[]=\"'.,#\n abc0123456789-+e_".to_vec()),
            0..200,
        )
        .prop_map(|b| String::from_utf8(b).unwrap()),
        3 => prop::collection::vec(line, 0..20).prop_map(|v| v.join("\n")),
    ]
}

/// A value a fault key accepts, or one at the edge of what it accepts.
fn good_value(key: &str, i: &prop::sample::Index) -> String {
    let pool: &[&str] = match key {
        "joint" => &["1", "2", "3", "4", "5", "6", "all"],
        "profile" => &[
            "paper",
            "paper-literal",
            "step",
            "sine",
            "impulse",
            "ramp",
            "noise",
        ],
        "value" => &["nan", "inf", "-inf", "1e308", "-1e308", "5e-324", "0", "40"],
        "mass" => &["0.01", "1", "50", "5e-324", "49.999"],
        "share" => &["0", "1", "0.5", "5e-324"],
        "ticks" => &["1", "2", "49", "1000"],
        "factor" => &["0", "2", "1", "5e-324", "0.5"],
        "inertia" => &["0", "10", "5e-324", "1e308"],
        "com" => &["0.5", "-0.5", "0", "5e-324"],
        "ms" => &["0.001", "10000", "5e-324", "20"],
        "at" | "start" => &["0", "0.01", "0.049", "5e-324", "-0"],
        "end" => &["0.02", "1e308", "0.04", "0.0100001"],
        _ => &[
            "0",
            "1e308",
            "-1e308",
            "5e-324",
            "1",
            "0.5",
            "-0.5",
            "18446744073709551615",
            "1e-300",
            "0.001",
        ],
    };
    i.get(pool).to_string()
}

/// An `--inject` string: from the real kinds and keys, or random.
fn inject_text() -> impl Strategy<Value = String> {
    let kinds: Vec<&'static str> = KINDS
        .iter()
        .map(|k| k.kind)
        .chain(["nonsense", "", " disturbance "])
        .collect();
    let structured = (
        prop::sample::select(kinds),
        prop::collection::vec(
            (
                any::<prop::sample::Index>(),
                prop_oneof![
                    6 => prop::sample::select(vec!["0", "0.01", "0.02", "1", "2", "0.5", "all", "step"])
                        .prop_map(String::from),
                    4 => fault_value(),
                    1 => value(),
                ],
                prop::bool::weighted(0.02),
                prop::bool::weighted(0.6),
            ),
            0..6,
        ),
        prop_oneof![12 => Just(":"), 1 => Just(""), 1 => Just("::"), 1 => Just(": ")],
        prop::bool::weighted(0.05),
        prop::collection::vec(
            (
                any::<prop::sample::Index>(),
                fault_value(),
                prop::bool::weighted(0.7),
            ),
            4,
        ),
        prop::bool::weighted(0.8),
    )
        .prop_map(|(kind, kv, colon, dup, required_values, with_required)| {
            let own: Vec<&str> = KINDS
                .iter()
                .find(|k| k.kind == kind.trim())
                .map(|k| k.keys.iter().map(|d| d.key).collect())
                .unwrap_or_else(|| vec!["at", "nonsense"]);
            let mut seen = std::collections::BTreeSet::new();
            // The kind's required keys first (mostly), then any.
            let mut parts: Vec<String> = Vec::new();
            if with_required {
                if let Some(doc) = KINDS.iter().find(|k| k.kind == kind.trim()) {
                    for (d, (i, v, good)) in
                        doc.keys.iter().filter(|d| d.required).zip(&required_values)
                    {
                        seen.insert(d.key);
                        let v = if *good { good_value(d.key, i) } else { v.clone() };
                        parts.push(format!("{}={v}", d.key));
                    }
                }
            }
            parts.extend(kv
                .into_iter()
                .filter_map(|(i, v, bare, good)| {
                    let k = if i.index(16) == 0 {
                        "nonsense"
                    } else {
                        *i.get(&own)
                    };
                    let v = if good { good_value(k, &i) } else { v };
                    // Each key once, unless testing a repeated one.
                    (seen.insert(k) || dup).then_some((k, v, bare))
                })
                .map(|(k, v, bare)| {
                    if bare {
                        k.to_string()
                    } else {
                        format!("{k}={v}")
                    }
                }));
            format!("{kind}{colon}{}", parts.join(","))
        });
    prop_oneof![
        6 => structured,
        1 => prop::collection::vec(prop::char::range(' ', '~'), 0..80)
            .prop_map(|c| c.into_iter().collect()),
        1 => prop::collection::vec(
            prop::sample::select(b":,=. -+e0123456789anifl".to_vec()),
            0..60,
        )
        .prop_map(|b| String::from_utf8(b).unwrap()),
        1 => prop::collection::vec(any::<u8>(), 0..80)
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
    ]
}

/// Outcome counts of a property, printed at its end.
#[derive(Default)]
struct Tally(Mutex<BTreeMap<String, u64>>);

impl Tally {
    fn add(&self, what: impl Into<String>) {
        *self.0.lock().unwrap().entry(what.into()).or_default() += 1;
    }
    fn print(&self, name: &str) {
        eprintln!("{name}:");
        for (k, n) in self.0.lock().unwrap().iter() {
            eprintln!("    {n:>6}  {k}");
        }
    }
}

/// A scenario rejection must name a key and the file.
fn check_scenario_error(e: &ScenarioError, path: &Path, text: &str) -> Result<(), TestCaseError> {
    prop_assert!(!e.key.is_empty(), "no key in {e:?}\n--- text:\n{text}");
    prop_assert!(
        !e.message.is_empty(),
        "no message in {e:?}\n--- text:\n{text}"
    );
    let shown = e.to_string();
    prop_assert!(
        shown.contains(&path.display().to_string()),
        "{shown:?} does not name {}\n--- text:\n{text}",
        path.display()
    );
    prop_assert!(
        shown.contains(&e.key),
        "{shown:?} does not name its key {:?}",
        e.key
    );
    Ok(())
}

/// Parse and validate; `Some` if the scenario is accepted (also by the stability check).
fn accept(path: &Path, text: &str, tally: &Tally) -> Result<Option<Scenario>, TestCaseError> {
    let s = match Scenario::from_toml(text, path) {
        Ok(s) => s,
        Err(e) => {
            check_scenario_error(&e, path, text)?;
            tally.add(format!("rejected: {}", key_class(&e.key, &e.message)));
            return Ok(None);
        }
    };
    match stability::check(&s) {
        Ok(_) => {
            tally.add("accepted");
            Ok(Some(s))
        }
        Err(e) => {
            check_scenario_error(&e, path, text)?;
            tally.add("rejected by stability::check");
            Ok(None)
        }
    }
}

/// The key without indices, unknown keys together (for the tally).
fn key_class(key: &str, message: &str) -> String {
    if message.contains("unknown") {
        return "(an unknown key)".into();
    }
    let mut s = String::new();
    let mut skip = false;
    for c in key.chars() {
        match c {
            '[' => {
                skip = true;
                s.push_str("[]");
            }
            ']' => skip = false,
            _ if !skip => s.push(c),
            _ => {}
        }
    }
    s
}

/// Run an accepted scenario 50 ms in-process with `injected`: every state finite, or an error
/// that says what failed.
fn check_run(
    s: &Scenario,
    injected: &[FaultSpec],
    text: &str,
    tally: &Tally,
) -> Result<(), TestCaseError> {
    // 50 ms, or MAX_RUN_TICKS steps if a tiny accepted dt_s makes 50 ms too many.
    let duration = if RUN_S / s.dt_s > MAX_RUN_TICKS as f64 {
        tally.add("run: shortened to MAX_RUN_TICKS steps (tiny dt_s)");
        s.dt_s * MAX_RUN_TICKS as f64
    } else {
        RUN_S
    };
    let short = match s.clone().with_duration(duration, "test") {
        Ok(short) => short,
        Err(e) => {
            check_scenario_error(&e, &s.path, text)?;
            tally.add(format!(
                "run: 50 ms rejected: {}",
                key_class(&e.key, &e.message)
            ));
            return Ok(());
        }
    };
    prop_assert!(short.ticks() <= MAX_RUN_TICKS + 1);
    if stability::check(&short).is_err() {
        tally.add("run: 50 ms rejected by stability::check");
        return Ok(());
    }
    let schedule = Schedule::build(&short, injected);
    match run_with(&short, ControllerChoice::Ansmc, &schedule) {
        Ok(rec) => {
            prop_assert_eq!(rec.ticks.len() as u64, short.ticks());
            for t in &rec.ticks {
                prop_assert!(
                    t.state
                        .q
                        .iter()
                        .chain(t.state.qd.iter())
                        .all(|x| x.is_finite()),
                    "non-finite state at tick {}: q {:?} qd {:?}\n--- faults: {:?}\n--- text:\n{}",
                    t.state.seq,
                    t.state.q,
                    t.state.qd,
                    injected,
                    text
                );
            }
            tally.add("run: completed, every state finite");
        }
        Err(e) => {
            let shown = e.to_string();
            prop_assert!(!shown.is_empty());
            // The plant keeps its last finite state and reports a non-finite integration: an
            // honest stop, but an accepted input must not get there (each such case was a
            // missing bound on an input).
            prop_assert!(
                !matches!(e, InprocessError::Plant(PlantError::NonFinite { .. })),
                "{shown}: an accepted input made the integration non-finite\n--- faults: {:?}\n--- text:\n{}",
                injected,
                text
            );
            let class: String = shown
                .chars()
                .map(|c| if c.is_ascii_digit() { '#' } else { c })
                .collect();
            if std::env::var_os("HOSTILE_SHOW").is_some() {
                eprintln!("--- {shown}; faults {injected:?}\n{text}");
            }
            tally.add(format!("run: stopped: {class}"));
        }
    }
    Ok(())
}

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(Config {
        failure_persistence: None,
        ..Config::with_cases(cases)
    })
}

/// Valid scenarios mutated: never a panic; rejections name key and file; a few accepted ones
/// run (about one in 20).
#[test]
fn mutated_scenarios() {
    let tally = Tally::default();
    runner(10000)
        .run(
            &(mutated_scenario(), prop::bool::weighted(0.05)),
            |((path, text), run)| {
                if let Some(s) = accept(&path, &text, &tally)? {
                    if run {
                        check_run(&s, &[], &text, &tally)?;
                    }
                }
                Ok(())
            },
        )
        .unwrap();
    tally.print("mutated_scenarios (10000 cases)");
}

/// Scenarios with extreme numbers: every accepted one runs 50 ms.
#[test]
fn accepted_scenarios_run() {
    let tally = Tally::default();
    runner(10000)
        .run(&numeric_mutated_scenario(), |(path, text)| {
            if let Some(s) = accept(&path, &text, &tally)? {
                check_run(&s, &[], &text, &tally)?;
            }
            Ok(())
        })
        .unwrap();
    tally.print("accepted_scenarios_run (10000 cases)");
}

/// Random text: never a panic; rejections name key and file.
#[test]
fn random_scenarios() {
    let tally = Tally::default();
    let path = Path::new("hostile/random.toml");
    runner(5000)
        .run(&random_scenario(), |text| {
            if let Some(s) = accept(path, &text, &tally)? {
                check_run(&s, &[], &text, &tally)?;
            }
            Ok(())
        })
        .unwrap();
    tally.print("random_scenarios (5000 cases)");
}

/// `--inject` strings: never a panic; rejections name a key; accepted faults that start within
/// 50 ms run on a shipped scenario.
#[test]
fn inject_strings() {
    let tally = Tally::default();
    let bases: Vec<Scenario> = sources()
        .iter()
        .map(|(p, t)| {
            Scenario::from_toml(t, p)
                .unwrap()
                .with_duration(RUN_S, "test")
                .unwrap()
        })
        .collect();
    runner(10000)
        .run(
            &(
                inject_text(),
                0..bases.len(),
                any::<u64>(),
                prop::bool::weighted(0.25),
            ),
            |(text, b, seed, run)| {
                let base = &bases[b];
                let spec = match parse_inject(&text, seed) {
                    Ok(spec) => spec,
                    Err(e) => {
                        prop_assert!(!e.key.is_empty(), "no key in {e:?} for {text:?}");
                        prop_assert!(!e.message.is_empty(), "no message in {e:?} for {text:?}");
                        tally.add(format!("rejected: {}", key_class(&e.key, &e.message)));
                        return Ok(());
                    }
                };
                if let Err(e) = base.validate_fault_time(&spec, "--inject") {
                    prop_assert_eq!(&e.key, "--inject");
                    check_scenario_error(&e, &base.path, &text)?;
                    tally.add("rejected: starts after the run");
                    return Ok(());
                }
                tally.add(format!("accepted: {}", spec.kind()));
                if run {
                    check_run(base, &[spec], &text, &tally)?;
                }
                Ok(())
            },
        )
        .unwrap();
    tally.print("inject_strings (10000 cases)");
}

/// The motor constants at the corners of their accepted range, with the largest step: every
/// run of every shipped scenario stays finite.
#[test]
fn motor_constants_at_the_limits_run() {
    use puma_model::params::PUMA560_MOTORS;
    use puma_scenario::MOTOR_RANGE;
    let tally = Tally::default();
    let arr = |v: [f64; 6], f: f64| {
        let v: Vec<String> = v.iter().map(|x| toml_f64(x * f)).collect();
        format!("[{}]", v.join(", "))
    };
    for (path, text) in sources() {
        for corner in 0..8 {
            for dt in ["0.001", "0.01"] {
                let f = |bit: u32| {
                    if corner & (1 << bit) != 0 {
                        MOTOR_RANGE
                    } else {
                        1.0 / MOTOR_RANGE
                    }
                };
                let mut t = apply(
                    text,
                    &Mutation::Known(
                        KNOWN_KEYS.iter().position(|k| k.1 == "dt_s").unwrap(),
                        dt.into(),
                    ),
                );
                t = insert_key(&t, "model", "km", &arr(PUMA560_MOTORS.km, f(0)));
                t = insert_key(&t, "model", "ke", &arr(PUMA560_MOTORS.ke, f(1)));
                t = insert_key(&t, "model", "ra", &arr(PUMA560_MOTORS.ra, f(2)));
                let s = Scenario::from_toml(&t, path).unwrap();
                match stability::check(&s) {
                    Ok(_) => check_run(&s, &[], &t, &tally).unwrap(),
                    Err(_) => tally.add("rejected by stability::check"),
                }
            }
        }
    }
    tally.print("motor_constants_at_the_limits_run");
}

/// The cases these properties found, kept as plain examples.
#[test]
fn found_cases() {
    // An empty key was reported with an empty key name.
    for text in [":=,=", "controller-kill:=1", "payload:mass=1,=2"] {
        let e = parse_inject(text, 1).unwrap_err();
        assert!(!e.key.is_empty(), "{text:?}: {e:?}");
    }
    // An empty key in a `[[fault]]` table.
    let (path, base) = &sources()[0];
    let e = Scenario::from_toml(
        &format!("{base}\n[[fault]]\nkind = \"controller-kill\"\nat = 0\n\"\" = 1\n"),
        path,
    )
    .unwrap_err();
    assert!(
        e.key.starts_with("fault[0].") && e.key.len() > "fault[0].".len(),
        "{e:?}"
    );
    // A payload inertia of 1.8e19 kg m^2 made the integration non-finite.
    let e = parse_inject("payload:mass=1,inertia=18446744073709551615", 1).unwrap_err();
    assert_eq!(e.key, "inertia");
    // Motor constants 1e17 times the PUMA 560's made the integration non-finite.
    let text = insert_key(base, "model", "ke", "[6e18, 6e18, 6e18, 6e18, 6e18, 6e18]");
    let e = Scenario::from_toml(&text, path).unwrap_err();
    assert_eq!(e.key, "model.ke");
}
