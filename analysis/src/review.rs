//! The review of a recording: its timing figures back from `/timing` (every row into its
//! tick's verdict, aggregated by the same [`TimingTally`] as the run's own `summary.json`, so
//! a complete recording reviews to the same figures, value for value), what `review` prints,
//! and `report.md`. The reader (`puma-recording`) finds what the recording holds; this module
//! only reports it.

use crate::metrics::RunSummary;
use puma_record::coverage::{total, Coverage, TickSpan};
use puma_record::log::INCOMPLETE_LINE;
use puma_record::stats::Percentiles;
use puma_record::timing::{HopsLost, HopsSummary, TimingRow, TimingTally};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// What the reader found in a recording, besides its ticks.
#[derive(Debug, Clone, Copy)]
pub struct Recording<'a> {
    /// The file.
    pub file: &'a Path,
    /// Its `run` metadata.
    pub metadata: &'a BTreeMap<String, String>,
    /// It has no summary section (a killed writer); it ends at its last complete chunk.
    pub truncated: bool,
    /// What it covers of the run's ticks.
    pub coverage: &'a Coverage,
    /// Its `/log` lines (tick, level, text).
    pub log: &'a [(u64, u8, String)],
    /// The run's own deadline misses and skipped ticks (its `run_result`), if it wrote them.
    pub run_counts: Option<(u64, u64)>,
    /// Complete ticks in it.
    pub ticks: usize,
}

impl Recording<'_> {
    /// Why its run had no clock (`None`: a realtime run), from its `mode` metadata.
    pub fn no_clock(&self) -> Option<&'static str> {
        no_clock(self.metadata.get("mode").map_or("", String::as_str))
    }

    /// The `/log` lines that say the recording is incomplete (the run's own warning).
    pub fn incomplete_lines(&self) -> impl Iterator<Item = &str> {
        self.log
            .iter()
            .map(|(_, _, t)| t.as_str())
            .filter(|t| t.starts_with(INCOMPLETE_LINE))
    }
}

/// The timing figures of `/timing` (`timing` in `review.json`).
#[derive(Debug, Clone, Serialize)]
pub struct ReviewTiming {
    /// Overshoot of the supervisor's timer sleep, over the released ticks (`summary.json`
    /// counts the skipped releases' wake-ups too).
    pub wake_latency_us: Percentiles,
    /// Actual minus scheduled release, over the released ticks.
    pub release_error_us: Percentiles,
    /// State latency.
    pub state_latency_us: Percentiles,
    /// Loop latency.
    pub loop_latency_us: Percentiles,
    /// The loop hop by hop.
    pub hops_us: HopsSummary,
    /// Released ticks without a sample of each hop.
    pub hops_lost: HopsLost,
    /// Plant compute.
    pub plant_compute_us: Percentiles,
    /// Controller compute.
    pub controller_compute_us: Percentiles,
    /// Deadline misses the recording decides (none inferred from a gap).
    pub deadline_misses: u64,
    /// Ticks the supervisor skipped (not the ticks missing from the recording).
    pub skipped_ticks: u64,
    /// Released ticks the plant never answered (no state: missing from the recording, not a
    /// gap of it; their voltages missed).
    pub unanswered_ticks: u64,
    /// `/timing` rows whose deadline the recording cannot decide (the state after them may be
    /// in a gap; older recordings only).
    pub undecided_ticks: u64,
    /// Released ticks whose voltage never reached the plant.
    pub voltages_lost: u64,
    /// Released ticks whose state never came.
    pub states_lost: u64,
}

/// The figures of `/timing` accumulated row by row, as a pass over the recording reads them
/// (in tick order), in fixed memory: the same [`TimingTally`] as the run's own.
#[derive(Debug, Clone)]
pub struct TimingRows {
    tally: TimingTally,
    rows: u64,
    undecided: u64,
}

impl Default for TimingRows {
    fn default() -> Self {
        TimingRows {
            tally: TimingTally::new(),
            rows: 0,
            undecided: 0,
        }
    }
}

