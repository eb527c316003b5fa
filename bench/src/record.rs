//! The recorder's throughput (`record`): how many records per second the supervisor's MCAP
//! writer thread sustains, and in how much memory, for recordings of any length.
//!
//! The records are real: an in-process run of the scenario gives every tick's tick, state and
//! voltage, tick by tick as they are sent (the run's physics, a few µs a tick, on the sending
//! thread; nothing is held, so memory does not grow with the length); the clock fields a process run would carry (release, wake-up, send and receive
//! stamps, compute times) are filled with plausible, slightly jittered values so that the
//! `/timing` rows are written exactly as in a real-time run. Per tick the bench sends what the
//! supervisor's real-time loop sends (`supervisor/src/stack.rs`): `Tick`, `Woke`, and from the
//! drains a `State` and a `Voltage`, as fast as it can, through a real [`Logger`] into a real
//! file, waiting for queue space whenever the queue is full (nothing is dropped). The wall time
//! runs from the first send to [`Logger::finish`] returning (the file finished and closed).

use puma_messages::NO_SEQ;
use puma_record::log::LogRecord;
use puma_record::record::{RunRecord, TickRecord};
use puma_record::schedule::Schedule;
use puma_record::timing::{tick_timing, End, TickFacts, Woke};
use puma_recording::mcap_log::{self, LogInfo, Logger, QUEUE_CAPACITY};
use puma_runtime::clock::monotonic_ns;
use puma_runtime::rt::ThreadSched;
use puma_scenario::{ControllerChoice, Scenario};
use puma_stack::{inprocess, scenarios};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to run.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Scenario (file or built-in name).
    pub scenario: String,
    /// Simulated length, s (the number of ticks recorded).
    pub seconds: f64,
    /// Run the writer as in a lock-step run (its `/timing` rows carry no clock fields) instead
    /// of as in a real-time run.
    pub lockstep: bool,
}

/// `record` in the JSON.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RecordReport {
    /// Scenario.
    pub scenario: String,
    /// Simulated length, s.
    pub seconds: f64,
    /// Ticks recorded.
    pub ticks: u64,
    /// Records sent to the writer thread (`Tick`, `Woke`, `State`, `Voltage` per tick).
    pub records: u64,
    /// Records per second of wall time, first send to the file finished.
    pub records_per_s: f64,
    /// Ticks per second of wall time.
    pub ticks_per_s: f64,
    /// `ticks_per_s` / 1000: how many times faster than a 1 kHz run needs.
    pub x_real_time_1khz: f64,
    /// Wall time, first send to `Logger::finish` returning, s.
    pub wall_s: f64,
    /// Size of the finished file, bytes.
    pub mcap_bytes: u64,
    /// Messages in the file (the writer's count).
    pub mcap_messages: u64,
    /// Records the writer reports lost (0: the bench waits for queue space).
    pub log_dropped: u64,
    /// How the writer ran: `realtime` (timing rows with clock fields) or `lockstep`.
    pub writer_mode: String,
    /// The writer's queue, records.
    pub queue_capacity: usize,
    /// How the writer thread was scheduled (it inherits the bench's main thread, as in a run).
    pub writer_sched: Option<ThreadSched>,
    /// MB (10^6 bytes) of the file written per second of wall time.
    #[serde(default)]
    pub mb_per_s: f64,
    /// Peak resident set of the process that measured it, MB (`ru_maxrss`; null where it did
    /// other work too, as in `puma-bench all`).
    #[serde(default)]
    pub peak_rss_mb: Option<f64>,
    /// Every length measured, each in a process of its own (`--durations`; the fields above
    /// are the first one's), or this one alone.
    #[serde(default)]
    pub lengths: Vec<RecordLength>,
}

