//! What the recording covers of the run's ticks ([`coverage`]): skipped, never answered, lost
//! (gaps), and the deadline misses, from the complete ticks, the `/timing` rows and the
//! writer's `/log` lines (parsed here).

use super::ranges::Ranges;
use puma_record::coverage::Coverage;
use puma_record::log::INCOMPLETE_LINE;
use puma_record::timing::TimingRow;
use std::collections::{BTreeMap, BTreeSet};

/// The `/log` line the writer adds for every supervisor skip (`LogRecord::Skipped`).
const SKIP_LINE: &str = "release more than a period late: ";
/// The `/log` line the writer adds for every deadline miss (`LogRecord::Miss`).
const MISS_LINE: &str = "deadline miss: voltage ";
/// The `/log` line a re-simulation adds for the ticks the recorded plant never answered (the
/// pattern it imposed): missing from its recording, not a loss of it.
pub const NOT_ANSWERED_LINE: &str = "not answered, as in the recorded run: ";

/// `(first, count)` of a writer's skip line: "release more than a period late: N tick(s)
/// skipped from tick F".
fn skip_line(text: &str) -> Option<(u64, u64)> {
    let rest = text.strip_prefix(SKIP_LINE)?;
    let count = rest.split_whitespace().next()?.parse().ok()?;
    let first = rest.split_whitespace().next_back()?.parse().ok()?;
    Some((first, count))
}

