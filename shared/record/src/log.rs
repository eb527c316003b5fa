//! What the stack hands to the recorder besides its tick records: lines for `/log`, metadata,
//! the supervisor's skips and misses; and the sink that takes them ([`LogSink`]), which the
//! recording implements. The stack never knows how or where they are written.

use crate::record::TickRecord;
use crate::timing::TickTiming;
use puma_messages::Voltage;
use std::collections::BTreeMap;

/// How the `/log` line that says a recording is incomplete (its writer's queue dropped records)
/// begins: the run writes it, the reader finds the dropped ticks in it, `review` repeats it.
pub const INCOMPLETE_LINE: &str = "recording incomplete";

/// `foxglove.Log` levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Info.
    Info = 2,
    /// Warning.
    Warning = 3,
    /// Error.
    Error = 4,
    /// Fatal.
    Fatal = 5,
}

/// What the supervisor's loop hands to the writer thread. Per-tick records are `Copy` values;
/// text only travels on rare paths (start, faults, the end).
// Records travel by value through the preallocated queue to the writer: boxing the large one
// would allocate on the tick path.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum LogRecord {
    /// A complete tick of the run (its per-tick topics), in order of `seq`.
    Record(TickRecord),
    /// A settled tick's timing verdict (its `/timing` row), in order of `seq`.
    Timing(TickTiming),
    /// A sample the controller published (a voltage, or the marker of a withheld one), as the
    /// supervisor received it (`/voltage`).
    Voltage(Voltage),
    /// Voltage `seq` missed its deadline (`run` in a row).
    Miss {
        /// The tick.
        seq: u64,
        /// Consecutive misses.
        run: u32,
    },
    /// `count` ticks from `first` were skipped.
    Skipped {
        /// First skipped tick.
        first: u64,
        /// How many.
        count: u64,
    },
    /// A line for `/log`.
    Message {
        /// The tick it refers to.
        tick: u64,
        /// Level.
        level: Level,
        /// Text.
        text: String,
        /// Close the chunk right after it (faults, safe stop).
        flush: bool,
    },
    /// The RT knobs every process got (once the children reported them), as the JSON of
    /// `timing.rt` (the `rt_granted` key of the `run` metadata).
    Granted(String),
    /// A metadata record.
    Metadata(String, BTreeMap<String, String>),
}

impl LogRecord {
    /// The tick a record belongs to, if any.
    pub fn tick(&self) -> Option<u64> {
        match self {
            LogRecord::Record(r) => Some(r.tick.seq),
            LogRecord::Timing(t) => Some(t.seq),
            LogRecord::Voltage(v) => Some(v.seq),
            LogRecord::Miss { seq, .. } => Some(*seq),
            LogRecord::Skipped { first, .. } => Some(*first),
            LogRecord::Message { tick, .. } => Some(*tick),
            _ => None,
        }
    }
}

/// Where the stack sends its [`LogRecord`]s. `send` never blocks a realtime loop (what does not
/// fit is counted by the sink); `send_blocking` waits for room (off the tick path only).
pub trait LogSink: Send + Sync {
    /// Hand a record over.
    fn send(&self, r: LogRecord);
    /// Hand a record over, waiting for room.
    fn send_blocking(&self, r: LogRecord) {
        self.send(r)
    }
}

/// A sink that discards everything (no recording).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoLog;

impl LogSink for NoLog {
    fn send(&self, _: LogRecord) {}
}