/// The writer on one length of recording (`RecordReport::lengths`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RecordLength {
    /// Simulated length, s.
    pub seconds: f64,
    /// Ticks recorded.
    pub ticks: u64,
    /// Wall time, first send to the file finished, s.
    pub wall_s: f64,
    /// Ticks per second of wall time.
    pub ticks_per_s: f64,
    /// Records per second of wall time.
    pub records_per_s: f64,
    /// MB (10^6 bytes) of the file per second of wall time.
    pub mb_per_s: f64,
    /// Size of the finished file, bytes.
    pub mcap_bytes: u64,
    /// Peak resident set of the process, MB.
    pub peak_rss_mb: Option<f64>,
}

impl RecordReport {
    /// Its measurement as one length.
    pub fn length(&self) -> RecordLength {
        RecordLength {
            seconds: self.seconds,
            ticks: self.ticks,
            wall_s: self.wall_s,
            ticks_per_s: self.ticks_per_s,
            records_per_s: self.records_per_s,
            mb_per_s: self.mb_per_s,
            mcap_bytes: self.mcap_bytes,
            peak_rss_mb: self.peak_rss_mb,
        }
    }
}

/// Peak resident set of this process so far, MB (`ru_maxrss`).
pub fn peak_rss_mb() -> Option<f64> {
    // SAFETY: a zeroed rusage is a valid value for getrusage to fill in.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: the pointer is to a live local.
    let r = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    // ru_maxrss is in KiB on Linux.
    (r == 0).then(|| usage.ru_maxrss as f64 * 1024.0 / 1e6)
}

/// A small deterministic generator for the jitter of the stamps.
struct Jitter(u64);

impl Jitter {
    /// A value in `0..span` ns.
    fn ns(&mut self, span: u64) -> u64 {
        // xorshift64*
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) % span.max(1)
    }
}

/// The records of tick `k` as a real-time run sends them, with plausible clock stamps
/// (`t0`: the release of tick 0, CLOCK_MONOTONIC ns). `prev_voltage_received`: when the plant
/// received voltage `k - 1` (updated to voltage `k`).
fn records_of(
    r: &puma_record::record::TickRecord,
    t0: u64,
    period_ns: u64,
    lead_ns: u64,
    prev_voltage_received: &mut u64,
    j: &mut Jitter,
) -> [Option<LogRecord>; 4] {
    let mut tick = r.tick;
    let mut state = r.state;
    let k = tick.seq;
    let release = t0 + k * period_ns;
    let asked = release.saturating_sub(lead_ns);
    let woke = asked + 6_000 + j.ns(14_000);
    let released = woke.max(release) + j.ns(400);
    tick.t_release_ns = release;
    tick.t_sent_ns = released + 1_000 + j.ns(1_000);
    state.t_tick_received_ns = tick.t_sent_ns + 3_000 + j.ns(4_000);
    state.compute_ns = 5_000 + j.ns(3_000);
    state.t_sent_ns = state.t_tick_received_ns + state.compute_ns + 500;
    if state.applied_voltage_seq != NO_SEQ {
        state.t_voltage_received_ns = *prev_voltage_received;
    }
    let voltage = r.voltage.map(|mut v| {
        v.t_state_received_ns = state.t_sent_ns + 3_000 + j.ns(4_000);
        v.compute_ns = 7_000 + j.ns(4_000);
        v.t_sent_ns = v.t_state_received_ns + v.compute_ns + 500;
        *prev_voltage_received = v.t_sent_ns + 3_000 + j.ns(4_000);
        v
    });
    // The verdict a run's accountant would give it, by the one rule.
    let timing = tick_timing(&TickFacts {
        seq: k,
        counted: true,
        release_ns: release,
        period_ns,
        wake: Some(Woke {
            overshoot_ns: woke - asked,
            released_ns: released,
        }),
        state: Some(&state),
        voltage: voltage.as_ref(),
        state_end: End::At(state.t_sent_ns),
        voltage_end: match voltage {
            Some(_) => End::At(*prev_voltage_received),
            None => End::Lost(release + period_ns),
        },
        applied: Some(voltage.is_some()),
        skipped_before: 0,
        unanswered_before: 0,
    });
    [
        voltage.map(LogRecord::Voltage),
        Some(LogRecord::Record(puma_record::record::TickRecord {
            tick,
            state,
            voltage,
            withheld: r.withheld,
        })),
        Some(LogRecord::Timing(timing)),
        None,
    ]
}

