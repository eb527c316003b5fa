//! The messages of a recording as the reader takes them back ([`parse`]), and what each puts
//! into its tick's parts (the plant's [`State`], the supervisor's [`Tick`], the [`Voltage`]).

use super::json::{Scan, Seen};
use super::ReadError;
use puma_messages::{ControllerKind, State, Tick, TickMode, Voltage, TICK_FLAG_CARTESIAN};
use puma_model::N_JOINTS;
use puma_record::timing::{HopsRow, TimingRow};
use serde::Deserialize;
use std::borrow::Cow;
use std::path::Path;

#[cfg_attr(test, derive(Debug, PartialEq))]
#[derive(Deserialize, Clone, Copy, Default)]
struct JointIn {
    position: f64,
    velocity: f64,
    #[serde(default)]
    acceleration: Option<f64>,
    #[serde(default)]
    effort: Option<f64>,
}

/// A `/joint_states` or `/joint_states/desired` message.
#[cfg_attr(test, derive(Debug, PartialEq))]
#[derive(Deserialize)]
pub(super) struct JointStatesIn {
    joints: JointList,
}

/// The joints of a message: the first [`N_JOINTS`] kept, the others decoded and passed over
/// (as a `Vec` of them would be decoded, without allocating).
#[cfg_attr(test, derive(Debug, PartialEq))]
#[derive(Clone, Copy, Default)]
struct JointList {
    joints: [JointIn; N_JOINTS],
    len: usize,
}

impl JointList {
    fn push(&mut self, j: JointIn) {
        if let Some(slot) = self.joints.get_mut(self.len) {
            *slot = j;
            self.len += 1;
        }
    }

    fn iter(&self) -> impl Iterator<Item = &JointIn> {
        self.joints[..self.len].iter()
    }
}

impl<'de> Deserialize<'de> for JointList {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Joints;
        impl<'de> serde::de::Visitor<'de> for Joints {
            type Value = JointList;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                // What a `Vec` expects: the same errors as before.
                f.write_str("a sequence")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<JointList, A::Error> {
                let mut l = JointList::default();
                while let Some(j) = seq.next_element::<JointIn>()? {
                    l.push(j);
                }
                Ok(l)
            }
        }
        d.deserialize_seq(Joints)
    }
}

impl JointStatesIn {
    /// `/joint_states`: the plant's joints (position, velocity, motor torque).
    pub(super) fn measured_into(&self, state: &mut State) {
        for (i, x) in self.joints.iter().take(N_JOINTS).enumerate() {
            state.q[i] = x.position;
            state.qd[i] = x.velocity;
            state.tau_motor[i] = x.effort.unwrap_or(0.0);
        }
    }

    /// `/joint_states/desired`: the reference (position, velocity, acceleration).
    pub(super) fn desired_into(&self, tick: &mut Tick) {
        for (i, x) in self.joints.iter().take(N_JOINTS).enumerate() {
            tick.q_d[i] = x.position;
            tick.qd_d[i] = x.velocity;
            tick.qdd_d[i] = x.acceleration.unwrap_or(0.0);
        }
    }
}

/// A `/control` message.
#[cfg_attr(test, derive(Debug, PartialEq))]
#[derive(Deserialize, Default)]
pub(super) struct ControlIn<'a> {
    controller: Cow<'a, str>,
    voltage_received: bool,
    v_cmd: [Option<f64>; N_JOINTS],
    v_applied: [f64; N_JOINTS],
    saturated: [bool; N_JOINTS],
    sigma: [f64; N_JOINTS],
    u_eq: [f64; N_JOINTS],
    corrective: [f64; N_JOINTS],
    weight_norm: f64,
    /// Recordings with replay data (`replay_format` 1 and later).
    #[serde(default)]
    tick_mode: Option<Cow<'a, str>>,
    #[serde(default)]
    applied_voltage_seq: Option<u64>,
    #[serde(default)]
    state_flags: Option<u32>,
}