impl TimingRows {
    /// No row yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The row of tick `k` (in tick order).
    pub fn push(&mut self, k: u64, r: &TimingRow) {
        self.tally.push(&r.timing(k));
        self.rows += 1;
        self.undecided += u64::from(r.miss_undecided == Some(true));
    }

    /// The figures of the rows pushed (`None`: none, an in-process run), with what the
    /// recording covers.
    pub fn figures(&self, coverage: &Coverage) -> Option<ReviewTiming> {
        if self.rows == 0 {
            return None;
        }
        let t = &self.tally;
        Some(ReviewTiming {
            wake_latency_us: t.wake.percentiles(),
            release_error_us: t.release_error.percentiles(),
            state_latency_us: t.state.percentiles(),
            loop_latency_us: t.loop_latency.percentiles(),
            hops_us: t.hops.percentiles(),
            hops_lost: t.hops_lost(),
            plant_compute_us: t.plant_compute.percentiles(),
            controller_compute_us: t.controller_compute.percentiles(),
            deadline_misses: coverage.deadline_misses,
            skipped_ticks: total(&coverage.skipped),
            unanswered_ticks: total(&coverage.unanswered),
            undecided_ticks: self.undecided,
            voltages_lost: t.voltages_lost,
            states_lost: t.states_lost,
        })
    }
}

/// Why a recording's run had no clock to measure latencies by (`None`: a realtime run, which
/// had one), from its `mode`: the run's own `summary.json` and table give no latency for it
/// either.
pub fn no_clock(mode: &str) -> Option<&'static str> {
    match mode {
        "realtime" => None,
        "lockstep" | "lock-step" => Some("lock-step"),
        "inprocess" | "in-process" => Some("in-process"),
        "resim" | "resim-free" => Some("re-simulated in lock-step"),
        _ => Some("not a realtime run"),
    }
}

impl ReviewTiming {
    /// The figures of every `/timing` row (`None`: the recording has none, an in-process run).
    pub fn of(rows: &[(u64, TimingRow)], coverage: &Coverage) -> Option<Self> {
        let mut t = TimingRows::new();
        for (k, r) in rows {
            t.push(*k, r);
        }
        t.figures(coverage)
    }

    /// What `review` prints of the timing: the figures `summary.json` has, in its words. A run
    /// without a clock (`no_clock`: why, from [`no_clock`]) has no latency to print.
    pub fn lines(&self, no_clock: Option<&str>) -> String {
        if let Some(why) = no_clock {
            return format!(
                "timing from /timing: loop latency: no clock ({why}), no latency figures; {} deadline misses, {} skipped ticks; {} voltages and {} states never came\n",
                self.deadline_misses, self.skipped_ticks, self.voltages_lost, self.states_lost
            );
        }
        let p = |x: &Percentiles| format!("p50 {:.1} us, p99 {:.1} us", x.p50, x.p99);
        let h = &self.hops_us;
        format!(
            "timing from /timing: loop latency {}; state latency {}; {} deadline misses, {} skipped ticks; {} voltages and {} states never came\nloop hop by hop, p50 us: release -> plant {:.1}, plant step {:.1}, state -> controller {:.1}, controller step {:.1}, voltage -> plant {:.1}\n",
            p(&self.loop_latency_us),
            p(&self.state_latency_us),
            self.deadline_misses,
            self.skipped_ticks,
            self.voltages_lost,
            self.states_lost,
            h.release_to_plant.p50,
            h.plant_step.p50,
            h.state_to_controller.p50,
            h.controller_step.p50,
            h.voltage_to_plant.p50
        )
    }
}

/// "recording gap: N ticks from tick A (t = … s)".
pub fn gap_text(g: &TickSpan) -> String {
    format!(
        "recording gap: {} tick{} from tick {} (t = {:.3} s)",
        g.ticks,
        if g.ticks == 1 { "" } else { "s" },
        g.first_tick,
        g.t_s
    )
}