fn log_info(scenario: &Scenario, lockstep: bool) -> LogInfo {
    let mut m = BTreeMap::new();
    m.insert("scenario".to_string(), scenario.name.clone());
    m.insert("scenario_toml".to_string(), scenario.source.clone());
    m.insert("effective_config".to_string(), scenario.effective_toml());
    m.insert("controller".to_string(), "ansmc".to_string());
    m.insert(
        "mode".to_string(),
        if lockstep { "lockstep" } else { "realtime" }.to_string(),
    );
    m.insert("dt_s".to_string(), format!("{}", scenario.dt_s));
    m.insert("git".to_string(), puma_messages::GIT_REVISION.to_string());
    m.insert("origin".to_string(), "puma-bench record".to_string());
    LogInfo {
        metadata: m,
        dt_s: scenario.dt_s,
        controller: ControllerChoice::Ansmc.kind(),
        wall_offset_ns: mcap_log::wall_offset_ns(),
    }
}

/// Push `record`'s ticks through a real [`Logger`] into `path` (left in place) and time it.
pub fn measure(
    scenario: &Scenario,
    record: &RunRecord,
    path: &Path,
    lockstep: bool,
    progress: &dyn Fn(f64),
) -> anyhow::Result<RecordReport> {
    let n = record.ticks.len() as u64;
    measure_each(scenario, n, path, lockstep, progress, &mut |send| {
        record.ticks.iter().for_each(send);
        Ok(())
    })
}

/// What hands the ticks to be recorded, in order, to its argument.
pub type TicksOf<'a> = dyn FnMut(&mut dyn FnMut(&TickRecord)) -> anyhow::Result<()> + 'a;

/// Push the ticks `each` hands to its argument (`n` of them, in order) through a real
/// [`Logger`] into `path` (left in place) and time it, from the first tick handed on.
pub fn measure_each(
    scenario: &Scenario,
    n: u64,
    path: &Path,
    lockstep: bool,
    progress: &dyn Fn(f64),
    each: &mut TicksOf<'_>,
) -> anyhow::Result<RecordReport> {
    let period_ns = puma_runtime::clock::dt_ns(scenario.dt_s);
    let lead_ns = scenario.realtime.wake_lead_us * 1000;
    let logger = Logger::spawn(path, log_info(scenario, lockstep), lockstep)?;
    let log = logger.sender();
    let t0 = monotonic_ns();
    let mut jitter = Jitter(0x9e37_79b9_7f4a_7c15);
    let mut prev_voltage_received = 0u64;
    let (mut records, mut i) = (0u64, 0u64);
    let mut start = None;
    each(&mut |r| {
        start.get_or_insert_with(Instant::now);
        for rec in records_of(
            r,
            t0,
            period_ns,
            lead_ns,
            &mut prev_voltage_received,
            &mut jitter,
        )
        .into_iter()
        .flatten()
        {
            // Lossless either way: lock-step's `send` waits for queue space; in real-time mode
            // `send` would drop, so the bench waits explicitly.
            if lockstep {
                log.send(rec);
            } else {
                log.send_blocking(rec);
            }
            records += 1;
        }
        if i % 1024 == 0 {
            progress(i as f64 / n.max(1) as f64);
        }
        i += 1;
    })?;
    let writer_sched = logger.thread_sched();
    let sender_dropped = log.dropped();
    drop(log);
    let stats = logger.finish()?;
    let wall = start.map_or(0.0, |s: Instant| s.elapsed().as_secs_f64());
    progress(1.0);
    let mcap_bytes = std::fs::metadata(path)?.len();
    if sender_dropped > 0 || stats.log_dropped > 0 {
        anyhow::bail!(
            "the writer lost records ({} at the queue, {} in all): the measurement is void",
            sender_dropped,
            stats.log_dropped
        );
    }
    let ticks = i;
    let ticks_per_s = ticks as f64 / wall;
    Ok(RecordReport {
        scenario: scenario.name.clone(),
        seconds: ticks as f64 * scenario.dt_s,
        ticks,
        records,
        records_per_s: records as f64 / wall,
        ticks_per_s,
        x_real_time_1khz: ticks_per_s / 1000.0,
        wall_s: wall,
        mcap_bytes,
        mcap_messages: stats.messages,
        log_dropped: stats.log_dropped,
        writer_mode: if lockstep { "lockstep" } else { "realtime" }.to_string(),
        queue_capacity: QUEUE_CAPACITY,
        writer_sched,
        mb_per_s: mcap_bytes as f64 / 1e6 / wall,
        peak_rss_mb: None,
        lengths: Vec::new(),
    })
}

