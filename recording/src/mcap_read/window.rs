//! The bounded window of ticks of a pass over a recording ([`Window`]): each message into its
//! tick's parts, the ticks handed on complete and in tick order once the file is [`WINDOW`]
//! ticks past them, and the `/timing` rows likewise (one per tick, the last one read, in tick
//! order). Memory is that of [`WINDOW`] ticks, whatever the length of the recording.

use super::messages::{
    parse, ControlIn, DisturbanceIn, JointStatesIn, Message, TrackingIn, VoltageIn,
};
use super::slab::TickMap;
use super::ReadError;
use puma_messages::{State, Tick, TickMode, Voltage};
use puma_record::record::TickRecord;
use puma_record::timing::TimingRow;
use std::collections::BTreeSet;
use std::path::Path;

/// Ticks a message may come after the messages of a later tick (the writer writes a tick's
/// records together, in tick order; `/timing` rows and `/voltage` samples come a few ticks
/// late at most). A message of a tick further back than this is refused (the file is out of
/// order), never dropped.
pub const WINDOW: u64 = 4096;

/// The parts of one tick, as its messages are read.
#[derive(Default)]
struct Parts {
    tick: Option<Tick>,
    state: Option<State>,
    voltage: Option<Voltage>,
    /// Which of the five per-tick topics it had (the `HAVE_*` bits).
    have: u8,
}

const HAVE_JOINT_STATES: u8 = 1;
const HAVE_DESIRED: u8 = 2;
const HAVE_CONTROL: u8 = 4;
const HAVE_TRACKING: u8 = 8;
const HAVE_DISTURBANCE: u8 = 16;
/// All five per-tick topics: the tick is complete.
const HAVE_ALL: u8 = 31;

/// What leaves the window: a complete tick, or a `/timing` row.
pub(super) enum Out<'a> {
    /// The next complete tick, in tick order.
    Tick(&'a TickRecord),
    /// The `/timing` row of a tick, in tick order.
    Row(u64, &'a TimingRow),
}

/// The ticks being assembled, and the `/timing` rows being put in order.
pub(super) struct Window<'p> {
    path: &'p Path,
    dt_ns: u64,
    parts: TickMap<Parts>,
    /// The newest tick of a per-tick message.
    newest: u64,
    /// Ticks up to this one (exclusive) have left the window.
    done: u64,
    /// The ticks of the withheld commands (`/voltage` samples that carry none) not yet out.
    withheld: BTreeSet<u64>,
    rows: TickMap<TimingRow>,
    newest_row: u64,
    rows_done: u64,
}

impl<'p> Window<'p> {
    /// An empty window for a run of step `dt_ns`.
    pub(super) fn new(path: &'p Path, dt_ns: u64) -> Self {
        Window {
            path,
            dt_ns,
            parts: TickMap::new(),
            newest: 0,
            done: 0,
            withheld: BTreeSet::new(),
            rows: TickMap::new(),
            newest_row: 0,
            rows_done: 0,
        }
    }

    /// The tick of a message (the tick of its log time).
    pub(super) fn seq(&self, log_time: u64) -> u64 {
        log_time.checked_div(self.dt_ns).unwrap_or(0)
    }

    /// A message of tick `seq` further back than the window: refused.
    fn out_of_order(&self, m: Message<'_>, seq: u64, newest: u64) -> ReadError {
        ReadError::Format {
            path: self.path.to_path_buf(),
            detail: format!(
                "a {} message of tick {seq} comes after messages of tick {newest}, more than {WINDOW} ticks later: the file is out of order",
                m.topic
            ),
        }
    }