impl ControlIn<'_> {
    /// Tick `seq`'s applied voltage, saturation and flags into `state`, its mode into `tick`;
    /// returns the voltage the supervisor received for it, if it received one.
    pub(super) fn apply(&self, seq: u64, state: &mut State, tick: &mut Tick) -> Option<Voltage> {
        state.v_applied = self.v_applied;
        state.saturated_mask =
            self.saturated
                .iter()
                .enumerate()
                .fold(0, |a, (i, s)| if *s { a | (1 << i) } else { a });
        let voltage = self.voltage_received.then(|| {
            let kind = controller_kind(&self.controller);
            let mut v = Voltage::zeroed(seq, kind);
            v.v = self.v_cmd.map(|x| x.unwrap_or(f64::NAN));
            v.sigma = self.sigma;
            v.u_eq = self.u_eq;
            v.corrective = self.corrective;
            v.weight_norm = self.weight_norm;
            v
        });
        if let Some(mode) = self.tick_mode.as_deref() {
            tick.mode = match mode {
                "hello" => TickMode::Hello,
                "safe-stop" => TickMode::SafeStop,
                "shutdown" => TickMode::Shutdown,
                _ => TickMode::Run,
            } as u32;
        }
        state.applied_voltage_seq = self.applied_voltage_seq.unwrap_or(puma_messages::NO_SEQ);
        state.flags = self.state_flags.unwrap_or(0);
        voltage
    }
}

/// A `/voltage` message.
#[cfg_attr(test, derive(Debug, PartialEq))]
#[derive(Deserialize, Default)]
pub(super) struct VoltageIn<'a> {
    seq: u64,
    controller: Cow<'a, str>,
    withheld: bool,
    v: [Option<f64>; N_JOINTS],
    sigma: [Option<f64>; N_JOINTS],
    u_eq: [Option<f64>; N_JOINTS],
    corrective: [Option<f64>; N_JOINTS],
    weight_norm: f64,
    compute_us: f64,
}

/// The kind a recording names (recordings older than the names' list were ANSMC or SMC).
pub(super) fn controller_kind(name: &str) -> ControllerKind {
    ControllerKind::from_name(name).unwrap_or(ControllerKind::Ansmc)
}

impl VoltageIn<'_> {
    pub(super) fn voltage(&self) -> Voltage {
        let nan = |a: &[Option<f64>; N_JOINTS]| a.map(|x| x.unwrap_or(f64::NAN));
        let mut v = Voltage::zeroed(self.seq, controller_kind(&self.controller));
        if self.withheld {
            v.flags = puma_messages::VOLTAGE_FLAG_WITHHELD;
        }
        v.v = nan(&self.v);
        v.sigma = nan(&self.sigma);
        v.u_eq = nan(&self.u_eq);
        v.corrective = nan(&self.corrective);
        v.weight_norm = self.weight_norm;
        v.compute_ns = (self.compute_us * 1000.0).round() as u64;
        v
    }
}

/// A `/tracking` message.
#[cfg_attr(test, derive(Debug, PartialEq))]
#[derive(Deserialize)]
pub(super) struct TrackingIn {
    #[serde(default)]
    x_d: Option<[f64; 3]>,
}

impl TrackingIn {
    /// The Cartesian reference into `tick`, if the run had one.
    pub(super) fn apply(&self, tick: &mut Tick) {
        if let Some(x) = self.x_d {
            tick.x_d = x;
            tick.flags |= TICK_FLAG_CARTESIAN;
        }
    }
}

/// A `/plant/disturbance` message.
#[cfg_attr(test, derive(Debug, PartialEq))]
#[derive(Deserialize)]
pub(super) struct DisturbanceIn {
    pub(super) d: [f64; N_JOINTS],
}

/// A `/log` message.
#[derive(Deserialize)]
pub(super) struct LogIn {
    pub(super) level: u8,
    pub(super) message: String,
}

/// A message of a file: its topic, log time (ns) and JSON payload.
#[derive(Clone, Copy)]
pub(super) struct Message<'a> {
    pub(super) topic: &'a str,
    pub(super) log_time: u64,
    pub(super) data: &'a [u8],
}

