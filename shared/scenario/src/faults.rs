//! Faults a run can inject, and their one grammar: `KIND:key=value,...` on the command line
//! (`--inject`, repeatable) and the same keys in a scenario's `[[fault]]` tables (with
//! `kind = "..."`). Times are seconds of simulated time.

use puma_model::disturbance::{DisturbanceEntry, ProfileKind, ALL_JOINTS};
use puma_model::N_JOINTS;
use std::collections::BTreeMap;

/// A fault could not be understood: names the key and what is accepted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct FaultError {
    /// The key (or `kind`, or `-` for the whole text).
    pub key: String,
    /// What is wrong and what is accepted.
    pub message: String,
}

fn err(key: &str, message: impl Into<String>) -> FaultError {
    FaultError {
        key: key.to_string(),
        message: message.into(),
    }
}

/// One injected fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultSpec {
    /// Disturbance torque on one joint or all, sent to the plant at run time.
    Disturbance(DisturbanceEntry),
    /// A payload added to link 6 (plant only) from `at`.
    Payload {
        /// Mass, kg.
        mass: f64,
        /// Centre of mass along the flange axis (link-6 z), m.
        com_z: f64,
        /// Moment of inertia about its centre of mass (each axis), kg m^2.
        inertia: f64,
        /// From, s.
        at: f64,
    },
    /// Joint `joint`'s motor keeps only `factor` of its gain from `at`.
    MotorGain {
        /// Joint index 0..6.
        joint: usize,
        /// Remaining share of the gain.
        factor: f64,
        /// From, s.
        at: f64,
    },
    /// The supervisor kills the controller process at `at`.
    ControllerKill {
        /// When, s.
        at: f64,
    },
    /// The controller stops answering for `ms` milliseconds at `at`.
    ControllerStall {
        /// When, s.
        at: f64,
        /// How long, ms.
        ms: f64,
    },
    /// The supervisor kills the plant process at `at`.
    PlantKill {
        /// When, s.
        at: f64,
    },
    /// The plant stops answering for `ms` milliseconds at `at` (it sleeps when the tick comes).
    PlantStall {
        /// When, s.
        at: f64,
        /// How long, ms.
        ms: f64,
    },
    /// The supervisor itself stops for `ms` milliseconds before the release at `at`: every
    /// period the plant then goes without a new command is held.
    SupervisorStall {
        /// When, s.
        at: f64,
        /// How long, ms.
        ms: f64,
    },
    /// Each voltage reaches the plant `ticks` ticks late in `[start, end)` (a transport delay
    /// in the loop: the command applied at tick k is the one computed at tick k - ticks).
    VoltageDelay {
        /// Delay, ticks.
        ticks: u32,
        /// From, s.
        start: f64,
        /// Until, s.
        end: f64,
    },
    /// A share of the voltages is never sent in `[start, end)` (seeded).
    VoltageDrop {
        /// Share 0..1.
        share: f64,
        /// From, s.
        start: f64,
        /// Until, s.
        end: f64,
        /// Seed.
        seed: u64,
    },
    /// The voltage of the tick at `at` is replaced by `value` V on every joint.
    VoltageCorrupt {
        /// The value (NaN, +-inf or a number).
        value: f64,
        /// When, s.
        at: f64,
    },
    /// A remote controller's link (`--controller-remote`) delays each voltage by `ms` in
    /// `[at, at + duration)`, applied on the plant's side.
    LinkDelay {
        /// From, s.
        at: f64,
        /// Delay, ms.
        ms: f64,
        /// How long, s (infinite: to the end of the run).
        duration: f64,
    },
    /// A remote controller's link loses a share `p` of the voltages in `[at, at + duration)`
    /// (seeded), on the plant's side.
    LinkDrop {
        /// From, s.
        at: f64,
        /// Share lost, 0..1.
        p: f64,
        /// How long, s (infinite: to the end of the run).
        duration: f64,
        /// Seed.
        seed: u64,
    },
}

/// A key of a fault kind: name, whether required, what it accepts, an example value.
#[derive(Debug, Clone, Copy)]
pub struct KeyDoc {
    /// Key.
    pub key: &'static str,
    /// Required?
    pub required: bool,
    /// What it accepts.
    pub accepts: &'static str,
}