/// When the run's own counts (its `run_result`) differ from what the recording shows: the
/// rest happened in the gaps (a skip or a miss whose records were lost).
pub fn run_counts_note(rec: &Recording, t: Option<&ReviewTiming>) -> Option<String> {
    let ((misses, skipped), t) = (rec.run_counts?, t?);
    ((misses, skipped) != (t.deadline_misses, t.skipped_ticks)).then(|| {
        format!(
            "note: the run itself counted {misses} deadline misses and {skipped} skipped ticks (its run_result); the recording shows {} and {}{}",
            t.deadline_misses,
            t.skipped_ticks,
            if rec.coverage.gaps.is_empty() {
                String::new()
            } else {
                "; the others fall in its gaps".into()
            }
        )
    })
}

/// What `review` prints after the metrics table: the timing, the gaps and notes.
pub fn printed(rec: &Recording, timing: Option<&ReviewTiming>) -> String {
    let mut s = String::new();
    match (timing, rec.no_clock()) {
        (Some(t), clock) => s.push_str(&t.lines(clock)),
        (None, Some(why)) => {
            let _ = writeln!(
                s,
                "timing: loop latency: no clock ({why}), no latency figures; the recording has no /timing rows"
            );
        }
        (None, None) => {}
    }
    for line in rec.incomplete_lines() {
        let _ = writeln!(s, "{line}");
    }
    let cov = rec.coverage;
    for g in &cov.gaps {
        let _ = writeln!(s, "{}", gap_text(g));
    }
    let unanswered = total(&cov.unanswered);
    if unanswered > 0 {
        let _ = writeln!(
            s,
            "{unanswered} released tick(s) the plant never answered (no state, so not in the recording; not a gap of it)"
        );
    }
    if !cov.gaps.is_empty() {
        let _ = writeln!(
            s,
            "the recording lacks {} tick(s) in {} gap(s) (their records never reached the file): not counted as deadline misses or skipped ticks{}",
            total(&cov.gaps),
            cov.gaps.len(),
            timing
                .filter(|t| t.undecided_ticks > 0)
                .map(|t| format!(
                    "; the deadline of {} tick(s) right before them is undecided",
                    t.undecided_ticks
                ))
                .unwrap_or_default()
        );
    }
    if let Some(note) = run_counts_note(rec, timing) {
        let _ = writeln!(s, "{note}");
    }
    if rec.truncated {
        let _ = writeln!(
            s,
            "note: the recording is truncated (a killed run); the review covers its {} complete ticks",
            rec.ticks
        );
    }
    s
}

/// `report.md`: the review of a recording, for people.
pub fn report(rec: &Recording, s: &RunSummary, t: Option<&ReviewTiming>) -> String {
    let mut r = String::new();
    report_header(&mut r, rec, s);
    let _ = writeln!(r, "## Tracking and control\n\n```\n{}```\n", s.table());
    match (t, rec.no_clock()) {
        (Some(t), clock) => report_timing(&mut r, t, clock),
        (None, Some(why)) => {
            let _ = writeln!(
                r,
                "## Timing\n\nNo clock ({why}): no latency figures; the recording has no `/timing` rows.\n"
            );
        }
        (None, None) => {}
    }
    if let Some(note) = run_counts_note(rec, t) {
        let _ = writeln!(r, "{}.\n", note.trim_start_matches("note: "));
    }
    report_gaps(&mut r, rec);
    report_log(&mut r, rec);
    let _ = writeln!(r, "\n## Plots\n");
    let mut plots = vec!["joints", "errors", "voltages"];
    if s.tracking.cartesian_rms_mm.is_some() {
        plots.extend(["butterfly", "cartesian_error"]);
    }
    for p in plots {
        let _ = writeln!(r, "![{p}]({p}.png)\n");
    }
    r
}