/// A message's JSON as `T`: by the fast path ([`Decode::scan`]) if it takes the message, else
/// by `serde_json` (an error names its topic and log time).
pub(super) fn parse<'a, T: Decode<'a>>(path: &Path, m: Message<'a>) -> Result<T, ReadError> {
    if let Some(mut s) = Scan::new(m.data) {
        if let Some(v) = T::scan(&mut s) {
            if s.end().is_some() {
                return Ok(v);
            }
        }
    }
    serde_json::from_slice(m.data).map_err(|e| ReadError::NotARun {
        path: path.to_path_buf(),
        detail: format!(
            "a {} message at log time {} ns does not have the expected fields: {e}",
            m.topic, m.log_time
        ),
    })
}

/// A message type the reader decodes: by [`Decode::scan`], the fast path, where it takes the
/// message; by `serde_json` where it does not (`super::json` says why both give the same).
pub(super) trait Decode<'a>: Deserialize<'a> {
    /// The message from the scan of its JSON (`None`: not taken, `serde_json` decodes it).
    fn scan(_s: &mut Scan<'a>) -> Option<Self> {
        None
    }
}

/// Field `bit` of an object, met for the first time: its value taken by `value` into `out`.
fn once<'a, T>(
    s: &mut Scan<'a>,
    seen: &mut Seen,
    bit: u32,
    out: &mut T,
    value: impl FnOnce(&mut Scan<'a>) -> Option<T>,
) -> Option<()> {
    seen.first(bit)?;
    *out = value(s)?;
    Some(())
}

fn f64_or_null(s: &mut Scan<'_>) -> Option<Option<f64>> {
    s.nullable(|s| s.f64())
}

fn f64s<const N: usize>(s: &mut Scan<'_>) -> Option<[f64; N]> {
    s.array_of(|s| s.f64())
}

fn f64s_or_nulls(s: &mut Scan<'_>) -> Option<[Option<f64>; N_JOINTS]> {
    s.array_of(f64_or_null)
}

fn bool_or_null(s: &mut Scan<'_>) -> Option<Option<bool>> {
    s.nullable(|s| s.bool())
}

fn u64_or_null(s: &mut Scan<'_>) -> Option<Option<u64>> {
    s.nullable(|s| s.u64())
}

fn borrowed<'a>(s: &mut Scan<'a>) -> Option<Cow<'a, str>> {
    s.str().map(Cow::Borrowed)
}

impl JointIn {
    fn scan(s: &mut Scan<'_>) -> Option<Self> {
        let (mut j, mut seen) = (JointIn::default(), Seen::default());
        s.object(|s, k| match k {
            b"position" => once(s, &mut seen, 0, &mut j.position, |s| s.f64()),
            b"velocity" => once(s, &mut seen, 1, &mut j.velocity, |s| s.f64()),
            b"acceleration" => once(s, &mut seen, 2, &mut j.acceleration, f64_or_null),
            b"effort" => once(s, &mut seen, 3, &mut j.effort, f64_or_null),
            _ => s.skip(),
        })?;
        seen.all(0b11).then_some(j)
    }
}

impl Decode<'_> for JointStatesIn {
    fn scan(s: &mut Scan<'_>) -> Option<Self> {
        let (mut joints, mut seen) = (JointList::default(), Seen::default());
        s.object(|s, k| match k {
            b"joints" => {
                seen.first(0)?;
                s.array(|s, _| {
                    joints.push(JointIn::scan(s)?);
                    Some(())
                })
                .map(|_| ())
            }
            _ => s.skip(),
        })?;
        seen.all(1).then_some(JointStatesIn { joints })
    }
}

