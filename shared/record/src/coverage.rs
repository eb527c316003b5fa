//! What a recording holds of its run's ticks: the runs of ticks it lacks (skipped by the
//! supervisor, never answered by the plant, or lost on the way: its gaps) and the deadline
//! misses it shows. The reader (`puma-recording`) finds them; `review` reports them.

use serde::Serialize;

/// A run of ticks: `ticks` ticks from `first_tick`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TickSpan {
    /// The first tick.
    pub first_tick: u64,
    /// How many.
    pub ticks: u64,
    /// Simulated time of the first tick, s.
    pub t_s: f64,
}

/// The ticks of a run, from tick 0 to the last one recorded (or the last one scheduled, for a
/// completed run), that are not in its recording, and why; and its deadline misses.
#[derive(Debug, Clone, Default)]
pub struct Coverage {
    /// Ticks the supervisor skipped (its `/log` lines, or the `/timing` rows' counts).
    pub skipped: Vec<TickSpan>,
    /// Released ticks the plant never answered (no state ever existed): the supervisor logged
    /// their deadline miss outside the ticks whose records were dropped, or the writer saw no
    /// record lost before them.
    pub unanswered: Vec<TickSpan>,
    /// The recording's gaps: the other missing ticks, whose records were lost on the way to
    /// the writer (or cut out of the file). Neither skipped ticks nor deadline misses.
    pub gaps: Vec<TickSpan>,
    /// The deadline misses the recording shows: the supervisor's own (its `/log` lines, one
    /// per miss) and the `/timing` rows that decided one. Never inferred from a gap: an older
    /// recording's `miss` right before a gap is not counted.
    pub deadline_misses: u64,
}

/// The ticks in `spans`.
pub fn total(spans: &[TickSpan]) -> u64 {
    spans.iter().map(|s| s.ticks).sum()
}