/// A fault kind: name, keys, what it does, an example.
#[derive(Debug, Clone, Copy)]
pub struct KindDoc {
    /// Kind.
    pub kind: &'static str,
    /// What it does.
    pub what: &'static str,
    /// Keys.
    pub keys: &'static [KeyDoc],
    /// Example for `--inject`.
    pub example: &'static str,
}

const fn k(key: &'static str, required: bool, accepts: &'static str) -> KeyDoc {
    KeyDoc {
        key,
        required,
        accepts,
    }
}

/// Every kind with its keys.
pub const KINDS: [KindDoc; 13] = [
    KindDoc {
        kind: "disturbance",
        what: "a disturbance torque on one joint or all, sent to the plant at run time (overlapping ones add up)",
        keys: &[
            k("joint", true, "1..6 or all"),
            k("profile", true, "paper | paper-literal | step | sine | impulse | ramp | noise"),
            k("amp", false, "N m (step, sine, impulse, ramp's final value, noise RMS); paper, paper-literal: a scale of eq. 29 (0: 1, the paper's); default 0"),
            k("start", false, "s, >= 0; default 0"),
            k("end", false, "s, > start; default: the end of the run"),
            k("freq", false, "Hz > 0 (sine: frequency; noise: bandwidth); default 1 (sine), 20 (noise)"),
            k("phase", false, "rad (sine); default 0"),
            k("width", false, "s > 0 (impulse); default 0.01"),
            k("seed", false, "integer (noise); default: the scenario's seed"),
        ],
        example: "disturbance:joint=2,profile=step,amp=15,start=2,end=3",
    },
    KindDoc {
        kind: "payload",
        what: "a payload added to link 6 (plant only; the controller keeps its nominal model)",
        keys: &[
            k("mass", true, "kg, >= 0 and <= 50 (0: none)"),
            k("at", false, "s, >= 0; default 0"),
            k("com", false, "m along the flange axis, |com| <= 0.5; default 0.05"),
            k("inertia", false, "kg m^2 about its centre of mass, >= 0 and <= 10; default that of a 5 cm solid sphere"),
        ],
        example: "payload:mass=2.5,at=3",
    },
    KindDoc {
        kind: "motor-gain",
        what: "a motor losing a share of its gain (torque per volt) on one joint",
        keys: &[k("joint", true, "1..6"), k("factor", true, "remaining share, 0..=2"), k("at", false, "s, >= 0; default 0")],
        example: "motor-gain:joint=3,factor=0.5,at=4",
    },
    KindDoc {
        kind: "controller-kill",
        what: "the supervisor kills the controller process (SIGKILL): the run goes to safe stop",
        keys: &[k("at", true, "s, >= 0")],
        example: "controller-kill:at=2",
    },
    KindDoc {
        kind: "controller-stall",
        what: "the controller stops answering for a while (realtime: deadline misses)",
        keys: &[k("at", true, "s, >= 0"), k("ms", true, "ms, > 0 and <= 10000")],
        example: "controller-stall:at=2,ms=30",
    },
    KindDoc {
        kind: "plant-kill",
        what: "the supervisor kills the plant process (SIGKILL): the run goes to safe stop, with nothing left to apply voltages or brakes (process modes only)",
        keys: &[k("at", true, "s, >= 0")],
        example: "plant-kill:at=2",
    },
    KindDoc {
        kind: "plant-stall",
        what: "the plant process stops answering for a while (realtime: deadline misses; realtime.max_consecutive_misses of them: safe stop; process modes only)",
        keys: &[k("at", true, "s, >= 0"), k("ms", true, "ms, > 0 and <= 10000")],
        example: "plant-stall:at=2,ms=5",
    },
    KindDoc {
        kind: "supervisor-stall",
        what: "the supervisor itself stops for a while before a release (realtime: the releases it finds more than a period late are skipped, and every period the plant goes without a new command is a held tick; realtime.max_consecutive_misses of them in a row: safe stop; process modes only)",
        keys: &[k("at", true, "s, >= 0"), k("ms", true, "ms, > 0 and <= 10000")],
        example: "supervisor-stall:at=2,ms=5",
    },
    KindDoc {
        kind: "voltage-delay",
        what: "each voltage reaches the plant n ticks late (a transport delay in the loop)",
        keys: &[k("ticks", true, "1..=1000"), k("start", false, "s, >= 0; default 0"), k("end", false, "s, > start; default: the end of the run")],
        example: "voltage-delay:ticks=5,start=2,end=4",
    },
    KindDoc {
        kind: "voltage-drop",
        what: "a share of the voltage samples is never sent (seeded)",
        keys: &[
            k("share", true, "0..=1"),
            k("start", false, "s, >= 0; default 0"),
            k("end", false, "s, > start; default: the end of the run"),
            k("seed", false, "integer; default: the scenario's seed"),
        ],
        example: "voltage-drop:share=0.2,start=2,end=3,seed=7",
    },
    KindDoc {
        kind: "voltage-corrupt",
        what: "one voltage sample replaced by a bad value on every joint (the plant must reject or saturate it)",
        keys: &[k("value", true, "nan | inf | -inf | a number (V)"), k("at", true, "s, >= 0")],
        example: "voltage-corrupt:value=nan,at=2",
    },
    KindDoc {
        kind: "link-delay",
        what: "the link to a remote controller (--controller-remote) delays each voltage, on the plant's side (realtime: misses once the delay passes the slack; safe stop)",
        keys: &[
            k("at", false, "s, >= 0; default 0"),
            k("ms", true, "ms, > 0 and <= 10000"),
            k("for", false, "s, > 0; default: to the end of the run"),
        ],
        example: "link-delay:at=2,ms=2,for=1",
    },
    KindDoc {
        kind: "link-drop",
        what: "the link to a remote controller (--controller-remote) loses a share of the voltages, on the plant's side (seeded)",
        keys: &[
            k("at", false, "s, >= 0; default 0"),
            k("p", true, "0..=1"),
            k("for", false, "s, > 0; default: to the end of the run"),
            k("seed", false, "integer; default: the scenario's seed"),
        ],
        example: "link-drop:at=2,p=0.01,for=3",
    },
];

