//! An in-process run: the same plant and controller code in one process, its recording
//! written tick by tick as it goes.

use super::summary::{outcome_text, running_file, SUMMARY_EVERY};
use super::{Prepared, Ran, RunFiles};
use anyhow::{Context, Result};
use puma_analysis::tally::RunTally;
use puma_record::outcome::Outcome;
use puma_record::record::RunMeta;
use puma_recording::live::LiveTap;
use puma_recording::mcap_log::RecordWriter;
use puma_scenario::ControllerChoice;
use puma_stack::inprocess;
use puma_stack::processes::StopFlag;

/// Run `prepared` in-process with `controller`, recording into `files` (and `tap`).
pub(crate) fn run(
    prepared: &Prepared,
    controller: ControllerChoice,
    files: &RunFiles,
    tap: Option<LiveTap>,
    stop: &StopFlag,
) -> Result<Ran> {
    let (scenario, schedule) = (&prepared.scenario, &prepared.schedule);
    // No deadline: never in the way of a realtime run on the same machine (the caller placed
    // this thread off the realtime loop's cores).
    let meta = RunMeta::of(scenario, controller.kind(), "inprocess");
    let mut tally = RunTally::new(meta.clone(), scenario.nominal_model(), schedule);
    // The recording is written as the run goes: nothing is dropped, nothing piles up.
    let mut writer = RecordWriter::create(&files.mcap_path, &files.info, &meta, &schedule.log)
        .with_context(|| format!("creating {}", files.mcap_path.display()))?;
    if let Some(t) = tap {
        writer.set_live(t);
    }
    let mut interrupted = None;
    let mut next_summary = std::time::Instant::now() + SUMMARY_EVERY;
    let (scenario_path, mcap_text) = (
        scenario.path.display().to_string(),
        files.mcap_path.display().to_string(),
    );
    inprocess::run_each(scenario, controller, schedule, &mut |r| -> Result<
        bool,
        std::convert::Infallible,
    > {
        tally.push(r);
        // A write that fails stops the recording, not the run.
        writer.push(r);
        if r.tick.seq % 1024 == 0 && std::time::Instant::now() >= next_summary {
            next_summary = std::time::Instant::now() + SUMMARY_EVERY;
            let f = running_file(
                &meta,
                &tally.snapshot(),
                &scenario_path,
                &mcap_text,
                0,
                writer.failure(),
            );
            if let Ok(json) = serde_json::to_vec_pretty(&f) {
                let _ = files.summary_file.write_running(&json);
            }
        }
        if let Some(signal) = stop.signal() {
            interrupted = Some(Outcome::Interrupted {
                tick: r.tick.seq,
                signal,
            });
            return Ok(false);
        }
        Ok(true)
    })
    .map_err(|e| match e {
        inprocess::EachError::Run(e) => anyhow::Error::new(e).context("in-process run"),
        inprocess::EachError::Sink(never) => match never {},
    })?;
    let outcome = interrupted.unwrap_or(Outcome::Completed);
    let mut end = std::collections::BTreeMap::new();
    end.insert("outcome".to_string(), serde_json::to_string(&outcome)?);
    let stats = writer.finish(&format!("run stop: {}", outcome_text(&outcome)), end);
    Ok(Ran {
        tally,
        outcome,
        timing: None,
        processes: None,
        run_id: None,
        events: Vec::new(),
        stats,
        warnings: Vec::new(),
    })
}