    /// A per-tick message (`/joint_states`, `/joint_states/desired`, `/control`, `/tracking`,
    /// `/plant/disturbance`) into its tick; `emit` gets what leaves the window.
    pub(super) fn tick_message(
        &mut self,
        m: Message<'_>,
        emit: &mut impl FnMut(Out<'_>),
    ) -> Result<(), ReadError> {
        let seq = self.seq(m.log_time);
        if seq < self.done {
            return Err(self.out_of_order(m, seq, self.newest));
        }
        let path = self.path;
        let p = self.parts.entry(seq);
        let state = p.state.get_or_insert_with(|| State::zeroed(seq));
        let tick = p
            .tick
            .get_or_insert_with(|| Tick::new(seq, TickMode::Run, m.log_time, &zero_reference()));
        match m.topic {
            "/joint_states" => {
                parse::<JointStatesIn>(path, m)?.measured_into(state);
                p.have |= HAVE_JOINT_STATES;
            }
            "/joint_states/desired" => {
                parse::<JointStatesIn>(path, m)?.desired_into(tick);
                p.have |= HAVE_DESIRED;
            }
            "/control" => {
                if let Some(v) = parse::<ControlIn>(path, m)?.apply(seq, state, tick) {
                    p.voltage = Some(v);
                }
                p.have |= HAVE_CONTROL;
            }
            "/tracking" => {
                parse::<TrackingIn>(path, m)?.apply(tick);
                p.have |= HAVE_TRACKING;
            }
            _ => {
                state.disturbance = parse::<DisturbanceIn>(path, m)?.d;
                p.have |= HAVE_DISTURBANCE;
            }
        }
        if seq > self.newest {
            self.newest = seq;
            while let Some(k) = self.parts.first_key() {
                if k + WINDOW >= self.newest {
                    break;
                }
                self.emit_first(emit);
            }
        }
        Ok(())
    }

    /// A `/voltage` sample: returned (for the caller), its tick noted if its command was
    /// withheld.
    pub(super) fn voltage(&mut self, m: Message<'_>) -> Result<Voltage, ReadError> {
        let v = parse::<VoltageIn>(self.path, m)?.voltage();
        if !v.carries_voltage() {
            if v.seq < self.done {
                return Err(self.out_of_order(m, v.seq, self.newest));
            }
            self.withheld.insert(v.seq);
        }
        Ok(v)
    }

    /// A `/timing` row (the last one of a tick counts, as in a map by tick).
    pub(super) fn row(
        &mut self,
        m: Message<'_>,
        emit: &mut impl FnMut(Out<'_>),
    ) -> Result<(), ReadError> {
        let k = self.seq(m.log_time);
        if k < self.rows_done {
            return Err(self.out_of_order(m, k, self.newest_row));
        }
        let row = parse::<TimingRow>(self.path, m)?;
        *self.rows.entry(k) = row;
        if k > self.newest_row {
            self.newest_row = k;
            while let Some(first) = self.rows.first_key() {
                if first + WINDOW >= self.newest_row {
                    break;
                }
                self.emit_first_row(emit);
            }
        }
        Ok(())
    }

    /// Everything still in the window out, in tick order (the end of the pass).
    pub(super) fn finish(&mut self, emit: &mut impl FnMut(Out<'_>)) {
        while !self.parts.is_empty() {
            self.emit_first(emit);
        }
        while !self.rows.is_empty() {
            self.emit_first_row(emit);
        }
    }

    /// The oldest tick out of the window: handed on if complete (the last one of a killed run
    /// may be cut off), marked withheld if a fault withheld its command.
    fn emit_first(&mut self, emit: &mut impl FnMut(Out<'_>)) {
        let Some((seq, p)) = self.parts.pop_first() else {
            return;
        };
        self.done = seq + 1;
        let withheld = self.withheld.contains(&seq);
        while self.withheld.first().is_some_and(|&k| k <= seq) {
            self.withheld.pop_first();
        }
        if p.have != HAVE_ALL {
            return;
        }
        let (Some(mut tick), Some(state)) = (p.tick, p.state) else {
            return;
        };
        tick.seq = seq;
        tick.sim_time_ns = seq * self.dt_ns;
        let rec = TickRecord {
            tick,
            state,
            voltage: p.voltage,
            // The law ran all the same; only a tick without a command can be withheld.
            withheld: p.voltage.is_none() && withheld,
        };
        emit(Out::Tick(&rec));
    }

    /// The oldest `/timing` row out of the window.
    fn emit_first_row(&mut self, emit: &mut impl FnMut(Out<'_>)) {
        if let Some((k, row)) = self.rows.pop_first() {
            self.rows_done = k + 1;
            emit(Out::Row(k, &row));
        }
    }
}

/// The reference a tick starts from before its messages fill it in.
fn zero_reference() -> puma_model::trajectory::ReferenceSample {
    puma_model::trajectory::ReferenceSample {
        q: puma_model::Vec6::zeros(),
        qd: puma_model::Vec6::zeros(),
        qdd: puma_model::Vec6::zeros(),
        cartesian: None,
    }
}