/// The text of `puma-supervisor faults`.
pub fn describe_kinds() -> String {
    let mut s = String::from(
        "Faults: --inject KIND:key=value,... (repeatable), or in a scenario file\n  [[fault]]\n  kind = \"KIND\"\n  key = value\nTimes are seconds of simulated time.\n\n",
    );
    for d in KINDS {
        s.push_str(&format!("{}: {}\n", d.kind, d.what));
        for key in d.keys {
            s.push_str(&format!(
                "    {:<9}{} {}\n",
                key.key,
                if key.required {
                    "(required)"
                } else {
                    "          "
                },
                key.accepts
            ));
        }
        s.push_str(&format!("    example: --inject {}\n\n", d.example));
    }
    s
}

/// Parse `--inject KIND:key=value,...`. `seed` is the scenario's (the default of seeded keys).
pub fn parse_inject(text: &str, seed: u64) -> Result<FaultSpec, FaultError> {
    let (kind, rest) = text.split_once(':').ok_or_else(|| {
        err(
            "-",
            format!(
                "{text:?} is not KIND:key=value,...; kinds: {}",
                kind_names()
            ),
        )
    })?;
    let mut map = BTreeMap::new();
    for part in rest.split(',').filter(|p| !p.trim().is_empty()) {
        let (k, v) = part
            .split_once('=')
            .ok_or_else(|| err("-", format!("{part:?} is not key=value")))?;
        let k = k.trim();
        if k.is_empty() {
            return Err(err("-", format!("{part:?} has no key before '='")));
        }
        if map.insert(k.to_string(), v.trim().to_string()).is_some() {
            return Err(err(k, "given twice"));
        }
    }
    build(kind.trim(), &map, seed)
}

/// Parse a `[[fault]]` table (`kind` plus the same keys; numbers or strings).
pub fn parse_table(table: &BTreeMap<String, String>, seed: u64) -> Result<FaultSpec, FaultError> {
    let kind = table
        .get("kind")
        .ok_or_else(|| err("kind", format!("missing; accepted: {}", kind_names())))?;
    let mut map = table.clone();
    map.remove("kind");
    build(kind, &map, seed)
}

fn kind_names() -> String {
    KINDS.iter().map(|k| k.kind).collect::<Vec<_>>().join(", ")
}

struct Keys<'a> {
    map: &'a BTreeMap<String, String>,
}