/// Removes its directory when dropped (the file is deleted on every path).
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Run the scenario in-process and time the writer on its records as they come, in a
/// temporary directory, deleted afterwards.
pub fn run(opts: &RecordOptions, progress: &dyn Fn(f64)) -> anyhow::Result<RecordReport> {
    run_in(opts, None, progress)
}

/// [`run`] with the temporary directory in `dir` (`None`: the system's temporary folder).
pub fn run_in(
    opts: &RecordOptions,
    dir: Option<&Path>,
    progress: &dyn Fn(f64),
) -> anyhow::Result<RecordReport> {
    let scenario =
        scenarios::resolve(Some(&opts.scenario))?.with_duration(opts.seconds, "--seconds")?;
    let schedule = Schedule::build(&scenario, &[]);
    let base = dir.map_or_else(std::env::temp_dir, Path::to_path_buf);
    let dir = TempDir(base.join(format!(
        "puma-bench-record-{}-{}",
        std::process::id(),
        monotonic_ns()
    )));
    std::fs::create_dir_all(&dir.0)?;
    let path = dir.0.join("run.mcap");
    measure_each(
        &scenario,
        scenario.ticks(),
        &path,
        opts.lockstep,
        progress,
        &mut |send| {
            let mut sink = |r: &TickRecord| {
                send(r);
                Ok::<_, std::convert::Infallible>(true)
            };
            inprocess::run_each(&scenario, ControllerChoice::Ansmc, &schedule, &mut sink).map_err(
                |e| match e {
                    inprocess::EachError::Run(e) => anyhow::Error::new(e),
                    inprocess::EachError::Sink(never) => match never {},
                },
            )?;
            Ok(())
        },
    )
}

/// Measure each length of `durations` (simulated seconds) in a child process of its own, so
/// that its peak RSS is its own: `exe` is this benchmark's binary, run as `record --seconds
/// <length> --json` with `opts`' scenario and writer, `--rt rt`, and `--dir` if given. The
/// report is the first length's, with every length in [`RecordReport::lengths`]; `progress`
/// gets the lengths done, 0..1.
pub fn run_lengths(
    exe: &Path,
    opts: &RecordOptions,
    durations: &[f64],
    (rt, dir): (&str, Option<&Path>),
    progress: &dyn Fn(f64),
) -> anyhow::Result<RecordReport> {
    let mut reports: Vec<RecordReport> = Vec::new();
    for (i, d) in durations.iter().enumerate() {
        let mut args = vec![
            "record".to_string(),
            "--seconds".into(),
            d.to_string(),
            "--scenario".into(),
            opts.scenario.clone(),
            "--json".into(),
            "--rt".into(),
            rt.into(),
        ];
        if opts.lockstep {
            args.push("--lockstep".into());
        }
        if let Some(dir) = dir {
            args.extend(["--dir".into(), dir.display().to_string()]);
        }
        let out = std::process::Command::new(exe).args(&args).output()?;
        if !out.status.success() {
            anyhow::bail!(
                "{} {}: {}\n{}",
                exe.display(),
                args.join(" "),
                out.status,
                String::from_utf8_lossy(&out.stderr)
            );
        }
        reports.push(serde_json::from_slice(&out.stdout)?);
        progress((i + 1) as f64 / durations.len() as f64);
    }
    let lengths = reports.iter().map(RecordReport::length).collect();
    let mut first = reports
        .into_iter()
        .next()
        .ok_or_else(|| anyhow::anyhow!("no length to measure (--durations)"))?;
    first.lengths = lengths;
    Ok(first)
}