/// The tick of a writer's deadline-miss line: "deadline miss: voltage K did not reach ...".
fn miss_line(text: &str) -> Option<u64> {
    text.strip_prefix(MISS_LINE)?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// `(first, count)` of a re-simulation's not-answered line: "not answered, as in the recorded
/// run: N tick(s) from tick F".
fn not_answered_line(text: &str) -> Option<(u64, u64)> {
    let rest = text.strip_prefix(NOT_ANSWERED_LINE)?;
    let (count, rest) = rest.split_once(" tick(s) from tick ")?;
    Some((rest.trim().parse().ok()?, count.parse().ok()?))
}

/// The ticks "between ticks A and B" of a run's "recording incomplete" line: the first and the
/// last tick whose records its writer's queue dropped.
fn incomplete_line(text: &str) -> Option<(u64, u64)> {
    let rest = text.strip_prefix(INCOMPLETE_LINE)?;
    let span = &rest[rest.find("between ticks ")? + "between ticks ".len()..];
    let mut words = span.split_whitespace();
    let first = words.next()?.parse().ok()?;
    let last = words.nth(1)?.parse().ok()?;
    Some((first, last))
}

/// What a `/timing` row says that the coverage needs; kept only for the rows that say
/// something of the ticks around them (a skip, ticks never answered, a miss), so that memory
/// grows with the run's incidents, not with its length.
#[derive(Debug, Clone, Copy)]
struct RowFacts {
    answered: Option<bool>,
    skipped_ticks: u64,
    recording_gap_ticks: Option<u64>,
    unanswered_ticks: Option<u64>,
    miss: bool,
    miss_undecided: Option<bool>,
}

impl RowFacts {
    /// The facts of `r`, if it says anything the coverage uses.
    fn of(r: &TimingRow) -> Option<Self> {
        let said = r.answered == Some(false)
            || r.miss
            || (r.recording_gap_ticks.is_some()
                && r.unanswered_ticks
                    .is_some_and(|u| u > 0 || r.skipped_ticks > 0));
        said.then_some(RowFacts {
            answered: r.answered,
            skipped_ticks: r.skipped_ticks,
            recording_gap_ticks: r.recording_gap_ticks,
            unanswered_ticks: r.unanswered_ticks,
            miss: r.miss,
            miss_undecided: r.miss_undecided,
        })
    }
}

/// What the coverage is computed from, gathered in one pass: the complete ticks (as runs of
/// consecutive ticks) and the `/timing` rows that say something.
#[derive(Debug, Default)]
pub(super) struct CoverageInput {
    /// Runs `[first, end)` of complete ticks, ascending.
    recorded: Vec<(u64, u64)>,
    /// The rows that say something, by tick.
    rows: BTreeMap<u64, RowFacts>,
}

impl CoverageInput {
    /// The next complete tick (ascending).
    pub(super) fn recorded(&mut self, seq: u64) {
        match self.recorded.last_mut() {
            Some((_, end)) if *end == seq => *end = seq + 1,
            _ => self.recorded.push((seq, seq + 1)),
        }
    }

    /// The `/timing` row of tick `k` (in tick order, one per tick).
    pub(super) fn row(&mut self, k: u64, r: &TimingRow) {
        match RowFacts::of(r) {
            Some(f) => {
                self.rows.insert(k, f);
            }
            None => {
                self.rows.remove(&k);
            }
        }
    }

    /// The last complete tick.
    pub(super) fn last_recorded(&self) -> Option<u64> {
        self.recorded.last().map(|&(_, end)| end - 1)
    }
}

/// What the recording covers. `input`: the complete ticks and the `/timing` rows; `last`: the
/// last tick the run had, if known (else the last recorded one); `lossy`: records were dropped
/// but the recording does not say of which ticks.
pub(super) fn coverage(
    input: &CoverageInput,
    log: &[(u64, u8, String)],
    last: Option<u64>,
    lossy: bool,
    dt_s: f64,
) -> Coverage {
    let rows = &input.rows;
    let mut said = Said::of_log(log, lossy);
    said.add_rows(rows);
    said.add_logged_misses();
    let Some(last_recorded) = input.last_recorded() else {
        return Coverage {
            skipped: said.skips.spans(dt_s),
            deadline_misses: said.logged_misses.len() as u64,
            ..Coverage::default()
        };
    };
    let end = last.unwrap_or(0).max(last_recorded) + 1;
    let missing = missing(&input.recorded, end, &said.skips);
    let (gaps, unanswered) = gaps_and_unanswered(&missing, &said.unanswered);
    let Said {
        skips,
        logged_misses,
        ..
    } = said;
    let misses = decided_misses(rows, logged_misses, &skips, &gaps);
    Coverage {
        skipped: skips.spans(dt_s),
        unanswered: unanswered.spans(dt_s),
        gaps: gaps.spans(dt_s),
        deadline_misses: misses.len() as u64,
    }
}

/// What the `/log` lines and the `/timing` rows say of the run's ticks.
#[derive(Default)]
struct Said {
    /// Skipped ticks.
    skips: Ranges,
    /// Ticks whose records may have been dropped.
    dropped: Ranges,
    /// Ticks the supervisor logged as deadline misses.
    logged_misses: BTreeSet<u64>,
    /// Ticks never answered.
    unanswered: Ranges,
}

impl Said {
    /// What the writer's (and a re-simulation's) `/log` lines say; `lossy`: every tick's
    /// records may have been dropped if no line says which.
    fn of_log(log: &[(u64, u8, String)], lossy: bool) -> Self {
        let mut said = Said::default();
        for (_, _, text) in log {
            if let Some((first, count)) = not_answered_line(text) {
                said.unanswered.add(first, first.saturating_add(count));
            }
            if let Some((first, count)) = skip_line(text) {
                said.skips.add(first, first.saturating_add(count));
            }
            if let Some(k) = miss_line(text) {
                said.logged_misses.insert(k);
            }
            if let Some((first, last)) = incomplete_line(text) {
                said.dropped.add(first, last.saturating_add(1));
            }
        }
        if lossy && said.dropped.is_empty() {
            said.dropped.add(0, u64::MAX);
        }
        said
    }

    /// A row accounts for the ticks between the tick written before it and itself: skipped
    /// (their `/log` lines, or right before it if those were cut out of the file), never
    /// answered (all of the others if none was lost on the way) and lost.
    fn add_rows(&mut self, rows: &BTreeMap<u64, RowFacts>) {
        for (&k, r) in rows {
            if r.answered == Some(false) {
                // A released tick whose state never came: its verdict says so.
                self.unanswered.add(k, k + 1);
            }
            let (Some(gap), Some(unans)) = (r.recording_gap_ticks, r.unanswered_ticks) else {
                // An older recording: `skipped_ticks` was every missing tick, skipped or not.
                continue;
            };
            let from = k.saturating_sub(r.skipped_ticks + gap + unans);
            let shown = self.skips.count_in(from, k);
            if shown < r.skipped_ticks {
                self.skips.add(k - (r.skipped_ticks - shown), k);
            }
            if unans > 0 && gap == 0 {
                self.unanswered.add(from, k);
            }
        }
    }

    /// A tick the supervisor logged as missed and whose records were not dropped: its state
    /// never existed.
    fn add_logged_misses(&mut self) {
        for &k in &self.logged_misses {
            if !self.dropped.contains(k) {
                self.unanswered.add(k, k + 1);
            }
        }
    }
}

/// The ticks of [0, `end`) neither recorded (`recorded`: runs of complete ticks, ascending)
/// nor skipped.
fn missing(recorded: &[(u64, u64)], end: u64, skips: &Ranges) -> Vec<(u64, u64)> {
    let mut missing = Vec::new();
    let mut at = 0;
    for &(first, run_end) in recorded {
        if first > at {
            skips.outside(at, first, &mut missing);
        }
        at = run_end;
    }
    if end > at {
        skips.outside(at, end, &mut missing);
    }
    missing
}

/// The missing ticks split into the gaps (lost) and the ones never answered.
fn gaps_and_unanswered(missing: &[(u64, u64)], unanswered: &Ranges) -> (Ranges, Ranges) {
    let (mut gap_parts, mut unanswered_parts) = (Vec::new(), Vec::new());
    for &(a, b) in missing {
        unanswered.outside(a, b, &mut gap_parts);
        unanswered.inside(a, b, &mut unanswered_parts);
    }
    (Ranges::of(gap_parts), Ranges::of(unanswered_parts))
}

/// The deadline misses: the logged ones and the supervisor's own decisions, whether or not
/// their ticks are in the recording.
fn decided_misses(
    rows: &BTreeMap<u64, RowFacts>,
    logged_misses: BTreeSet<u64>,
    skips: &Ranges,
    gaps: &Ranges,
) -> BTreeSet<u64> {
    let mut misses = logged_misses;
    for (&k, r) in rows {
        let decided = match r.miss_undecided {
            Some(u) => !u,
            // An older recording decided with the next state it had: only trust it when the
            // next tick released is not in a gap.
            None => {
                let mut next = k + 1;
                while skips.contains(next) {
                    next += 1;
                }
                !gaps.contains(next)
            }
        };
        if r.miss && decided {
            misses.insert(k);
        }
    }
    misses
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_writers_lines_parse() {
        assert_eq!(
            skip_line("release more than a period late: 13 tick(s) skipped from tick 918"),
            Some((918, 13))
        );
        assert_eq!(miss_line("deadline miss: voltage 1684 did not reach the plant before the next release (1 in a row); the last voltage is held"), Some(1684));
        assert_eq!(incomplete_line("recording incomplete: 7801 record(s) dropped because the writer fell behind, between ticks 4076 and 6029 (t = 4.076 s to 6.029 s)"), Some((4076, 6029)));
        assert_eq!(skip_line("run start: x"), None);
        assert_eq!(
            not_answered_line(&format!("{NOT_ANSWERED_LINE}8 tick(s) from tick 61")),
            Some((61, 8))
        );
    }
}