impl<'a> Decode<'a> for ControlIn<'a> {
    fn scan(s: &mut Scan<'a>) -> Option<Self> {
        let (mut c, mut seen) = (ControlIn::default(), Seen::default());
        s.object(|s, k| {
            let seen = &mut seen;
            match k {
                b"controller" => once(s, seen, 0, &mut c.controller, borrowed),
                b"voltage_received" => once(s, seen, 1, &mut c.voltage_received, |s| s.bool()),
                b"v_cmd" => once(s, seen, 2, &mut c.v_cmd, f64s_or_nulls),
                b"v_applied" => once(s, seen, 3, &mut c.v_applied, f64s),
                b"saturated" => once(s, seen, 4, &mut c.saturated, |s| s.array_of(|s| s.bool())),
                b"sigma" => once(s, seen, 5, &mut c.sigma, f64s),
                b"u_eq" => once(s, seen, 6, &mut c.u_eq, f64s),
                b"corrective" => once(s, seen, 7, &mut c.corrective, f64s),
                b"weight_norm" => once(s, seen, 8, &mut c.weight_norm, |s| s.f64()),
                b"tick_mode" => once(s, seen, 9, &mut c.tick_mode, |s| s.nullable(borrowed)),
                b"applied_voltage_seq" => {
                    once(s, seen, 10, &mut c.applied_voltage_seq, u64_or_null)
                }
                b"state_flags" => once(s, seen, 11, &mut c.state_flags, |s| {
                    s.nullable(|s| u32::try_from(s.u64()?).ok())
                }),
                _ => s.skip(),
            }
        })?;
        seen.all(0x1ff).then_some(c)
    }
}

impl<'a> Decode<'a> for VoltageIn<'a> {
    fn scan(s: &mut Scan<'a>) -> Option<Self> {
        let (mut v, mut seen) = (VoltageIn::default(), Seen::default());
        s.object(|s, k| {
            let seen = &mut seen;
            match k {
                b"seq" => once(s, seen, 0, &mut v.seq, |s| s.u64()),
                b"controller" => once(s, seen, 1, &mut v.controller, borrowed),
                b"withheld" => once(s, seen, 2, &mut v.withheld, |s| s.bool()),
                b"v" => once(s, seen, 3, &mut v.v, f64s_or_nulls),
                b"sigma" => once(s, seen, 4, &mut v.sigma, f64s_or_nulls),
                b"u_eq" => once(s, seen, 5, &mut v.u_eq, f64s_or_nulls),
                b"corrective" => once(s, seen, 6, &mut v.corrective, f64s_or_nulls),
                b"weight_norm" => once(s, seen, 7, &mut v.weight_norm, |s| s.f64()),
                b"compute_us" => once(s, seen, 8, &mut v.compute_us, |s| s.f64()),
                _ => s.skip(),
            }
        })?;
        seen.all(0x1ff).then_some(v)
    }
}

impl Decode<'_> for TrackingIn {
    fn scan(s: &mut Scan<'_>) -> Option<Self> {
        let (mut t, mut seen) = (TrackingIn { x_d: None }, Seen::default());
        s.object(|s, k| match k {
            b"x_d" => once(s, &mut seen, 0, &mut t.x_d, |s| s.nullable(f64s)),
            _ => s.skip(),
        })?;
        Some(t)
    }
}

impl Decode<'_> for DisturbanceIn {
    fn scan(s: &mut Scan<'_>) -> Option<Self> {
        let (mut d, mut seen) = (DisturbanceIn { d: [0.0; N_JOINTS] }, Seen::default());
        s.object(|s, k| match k {
            b"d" => once(s, &mut seen, 0, &mut d.d, f64s),
            _ => s.skip(),
        })?;
        seen.all(1).then_some(d)
    }
}

impl Decode<'_> for LogIn {}