/// The `record` table.
pub fn table(r: &RecordReport) -> String {
    let sched = r
        .writer_sched
        .as_ref()
        .map(|s| format!("{} prio {}", s.policy, s.priority))
        .unwrap_or_else(|| "unknown".into());
    format!(
        "MCAP writer throughput: {ticks} ticks ({seconds} s simulated) of {scen}, {rec} records \
         (Tick, Woke, State, Voltage per tick)\n{mode} writer, lossless (the sender waits for \
         queue space, {cap} records), writer thread {sched}\n\
         {:<26}{:>16.0}\n\
         {:<26}{:>16.0}\n\
         {:<26}{:>15.1}x\n\
         {:<26}{:>16.4}\n\
         {:<26}{:>16}\n\
         {:<26}{:>16}\n\
         {:<26}{:>16}\n",
        "records/s",
        r.records_per_s,
        "ticks/s",
        r.ticks_per_s,
        "real time at 1 kHz",
        r.x_real_time_1khz,
        "wall (s)",
        r.wall_s,
        "mcap bytes",
        r.mcap_bytes,
        "mcap messages",
        r.mcap_messages,
        "log dropped",
        r.log_dropped,
        ticks = r.ticks,
        seconds = r.seconds,
        scen = r.scenario,
        rec = r.records,
        mode = r.writer_mode,
        cap = r.queue_capacity,
    ) + &lengths_table(r)
}