impl Keys<'_> {
    fn raw(&self, key: &str) -> Option<&str> {
        self.map.get(key).map(String::as_str)
    }

    fn num(
        &self,
        key: &str,
        default: Option<f64>,
        accepts: &str,
        ok: impl Fn(f64) -> bool,
    ) -> Result<f64, FaultError> {
        match self.raw(key) {
            None => default.ok_or_else(|| err(key, format!("missing; accepted: {accepts}"))),
            Some(v) => {
                let x: f64 = v
                    .parse()
                    .map_err(|_| err(key, format!("{v:?} is not a number; accepted: {accepts}")))?;
                if x.is_finite() && ok(x) {
                    Ok(x)
                } else {
                    Err(err(
                        key,
                        format!("{v} is out of range; accepted: {accepts}"),
                    ))
                }
            }
        }
    }

    fn int(&self, key: &str, default: Option<u64>, accepts: &str) -> Result<u64, FaultError> {
        match self.raw(key) {
            None => default.ok_or_else(|| err(key, format!("missing; accepted: {accepts}"))),
            Some(v) => v.parse().map_err(|_| {
                err(
                    key,
                    format!("{v:?} is not a non-negative integer; accepted: {accepts}"),
                )
            }),
        }
    }

    /// A time, s, >= 0.
    fn time(&self, key: &str, default: Option<f64>) -> Result<f64, FaultError> {
        self.num(key, default, "s, >= 0", |x| x >= 0.0)
    }

    /// `[start, end)`, s: `start` from 0 (the default), `end` after it (default: the end of
    /// the run, infinite).
    fn interval(&self) -> Result<(f64, f64), FaultError> {
        let start = self.time("start", Some(0.0))?;
        let end = self
            .num("end", Some(f64::INFINITY), "s, > start", |x| x > start)
            .or_else(|e| {
                // INFINITY is the default only; an explicit value must be finite.
                if self.raw("end").is_none() {
                    Ok(f64::INFINITY)
                } else {
                    Err(e)
                }
            })?;
        Ok((start, end))
    }

    fn joint(&self, allow_all: bool) -> Result<u32, FaultError> {
        let accepts = if allow_all { "1..6 or all" } else { "1..6" };
        match self.raw("joint") {
            None => Err(err("joint", format!("missing; accepted: {accepts}"))),
            Some("all") if allow_all => Ok(ALL_JOINTS),
            Some(v) => match v.parse::<usize>() {
                Ok(j) if (1..=N_JOINTS).contains(&j) => Ok(1 << (j - 1)),
                _ => Err(err(
                    "joint",
                    format!("{v:?} is not a joint; accepted: {accepts}"),
                )),
            },
        }
    }
}