fn report_header(r: &mut String, rec: &Recording, s: &RunSummary) {
    let g = |k: &str| rec.metadata.get(k).map(String::as_str).unwrap_or("?");
    let _ = writeln!(r, "# Review of `{}`\n", rec.file.display());
    let _ = writeln!(
        r,
        "Rebuilt from the recording alone{}.\n",
        if rec.truncated {
            " (truncated: a killed run; up to its last complete chunk)"
        } else {
            ""
        }
    );
    let _ = writeln!(r, "| | |\n|---|---|");
    for (k, label) in [
        ("scenario", "scenario"),
        ("controller", "controller"),
        ("mode", "mode"),
        ("dt_s", "step (s)"),
        ("seed", "seed"),
        ("git_revision", "git revision"),
        ("host", "host"),
        ("kernel", "kernel"),
        ("started_utc", "started (UTC)"),
        ("run_id", "run id"),
    ] {
        let _ = writeln!(r, "| {label} | `{}` |", g(k));
    }
    let _ = writeln!(r, "| ticks | {} ({:.3} s) |\n", s.ticks, s.duration_s);
}

fn report_timing(r: &mut String, t: &ReviewTiming, no_clock: Option<&str>) {
    let _ = writeln!(r, "## Timing (from `/timing`)\n");
    if let Some(why) = no_clock {
        let _ = writeln!(
            r,
            "No clock ({why}): no latency figures, only the compute times.\n"
        );
    }
    let _ = writeln!(
        r,
        "| latency (us) | p50 | p90 | p99 | p99.9 | max | count |\n|---|---|---|---|---|---|---|"
    );
    let hops = t.hops_us.named();
    let latencies = [
        ("wake", &t.wake_latency_us),
        ("release error", &t.release_error_us),
        ("state", &t.state_latency_us),
        ("loop", &t.loop_latency_us),
    ];
    let clocked = no_clock.is_none();
    for (n, p) in latencies
        .into_iter()
        .chain(hops)
        .filter(|_| clocked)
        .chain([
            ("plant compute", &t.plant_compute_us),
            ("controller compute", &t.controller_compute_us),
        ])
    {
        let _ = writeln!(
            r,
            "| {n} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {} |",
            p.p50, p.p90, p.p99, p.p999, p.max, p.count
        );
    }
    let _ = writeln!(
        r,
        "\nDeadline misses: {}; skipped ticks: {}{}.\n",
        t.deadline_misses,
        t.skipped_ticks,
        if t.undecided_ticks > 0 {
            format!(
                "; undecided (the state after them is missing from the recording): {}",
                t.undecided_ticks
            )
        } else {
            String::new()
        }
    );
}

fn report_gaps(r: &mut String, rec: &Recording) {
    let cov = rec.coverage;
    let _ = writeln!(r, "## Recording gaps\n");
    let incomplete: Vec<&str> = rec.incomplete_lines().collect();
    if cov.gaps.is_empty() && incomplete.is_empty() {
        let _ = writeln!(
            r,
            "None: every tick up to the last one is in the recording or was skipped by the supervisor.\n"
        );
    } else {
        for line in &incomplete {
            let _ = writeln!(r, "- `/log`: {line}");
        }
        for g in &cov.gaps {
            let _ = writeln!(r, "- {}", gap_text(g));
        }
        let _ = writeln!(
            r,
            "\n{} tick(s) missing from the recording in {} gap(s) (their records never reached the file: lost on the way to the writer, or cut out); not counted as deadline misses or skipped ticks, and left out of every number above.\n",
            total(&cov.gaps),
            cov.gaps.len()
        );
    }
    let unanswered = total(&cov.unanswered);
    if unanswered > 0 {
        let _ = writeln!(
            r,
            "Not gaps: {unanswered} released tick(s) the plant never answered (no state ever existed; their voltages missed): {}.\n",
            cov.unanswered
                .iter()
                .map(|u| format!("{} from tick {}", u.ticks, u.first_tick))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
}

fn report_log(r: &mut String, rec: &Recording) {
    let _ = writeln!(r, "## Log\n");
    for (tick, level, text) in rec.log.iter().take(60) {
        let lvl = match level {
            2 => "INFO",
            3 => "WARNING",
            4 => "ERROR",
            5 => "FATAL",
            _ => "DEBUG",
        };
        let _ = writeln!(r, "- tick {tick}: **{lvl}** {text}");
    }
    if rec.log.len() > 60 {
        let _ = writeln!(r, "- ... {} more lines in `/log`", rec.log.len() - 60);
    }
}