/// The `record` table's last rows: MB/s and peak RSS, and the table of the lengths if there
/// are several.
fn lengths_table(r: &RecordReport) -> String {
    use std::fmt::Write as _;
    let rss = |m: Option<f64>| m.map_or("-".to_string(), |m| format!("{m:.0} MB"));
    let mut s = format!(
        "{:<26}{:>16.1}\n{:<26}{:>16}\n",
        "MB/s",
        r.mb_per_s,
        "peak RSS",
        rss(r.peak_rss_mb)
    );
    if r.lengths.len() > 1 {
        let _ = writeln!(
            s,
            "\n{:<10}{:>10}{:>10}{:>10}{:>12}{:>10}{:>11}",
            "length", "ticks", "MB", "wall s", "ticks/s", "MB/s", "peak RSS"
        );
        for l in &r.lengths {
            let _ = writeln!(
                s,
                "{:<10}{:>10}{:>10.0}{:>10.2}{:>12.0}{:>10.1}{:>11}",
                format!("{} s", l.seconds),
                l.ticks,
                l.mcap_bytes as f64 / 1e6,
                l.wall_s,
                l.ticks_per_s,
                l.mb_per_s,
                rss(l.peak_rss_mb)
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(lockstep: bool) -> (RecordReport, puma_recording::mcap_read::FileInfo, Vec<u8>) {
        let scenario = scenarios::resolve(Some("joint-uncertain"))
            .unwrap()
            .with_duration(0.3, "test")
            .unwrap();
        let record = inprocess::run(&scenario, ControllerChoice::Ansmc).unwrap();
        let dir = TempDir(std::env::temp_dir().join(format!(
            "puma-bench-record-test-{}-{}",
            std::process::id(),
            monotonic_ns()
        )));
        std::fs::create_dir_all(&dir.0).unwrap();
        let path = dir.0.join("run.mcap");
        let r = measure(&scenario, &record, &path, lockstep, &|_| {}).unwrap();
        let info = puma_recording::mcap_read::info(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        (r, info, bytes)
    }

    #[test]
    fn every_tick_reaches_the_file() {
        let (r, info, bytes) = small(false);
        assert_eq!(r.ticks, 300);
        assert_eq!(r.records, 3 * r.ticks);
        assert_eq!(r.log_dropped, 0);
        assert!(!info.truncated);
        assert_eq!(info.messages, r.mcap_messages);
        assert_eq!(r.mcap_bytes, bytes.len() as u64);
        let count = |t: &str| {
            info.topics
                .iter()
                .find(|x| x.topic == t)
                .map_or(0, |x| x.count)
        };
        // Every tick but the last is complete (the last one completes at the end too).
        for t in mcap_log::PER_TICK_TOPICS {
            assert_eq!(count(t), r.ticks, "{t}");
        }
        assert_eq!(count(mcap_log::TIMING_TOPIC), r.ticks);
        // The real-time writer writes the clock fields of the timing rows.
        let (msgs, err) = puma_recording::mcap_read::stream_messages(&bytes);
        assert!(err.is_none());
        let rows: Vec<puma_record::timing::TimingRow> = msgs
            .iter()
            .filter(|m| m.topic == mcap_log::TIMING_TOPIC)
            .map(|m| serde_json::from_slice(&m.data).unwrap())
            .collect();
        assert!(rows
            .iter()
            .all(|t| t.wake_latency_us.is_some() && t.state_latency_us.is_some() && !t.miss));
        // Loop latency: every released tick has its sample.
        assert_eq!(
            rows.iter().filter(|t| t.loop_latency_us.is_some()).count() as u64,
            r.ticks
        );
        let wake = rows[10].wake_latency_us.unwrap();
        assert!((6.0..20.0).contains(&wake), "{wake}");
    }

    #[test]
    fn a_child_report_reads_back_and_every_length_is_tabled() {
        let (mut r, _, _) = small(true);
        assert!(r.mb_per_s > 0.0);
        r.peak_rss_mb = peak_rss_mb();
        assert!(r.peak_rss_mb.is_some_and(|m| m > 1.0), "{r:?}");
        // What `run_lengths` reads of a child: the JSON envelope, the report's keys flattened.
        let mut json = serde_json::to_value(&r).unwrap();
        json["command"] = "record".into();
        json["git"] = "abc".into();
        let back: RecordReport = serde_json::from_value(json).unwrap();
        assert_eq!(back.ticks, r.ticks);
        assert_eq!(back.peak_rss_mb, r.peak_rss_mb);
        let mut longer = back.length();
        longer.seconds = 600.0;
        r.lengths = vec![r.length(), longer];
        let t = table(&r);
        assert!(t.contains("peak RSS") && t.contains("MB/s"), "{t}");
        assert!(t.contains("0.3 s") && t.contains("600 s"), "{t}");
    }

    #[test]
    fn lockstep_writer_is_lossless_too() {
        let (r, info, _) = small(true);
        assert_eq!(r.records, 3 * r.ticks);
        assert_eq!(r.log_dropped, 0);
        assert_eq!(info.messages, r.mcap_messages);
        assert_eq!(r.writer_mode, "lockstep");
    }

    #[test]
    fn run_deletes_its_file() {
        let r = run(
            &RecordOptions {
                scenario: "joint-uncertain".into(),
                seconds: 0.1,
                lockstep: false,
            },
            &|_| {},
        )
        .unwrap();
        assert_eq!(r.ticks, 100);
        assert!(r.mcap_bytes > 0);
        let leftovers = std::fs::read_dir(std::env::temp_dir())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| {
                e.file_name()
                    .to_string_lossy()
                    .starts_with(&format!("puma-bench-record-{}-", std::process::id()))
            })
            .count();
        assert_eq!(leftovers, 0);
    }
}