impl Decode<'_> for TimingRow {
    fn scan(s: &mut Scan<'_>) -> Option<Self> {
        let (mut r, mut seen) = (TimingRow::default(), Seen::default());
        s.object(|s, k| {
            let seen = &mut seen;
            match k {
                b"wake_latency_us" => once(s, seen, 0, &mut r.wake_latency_us, f64_or_null),
                b"release_error_us" => once(s, seen, 1, &mut r.release_error_us, f64_or_null),
                b"state_latency_us" => once(s, seen, 2, &mut r.state_latency_us, f64_or_null),
                b"loop_latency_us" => once(s, seen, 3, &mut r.loop_latency_us, f64_or_null),
                b"plant_compute_us" => once(s, seen, 4, &mut r.plant_compute_us, f64_or_null),
                b"controller_compute_us" => {
                    once(s, seen, 5, &mut r.controller_compute_us, f64_or_null)
                }
                b"miss" => once(s, seen, 6, &mut r.miss, |s| s.bool()),
                b"skipped_ticks" => once(s, seen, 7, &mut r.skipped_ticks, |s| s.u64()),
                b"recording_gap_ticks" => once(s, seen, 8, &mut r.recording_gap_ticks, u64_or_null),
                b"unanswered_ticks" => once(s, seen, 9, &mut r.unanswered_ticks, u64_or_null),
                b"miss_undecided" => once(s, seen, 10, &mut r.miss_undecided, bool_or_null),
                b"state_lost" => once(s, seen, 11, &mut r.state_lost, bool_or_null),
                b"voltage_lost" => once(s, seen, 12, &mut r.voltage_lost, bool_or_null),
                b"answered" => once(s, seen, 13, &mut r.answered, bool_or_null),
                b"counted" => once(s, seen, 14, &mut r.counted, bool_or_null),
                b"clocked" => once(s, seen, 15, &mut r.clocked, bool_or_null),
                b"hops_us" => once(s, seen, 16, &mut r.hops_us, |s| s.nullable(hops)),
                _ => s.skip(),
            }
        })?;
        seen.all((1 << 6) | (1 << 7)).then_some(r)
    }
}