fn check_keys(kind: &KindDoc, map: &BTreeMap<String, String>) -> Result<(), FaultError> {
    for key in map.keys() {
        if !kind.keys.iter().any(|k| k.key == key) {
            return Err(err(
                // An empty key (`"" = 1` in a `[[fault]]` table) is named as TOML spells it.
                if key.is_empty() { "\"\"" } else { key },
                format!(
                    "unknown key for {}; accepted: {}",
                    kind.kind,
                    kind.keys
                        .iter()
                        .map(|k| k.key)
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
    }
    Ok(())
}

/// The `ms` of a stall (controller or plant).
fn stall_ms(k: &Keys<'_>) -> Result<f64, FaultError> {
    k.num("ms", None, "ms, > 0 and <= 10000", |x| {
        x > 0.0 && x <= 10_000.0
    })
}

/// The fault of kind `kind` with the keys of `map` (`kind` left out); `seed` is the scenario's.
fn build(kind: &str, map: &BTreeMap<String, String>, seed: u64) -> Result<FaultSpec, FaultError> {
    let doc = KINDS.iter().find(|d| d.kind == kind).ok_or_else(|| {
        err(
            "kind",
            format!("{kind:?} is not a fault kind; accepted: {}", kind_names()),
        )
    })?;
    check_keys(doc, map)?;
    let k = Keys { map };
    match kind {
        "disturbance" => disturbance(&k, seed),
        "payload" => payload(&k),
        "motor-gain" => motor_gain(&k),
        "controller-kill" => Ok(FaultSpec::ControllerKill {
            at: k.time("at", None)?,
        }),
        "controller-stall" => Ok(FaultSpec::ControllerStall {
            at: k.time("at", None)?,
            ms: stall_ms(&k)?,
        }),
        "plant-kill" => Ok(FaultSpec::PlantKill {
            at: k.time("at", None)?,
        }),
        "plant-stall" => Ok(FaultSpec::PlantStall {
            at: k.time("at", None)?,
            ms: stall_ms(&k)?,
        }),
        "supervisor-stall" => Ok(FaultSpec::SupervisorStall {
            at: k.time("at", None)?,
            ms: stall_ms(&k)?,
        }),
        "voltage-delay" => voltage_delay(&k),
        "voltage-drop" => voltage_drop(&k, seed),
        "voltage-corrupt" => voltage_corrupt(&k),
        "link-delay" => Ok(FaultSpec::LinkDelay {
            at: k.time("at", Some(0.0))?,
            ms: stall_ms(&k)?,
            duration: link_for(&k)?,
        }),
        "link-drop" => Ok(FaultSpec::LinkDrop {
            at: k.time("at", Some(0.0))?,
            p: k.num("p", None, "0..=1", |x| (0.0..=1.0).contains(&x))?,
            duration: link_for(&k)?,
            seed: k.int("seed", Some(seed), "an integer")?,
        }),
        _ => unreachable!("kinds are checked above"),
    }
}

/// The `for` of a link fault, s (default: to the end of the run).
fn link_for(k: &Keys<'_>) -> Result<f64, FaultError> {
    match k.raw("for") {
        None => Ok(f64::INFINITY),
        Some(_) => k.num("for", None, "s, > 0", |x| x > 0.0 && x.is_finite()),
    }
}

/// `disturbance`: joint, profile, interval, then the profile's parameters.
fn disturbance(k: &Keys<'_>, seed: u64) -> Result<FaultSpec, FaultError> {
    let joint_mask = k.joint(true)?;
    let profile_name = k.raw("profile").ok_or_else(|| {
        err(
            "profile",
            "missing; accepted: paper, paper-literal, step, sine, impulse, ramp, noise",
        )
    })?;
    let profile = ProfileKind::from_name(profile_name).ok_or_else(|| {
        err("profile", format!("{profile_name:?} is not a profile; accepted: paper, paper-literal, step, sine, impulse, ramp, noise"))
    })?;
    let (start_s, end_s) = k.interval()?;
    let default_freq = if profile == ProfileKind::Noise {
        20.0
    } else {
        1.0
    };
    Ok(FaultSpec::Disturbance(DisturbanceEntry {
        profile: profile as u32,
        joint_mask,
        start_s,
        end_s,
        amp: k.num("amp", Some(0.0), "N m, |amp| <= 1000", |x| {
            x.abs() <= 1000.0
        })?,
        freq_hz: k.num("freq", Some(default_freq), "Hz, > 0 and <= 500", |x| {
            x > 0.0 && x <= 500.0
        })?,
        phase_rad: k.num("phase", Some(0.0), "rad", |_| true)?,
        width_s: k.num("width", Some(0.01), "s, > 0", |x| x > 0.0)?,
        seed: k.int("seed", Some(seed), "an integer")?,
    }))
}

/// `payload`: mass, centre of mass, inertia (default: a 5 cm solid sphere of that mass), from.
fn payload(k: &Keys<'_>) -> Result<FaultSpec, FaultError> {
    let mass = k.num("mass", None, "kg, >= 0 and <= 50", |x| {
        (0.0..=50.0).contains(&x)
    })?;
    Ok(FaultSpec::Payload {
        mass,
        com_z: k.num(
            "com",
            Some(0.05),
            "m along the flange axis, |com| <= 0.5",
            |x| x.abs() <= 0.5,
        )?,
        inertia: k.num(
            "inertia",
            Some(0.4 * mass * 0.05 * 0.05),
            // Bounded: 10 kg m^2 is more than a 50 kg ring of radius 0.45 m; 1.8e19
            // made the plant's integration non-finite.
            "kg m^2, >= 0 and <= 10",
            |x| (0.0..=10.0).contains(&x),
        )?,
        at: k.time("at", Some(0.0))?,
    })
}

/// `motor-gain`: joint, remaining share, from.
fn motor_gain(k: &Keys<'_>) -> Result<FaultSpec, FaultError> {
    Ok(FaultSpec::MotorGain {
        joint: k.joint(false)?.trailing_zeros() as usize,
        factor: k.num("factor", None, "remaining share, 0..=2", |x| {
            (0.0..=2.0).contains(&x)
        })?,
        at: k.time("at", Some(0.0))?,
    })
}

/// `voltage-delay`: ticks, interval.
fn voltage_delay(k: &Keys<'_>) -> Result<FaultSpec, FaultError> {
    let ticks = k.int("ticks", None, "1..=1000")?;
    if !(1..=1000).contains(&ticks) {
        return Err(err(
            "ticks",
            format!("{ticks} is out of range; accepted: 1..=1000"),
        ));
    }
    let (start, end) = k.interval()?;
    Ok(FaultSpec::VoltageDelay {
        ticks: ticks as u32,
        start,
        end,
    })
}

/// `voltage-drop`: share, interval, seed.
fn voltage_drop(k: &Keys<'_>, seed: u64) -> Result<FaultSpec, FaultError> {
    let share = k.num("share", None, "0..=1", |x| (0.0..=1.0).contains(&x))?;
    let (start, end) = k.interval()?;
    Ok(FaultSpec::VoltageDrop {
        share,
        start,
        end,
        seed: k.int("seed", Some(seed), "an integer")?,
    })
}

/// `voltage-corrupt`: value (nan, inf, -inf or a number), when.
fn voltage_corrupt(k: &Keys<'_>) -> Result<FaultSpec, FaultError> {
    let raw = k
        .raw("value")
        .ok_or_else(|| err("value", "missing; accepted: nan, inf, -inf or a number"))?;
    let value = match raw.to_ascii_lowercase().as_str() {
        "nan" => f64::NAN,
        "inf" | "+inf" => f64::INFINITY,
        "-inf" => f64::NEG_INFINITY,
        _ => raw.parse().map_err(|_| {
            err(
                "value",
                format!("{raw:?} is not nan, inf, -inf or a number"),
            )
        })?,
    };
    Ok(FaultSpec::VoltageCorrupt {
        value,
        at: k.time("at", None)?,
    })
}

impl FaultSpec {
    /// The kind's name.
    pub fn kind(&self) -> &'static str {
        match self {
            FaultSpec::Disturbance(_) => "disturbance",
            FaultSpec::Payload { .. } => "payload",
            FaultSpec::MotorGain { .. } => "motor-gain",
            FaultSpec::ControllerKill { .. } => "controller-kill",
            FaultSpec::ControllerStall { .. } => "controller-stall",
            FaultSpec::PlantKill { .. } => "plant-kill",
            FaultSpec::PlantStall { .. } => "plant-stall",
            FaultSpec::SupervisorStall { .. } => "supervisor-stall",
            FaultSpec::VoltageDelay { .. } => "voltage-delay",
            FaultSpec::VoltageDrop { .. } => "voltage-drop",
            FaultSpec::VoltageCorrupt { .. } => "voltage-corrupt",
            FaultSpec::LinkDelay { .. } => "link-delay",
            FaultSpec::LinkDrop { .. } => "link-drop",
        }
    }

    /// When it acts: `[start, end)` in s (`end` infinite for a permanent change).
    pub fn interval(&self) -> (f64, f64) {
        match *self {
            FaultSpec::Disturbance(e) => (e.start_s, e.effective_end()),
            FaultSpec::Payload { at, .. } | FaultSpec::MotorGain { at, .. } => (at, f64::INFINITY),
            FaultSpec::ControllerKill { at } | FaultSpec::PlantKill { at } => (at, f64::INFINITY),
            FaultSpec::ControllerStall { at, ms }
            | FaultSpec::PlantStall { at, ms }
            | FaultSpec::SupervisorStall { at, ms } => (at, at + ms * 1e-3),
            FaultSpec::VoltageDelay { start, end, .. }
            | FaultSpec::VoltageDrop { start, end, .. } => (start, end),
            FaultSpec::VoltageCorrupt { at, .. } => (at, at),
            FaultSpec::LinkDelay { at, duration, .. }
            | FaultSpec::LinkDrop { at, duration, .. } => (at, at + duration),
        }
    }

    /// Its parameters, for the summary and the log.
    pub fn params(&self) -> BTreeMap<&'static str, String> {
        let mut m = BTreeMap::new();
        match *self {
            FaultSpec::Disturbance(e) => disturbance_params(&e, &mut m),
            FaultSpec::Payload {
                mass,
                com_z,
                inertia,
                at,
            } => {
                m.insert("mass", format!("{mass}"));
                m.insert("com", format!("{com_z}"));
                m.insert("inertia", format!("{inertia}"));
                m.insert("at", format!("{at}"));
            }
            FaultSpec::MotorGain { joint, factor, at } => {
                m.insert("joint", (joint + 1).to_string());
                m.insert("factor", format!("{factor}"));
                m.insert("at", format!("{at}"));
            }
            FaultSpec::ControllerKill { at } | FaultSpec::PlantKill { at } => {
                m.insert("at", format!("{at}"));
            }
            FaultSpec::ControllerStall { at, ms }
            | FaultSpec::PlantStall { at, ms }
            | FaultSpec::SupervisorStall { at, ms } => {
                m.insert("at", format!("{at}"));
                m.insert("ms", format!("{ms}"));
            }
            FaultSpec::VoltageDelay { ticks, start, end } => {
                m.insert("ticks", ticks.to_string());
                m.insert("start", time_param(start));
                m.insert("end", time_param(end));
            }
            FaultSpec::VoltageDrop {
                share,
                start,
                end,
                seed,
            } => {
                m.insert("share", format!("{share}"));
                m.insert("start", time_param(start));
                m.insert("end", time_param(end));
                m.insert("seed", seed.to_string());
            }
            FaultSpec::VoltageCorrupt { value, at } => {
                m.insert("value", format!("{value}"));
                m.insert("at", format!("{at}"));
            }
            FaultSpec::LinkDelay { at, ms, duration } => {
                m.insert("at", format!("{at}"));
                m.insert("ms", format!("{ms}"));
                m.insert("for", time_param(duration));
            }
            FaultSpec::LinkDrop {
                at,
                p,
                duration,
                seed,
            } => {
                m.insert("at", format!("{at}"));
                m.insert("p", format!("{p}"));
                m.insert("for", time_param(duration));
                m.insert("seed", seed.to_string());
            }
        }
        m
    }

    /// `kind:key=value,...` (the grammar it was given in).
    pub fn describe(&self) -> String {
        format!(
            "{}:{}",
            self.kind(),
            self.params()
                .iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join(",")
        )
    }
}

/// A time parameter: `end of run` for an infinite end.
fn time_param(x: f64) -> String {
    if x.is_infinite() && x > 0.0 {
        "end of run".to_string()
    } else {
        format!("{x}")
    }
}

/// The parameters of a disturbance: joints, profile, amplitude, interval and those of its
/// profile.
fn disturbance_params(e: &DisturbanceEntry, m: &mut BTreeMap<&'static str, String>) {
    let joints = |mask: u32| {
        if mask == ALL_JOINTS {
            "all".to_string()
        } else {
            (0..N_JOINTS)
                .filter(|i| mask & (1 << i) != 0)
                .map(|i| (i + 1).to_string())
                .collect::<Vec<_>>()
                .join("+")
        }
    };
    m.insert("joint", joints(e.joint_mask));
    m.insert(
        "profile",
        ProfileKind::from_wire(e.profile)
            .map(|p| p.name())
            .unwrap_or("?")
            .to_string(),
    );
    m.insert("amp", format!("{}", e.amp));
    m.insert("start", time_param(e.start_s));
    m.insert("end", time_param(e.end_s));
    match ProfileKind::from_wire(e.profile) {
        Some(ProfileKind::Sine) => {
            m.insert("freq", format!("{}", e.freq_hz));
            m.insert("phase", format!("{}", e.phase_rad));
        }
        Some(ProfileKind::Noise) => {
            m.insert("freq", format!("{}", e.freq_hz));
            m.insert("seed", e.seed.to_string());
        }
        Some(ProfileKind::Impulse) => {
            m.insert("width", format!("{}", e.width_s));
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_documented_example_parses() {
        for d in KINDS {
            let text = d.example;
            let f = parse_inject(text, 1).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(f.kind(), d.kind);
        }
        assert!(describe_kinds().contains("voltage-corrupt"));
        assert!(
            describe_kinds().contains("plant-kill") && describe_kinds().contains("plant-stall")
        );
    }

    #[test]
    fn plant_faults_in_both_grammars() {
        let f = parse_inject("plant-stall:at=1.5,ms=200", 1).unwrap();
        assert_eq!(f, FaultSpec::PlantStall { at: 1.5, ms: 200.0 });
        let (start, end) = f.interval();
        assert_eq!(start, 1.5);
        assert!((end - 1.7).abs() < 1e-12, "{end}");
        assert_eq!(f.describe(), "plant-stall:at=1.5,ms=200");
        let f = parse_inject("plant-kill:at=2", 1).unwrap();
        assert_eq!(f, FaultSpec::PlantKill { at: 2.0 });
        assert_eq!(f.interval(), (2.0, f64::INFINITY));
        let table: BTreeMap<String, String> = [("kind", "plant-stall"), ("at", "1"), ("ms", "5")]
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        assert_eq!(
            parse_table(&table, 1).unwrap(),
            FaultSpec::PlantStall { at: 1.0, ms: 5.0 }
        );
        let mut bad = table.clone();
        bad.insert("mass".into(), "2".into());
        let e = parse_table(&bad, 1).unwrap_err();
        assert_eq!(e.key, "mass");
        assert!(e.message.contains("accepted: at, ms"), "{e}");
    }

    #[test]
    fn the_step_of_the_issue() {
        let f = parse_inject("disturbance:joint=2,profile=step,amp=15,start=2,end=3", 1).unwrap();
        let FaultSpec::Disturbance(e) = f else {
            panic!()
        };
        assert_eq!(
            (e.joint_mask, e.amp, e.start_s, e.end_s),
            (0b10, 15.0, 2.0, 3.0)
        );
        assert_eq!(e.profile, ProfileKind::Step as u32);
    }

    #[test]
    fn bad_faults_name_the_key_and_the_accepted_values() {
        let cases = [
            ("disturbance", "-", "KIND:key=value"),
            ("explode:at=1", "kind", "accepted: disturbance, payload"),
            (
                "disturbance:joint=7,profile=step",
                "joint",
                "accepted: 1..6 or all",
            ),
            (
                "disturbance:joint=2,profile=square",
                "profile",
                "accepted: paper, paper-literal, step",
            ),
            (
                "disturbance:joint=2,profile=step,amp=x",
                "amp",
                "not a number",
            ),
            (
                "disturbance:joint=2,profile=step,start=3,end=2",
                "end",
                "> start",
            ),
            (
                "disturbance:joint=2,profile=step,colour=red",
                "colour",
                "unknown key",
            ),
            ("disturbance:joint=2,profile=step,amp", "-", "key=value"),
            ("controller-stall:at=1", "ms", "missing"),
            (
                "voltage-corrupt:value=purple,at=1",
                "value",
                "nan, inf, -inf",
            ),
            ("voltage-drop:share=2", "share", "0..=1"),
            ("motor-gain:joint=all,factor=0.5", "joint", "accepted: 1..6"),
            ("payload:mass=-1", "mass", ">= 0"),
            ("voltage-delay:ticks=0", "ticks", "1..=1000"),
            ("controller-kill:at=1,at=2", "at", "given twice"),
            ("plant-kill", "-", "KIND:key=value"),
            ("plant-kill:", "at", "missing; accepted: s, >= 0"),
            ("plant-kill:at=-1", "at", "out of range; accepted: s, >= 0"),
            (
                "plant-kill:at=1,ms=5",
                "ms",
                "unknown key for plant-kill; accepted: at",
            ),
            (
                "plant-stall:at=1",
                "ms",
                "missing; accepted: ms, > 0 and <= 10000",
            ),
            ("plant-stall:ms=5", "at", "missing"),
            ("plant-stall:at=1,ms=0", "ms", "out of range"),
            ("plant-stall:at=1,ms=20000", "ms", "<= 10000"),
            ("plant-stall:at=1,ms=soon", "ms", "not a number"),
            ("plant-stall:at=1,ms=5,joint=2", "joint", "accepted: at, ms"),
        ];
        for (text, key, needle) in cases {
            let e = parse_inject(text, 1).expect_err(text);
            assert_eq!(e.key, key, "{text}: {e}");
            assert!(e.message.contains(needle), "{text}: {e}");
        }
    }
}