/// The `hops_us` object of a `/timing` row.
fn hops(s: &mut Scan<'_>) -> Option<HopsRow> {
    let (mut h, mut seen) = (HopsRow::default(), Seen::default());
    s.object(|s, k| {
        let seen = &mut seen;
        match k {
            b"release_to_plant" => once(s, seen, 0, &mut h.release_to_plant, f64_or_null),
            b"plant_step" => once(s, seen, 1, &mut h.plant_step, f64_or_null),
            b"state_to_controller" => once(s, seen, 2, &mut h.state_to_controller, f64_or_null),
            b"controller_step" => once(s, seen, 3, &mut h.controller_step, f64_or_null),
            b"voltage_to_plant" => once(s, seen, 4, &mut h.voltage_to_plant, f64_or_null),
            _ => s.skip(),
        }
    })?;
    Some(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fast path takes `text` as `serde_json` does, or leaves it to it.
    fn same<'a, T: Decode<'a> + std::fmt::Debug + PartialEq>(text: &'a str) -> bool {
        let fast = Scan::new(text.as_bytes()).and_then(|mut s| {
            let v = T::scan(&mut s)?;
            s.end().map(|()| v)
        });
        let reference = serde_json::from_str::<T>(text);
        if let Some(v) = &fast {
            assert_eq!(Some(v), reference.as_ref().ok(), "{text}");
        }
        fast.is_some()
    }

    const JOINTS: &str = r#"{"timestamp":{"sec":1,"nsec":2},"joints":[{"name":"joint1","position":0.5,"velocity":-1e-7,"effort":3.25},{"name":"joint2","position":0.0,"velocity":0.0,"acceleration":null,"effort":0.0}]}"#;
    const CONTROL: &str = r#"{"timestamp":{"sec":0,"nsec":0},"seq":0,"controller":"ansmc","voltage_received":true,"v_cmd":[0.1,null,0.0,0.0,0.0,-2.5],"v_applied":[0.0,0.0,0.0,0.0,0.0,0.0],"saturated":[false,true,false,false,false,false],"sigma":[0.0,0.0,0.0,0.0,0.0,0.0],"u_eq":[0.0,0.0,0.0,0.0,0.0,0.0],"corrective":[0.0,0.0,0.0,0.0,0.0,0.0],"weight_norm":0.0,"tick_mode":"hello","applied_voltage_seq":null,"state_flags":0}"#;
    const VOLTAGE: &str = r#"{"timestamp":{"sec":0,"nsec":0},"seq":7,"controller":"smc","withheld":false,"v":[0.0,0.0,0.0,0.0,0.0,null],"sigma":[0.0,0.0,0.0,0.0,0.0,0.0],"u_eq":[0.0,0.0,0.0,0.0,0.0,0.0],"corrective":[0.0,0.0,0.0,0.0,0.0,0.0],"weight_norm":0.0,"compute_us":7.261}"#;
    const TIMING: &str = r#"{"timestamp":{"sec":0,"nsec":0},"seq":0,"wake_latency_us":null,"release_error_us":1.5,"state_latency_us":null,"loop_latency_us":null,"plant_compute_us":0.451,"controller_compute_us":7.261,"miss":false,"skipped_ticks":0,"recording_gap_ticks":0,"unanswered_ticks":0,"miss_undecided":false,"state_lost":false,"voltage_lost":false,"answered":true,"counted":true,"clocked":false,"hops_us":{"release_to_plant":null,"plant_step":2.0,"state_to_controller":null,"controller_step":null,"voltage_to_plant":null}}"#;

    #[test]
    fn the_writers_messages_take_the_fast_path() {
        assert!(same::<JointStatesIn>(JOINTS));
        assert!(same::<ControlIn>(CONTROL));
        assert!(same::<VoltageIn>(VOLTAGE));
        assert!(same::<TimingRow>(TIMING));
        assert!(same::<TimingRow>(r#"{"miss":true,"skipped_ticks":3}"#));
        assert!(same::<TrackingIn>(
            r#"{"seq":0,"e":[0.0],"ed":[1e-3],"x_d":[0.1,0.2,0.3]}"#
        ));
        assert!(same::<TrackingIn>(r#"{"seq":0,"e":[0.0],"ed":[1e-3]}"#));
        assert!(same::<DisturbanceIn>(
            r#"{"seq":0,"d":[-4.5,-4.5,-4.5,-4.5,-4.5,-4.5]}"#
        ));
        assert!(same::<JointStatesIn>(&format!(
            " {} ",
            JOINTS.replace(",", " ,\n ")
        )));
    }

    #[test]
    fn what_the_fast_path_leaves_serde_json_decodes() {
        let joints_7 = JOINTS.replace("]}", ",{\"position\":1,\"velocity\":2}]}");
        assert!(same::<JointStatesIn>(&joints_7));
        // Not taken: serde_json says what it says of them, as before.
        for t in [
            JOINTS.replace("\"position\":0.5", "\"position\":0.5,\"position\":1"),
            JOINTS.replace("\"position\":0.5,", ""),
            JOINTS.replace("joint1", "jo\\u0069nt1"),
            JOINTS.replace("0.5", "1e999"),
            JOINTS.replace("0.5", "\"0.5\""),
            JOINTS.replace("]}", "]} x"),
            CONTROL.replace("\"ansmc\"", "\"an\\tsmc\""),
            CONTROL.replace("[0.1,", "[0.1,0.2,"),
            CONTROL.replace("\"state_flags\":0", "\"state_flags\":4294967296"),
            CONTROL.replace("\"weight_norm\":0.0,", ""),
            VOLTAGE.replace("\"seq\":7", "\"seq\":7.0"),
            VOLTAGE.replace("\"seq\":7", "\"seq\":-7"),
            TIMING.replace("\"miss\":false,", ""),
            TIMING.replace("\"skipped_ticks\":0", "\"skipped_ticks\":null"),
        ] {
            assert!(!same::<JointStatesIn>(&t) || t.contains("seq"), "{t}");
            let _ = same::<ControlIn>(&t);
            let _ = same::<VoltageIn>(&t);
            let _ = same::<TimingRow>(&t);
        }
        assert!(!same::<ControlIn>(
            &CONTROL.replace("\"weight_norm\":0.0,", "")
        ));
        assert!(!same::<VoltageIn>(
            &VOLTAGE.replace("\"seq\":7", "\"seq\":7.0")
        ));
        assert!(!same::<TimingRow>(&TIMING.replace("\"miss\":false,", "")));
    }
}
