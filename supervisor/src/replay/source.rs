//! A recording read for a re-run ([`setup`], [`Setup::source`]): every check of what a re-run
//! needs, the configuration it ran with, the span of ticks that can be reproduced, and the
//! keys every re-run's file shares ([`RerunOf`]).

use super::ReplayError;
use puma_record::schedule::Schedule;
use puma_recording::mcap_read::LoadedRun;
use puma_scenario::{ControllerChoice, Scenario};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A recording ready to be re-run: the run as recorded, and what re-creates its processes.
pub struct Source {
    /// The file.
    pub path: PathBuf,
    /// The run as recorded (its metadata, log and coverage; its ticks were used as they were
    /// read, and are not kept).
    pub run: LoadedRun,
    /// The recorded effective configuration, with the overrides.
    pub scenario: Scenario,
    /// Its faults (the configuration's and the recorded `--inject` ones).
    pub schedule: Schedule,
    /// The `--inject` texts of the recorded run.
    pub inject: Vec<String>,
    /// The control law to re-run.
    pub controller: ControllerChoice,
    /// The control law that ran.
    pub recorded_controller: ControllerChoice,
    /// The build that recorded it (GNU build id, `unknown` if it had none).
    pub recorded_build: String,
    /// This build.
    pub this_build: String,
    /// The last tick that can be reproduced (inclusive).
    pub last_tick: u64,
    /// Complete ticks in the recording.
    pub ticks_recorded: u64,
    /// What the user should know about the file (gaps, truncation, another build).
    pub notes: Vec<String>,
}

impl Source {
    /// Whether the recording was made by this very build (the same machine code).
    pub fn same_build(&self) -> bool {
        self.recorded_build == self.this_build && self.this_build != "unknown"
    }
}

/// What the `run` metadata of a recording gives a re-run: the configuration it ran with,
/// its faults and laws, the builds (all of [`Source`] but what the ticks tell).
pub struct Setup {
    /// The recorded effective configuration, with the overrides.
    pub scenario: Scenario,
    /// Its faults.
    pub schedule: Schedule,
    /// The `--inject` texts of the recorded run.
    pub inject: Vec<String>,
    /// The control law to re-run.
    pub controller: ControllerChoice,
    /// The control law that ran.
    pub recorded_controller: ControllerChoice,
    /// The build that recorded it, and this one.
    pub recorded_build: String,
    /// This build.
    pub this_build: String,
    /// What the user should know so far (another build).
    pub notes: Vec<String>,
}

/// Check the `run` metadata of `path` for a re-run and read its configuration (plus
/// `overrides`, the `--set` of the user).
pub fn setup(
    path: &Path,
    metadata: &BTreeMap<String, String>,
    controller: Option<ControllerChoice>,
    overrides: &[(String, toml::Value)],
) -> Result<Setup, ReplayError> {
    let file = Recording { path, metadata };
    file.check_format()?;
    let scenario = file.scenario(overrides)?;
    let (inject, schedule) = file.faults(&scenario)?;
    let recorded_controller = file.controller()?;
    let mut notes = Vec::new();
    let (recorded_build, this_build) = file.builds(&mut notes);
    Ok(Setup {
        scenario,
        schedule,
        inject,
        controller: controller.unwrap_or(recorded_controller),
        recorded_controller,
        recorded_build,
        this_build,
        notes,
    })
}

/// What a pass over a recording found of its ticks, for the checks of a re-run.
pub struct Extent<'a> {
    /// The first and the last complete tick.
    pub first_tick: Option<u64>,
    /// The last complete tick.
    pub last_recorded: Option<u64>,
    /// `/voltage` samples.
    pub voltages: u64,
    /// What it covers.
    pub coverage: &'a puma_record::coverage::Coverage,
    /// It is truncated.
    pub truncated: bool,
}

impl Setup {
    /// The [`Source`] of `run` once its extent is known: the span of ticks that can be
    /// reproduced, and what a re-run starts from checked.
    pub fn source(
        self,
        path: &Path,
        run: LoadedRun,
        extent: &Extent<'_>,
        ticks_recorded: u64,
    ) -> Result<Source, ReplayError> {
        let mut notes = self.notes;
        let file = Recording {
            path,
            metadata: &run.metadata,
        };
        let last_tick = file.last_tick(extent, self.scenario.dt_s, &mut notes)?;
        file.check_start(extent)?;
        Ok(Source {
            path: path.to_path_buf(),
            run,
            scenario: self.scenario,
            schedule: self.schedule,
            inject: self.inject,
            controller: self.controller,
            recorded_controller: self.recorded_controller,
            recorded_build: self.recorded_build,
            this_build: self.this_build,
            last_tick,
            ticks_recorded,
            notes,
        })
    }
}

/// A recording being read for a re-run, by [`setup`]: what it lacks refuses it
/// ([`ReplayError::NotReplayable`]).
struct Recording<'a> {
    /// The file.
    path: &'a Path,
    /// Its `run` metadata.
    metadata: &'a BTreeMap<String, String>,
}

impl Recording<'_> {
    /// The file cannot be re-run, because of `detail`.
    fn refuse(&self, detail: String) -> ReplayError {
        ReplayError::NotReplayable {
            path: self.path.to_path_buf(),
            detail,
        }
    }

    /// The `run` metadata's `k`.
    fn get(&self, k: &str) -> Result<&String, ReplayError> {
        self.metadata
            .get(k)
            .ok_or_else(|| self.refuse(format!("the `run` metadata has no `{k}`")))
    }

    /// The git revision of the build that recorded it (`unknown`: not recorded).
    fn git_revision(&self) -> &str {
        self.metadata
            .get("git_revision")
            .map_or("unknown", |s| s.as_str())
    }

    /// It was recorded by a build that records what a re-run needs (`replay_format`).
    fn check_format(&self) -> Result<(), ReplayError> {
        if !self.metadata.contains_key("replay_format") {
            return Err(self.refuse(
                "recorded by a build that did not record what a re-run needs (no `replay_format` in its `run` metadata: no /voltage topic, no plant decisions); record the run again with this build".into(),
            ));
        }
        Ok(())
    }

    /// The recorded effective configuration, with `overrides`.
    fn scenario(&self, overrides: &[(String, toml::Value)]) -> Result<Scenario, ReplayError> {
        let file = PathBuf::from(self.get("scenario_file")?);
        let recorded = Scenario::from_toml(self.get("effective_config")?, &file).map_err(|e| {
            self.refuse(format!(
                "its recorded configuration does not load with this build ({e}); replay it with the build that recorded it (git revision {})",
                self.git_revision()
            ))
        })?;
        Ok(if overrides.is_empty() {
            recorded
        } else {
            recorded.with_overrides(overrides, "--set")?
        })
    }

    /// The recorded `--inject` texts, and the faults of the run: the configuration's of
    /// `scenario` and those.
    fn faults(&self, scenario: &Scenario) -> Result<(Vec<String>, Schedule), ReplayError> {
        let inject: Vec<String> = serde_json::from_str(self.get("inject")?).map_err(|e| {
            self.refuse(format!("its `inject` metadata is not a list of texts: {e}"))
        })?;
        let mut injected = Vec::new();
        for text in &inject {
            let f = puma_scenario::faults::parse_inject(text, scenario.seed).map_err(|e| {
                self.refuse(format!(
                    "its recorded --inject {text:?} does not parse with this build: {e}"
                ))
            })?;
            injected.push(f);
        }
        let schedule = Schedule::build(scenario, &injected);
        Ok((inject, schedule))
    }

    /// The control law that ran: a built-in one.
    fn controller(&self) -> Result<ControllerChoice, ReplayError> {
        match self.get("controller")?.as_str() {
            "external" => Err(self.refuse(
                "its controller ran outside puma-rt (--controller-cmd): there is no built-in \
                 law to re-simulate it with"
                    .to_string(),
            )),
            other => ControllerChoice::from_name(other).ok_or_else(|| {
                self.refuse(format!(
                    "its controller {other:?} is none this build knows; accepted: {}",
                    ControllerChoice::NAMES
                ))
            }),
        }
    }

    /// The build that recorded it and this one (`unknown`: no build id), with a note in
    /// `notes` unless they are known to be the same.
    fn builds(&self, notes: &mut Vec<String>) -> (String, String) {
        let recorded_build = self
            .metadata
            .get("build_id")
            .cloned()
            .unwrap_or_else(|| "unknown".into());
        let this_build = puma_runtime::system::build_id().unwrap_or_else(|| "unknown".into());
        if recorded_build != this_build || this_build == "unknown" {
            notes.push(format!(
                "recorded by build {recorded_build} (git {}), this is build {this_build} (git {}): re-run with this build; bit-for-bit identity is expected only from the build that recorded it",
                self.git_revision(),
                puma_messages::GIT_REVISION
            ));
        }
        (recorded_build, this_build)
    }

    /// The last tick that can be reproduced (ticks of `dt_s`): the last complete one, or the
    /// one before the first gap; what was lost or truncated goes into `notes`.
    fn last_tick(
        &self,
        run: &Extent<'_>,
        dt_s: f64,
        notes: &mut Vec<String>,
    ) -> Result<u64, ReplayError> {
        let Some(last_recorded) = run.last_recorded else {
            return Err(self.refuse("it holds no complete tick".into()));
        };
        let mut last_tick = last_recorded;
        if let Some(g) = run.coverage.gaps.first() {
            // The plant's decisions and the law's inputs inside a gap are unknown.
            last_tick = last_tick.min(g.first_tick.saturating_sub(1));
            notes.push(format!(
                "the recording lost the records of {} tick(s) from tick {} (t = {:.3} s): ticks 0 to {last_tick} can be reproduced, not what follows",
                g.ticks, g.first_tick, g.t_s
            ));
        }
        if run.truncated {
            notes.push(format!(
                "the file is truncated (a killed run, or the disk filled): ticks 0 to {last_tick} (t = {:.3} s) are complete and reproduced; `puma-supervisor recover` makes it a finished file",
                last_tick as f64 * dt_s
            ));
        }
        Ok(last_tick)
    }

    /// What a re-run starts from is there: a sample the controller published, and tick 0.
    fn check_start(&self, run: &Extent<'_>) -> Result<(), ReplayError> {
        if run.voltages == 0 {
            return Err(
                self.refuse("it holds no /voltage sample: nothing the controller published".into())
            );
        }
        match run.first_tick {
            Some(first) if first != 0 => Err(self.refuse(format!(
                "its first complete tick is {first}, not 0: a re-run starts from the initial state"
            ))),
            _ => Ok(()),
        }
    }
}

/// The keys `replay.json` and `resim.json` share: what was re-run, and how.
#[derive(Debug, Clone, Serialize)]
pub struct RerunOf {
    /// The recording.
    pub mcap: String,
    /// The law that ran.
    pub recorded_controller: String,
    /// The law re-run.
    pub controller: String,
    /// The `--set` overrides, as given.
    pub overrides: Vec<String>,
    /// The reproducible span: ticks 0 to this one.
    pub last_tick: u64,
    /// The recording was made by this build.
    pub same_build: bool,
    /// The build that recorded it (GNU build id).
    pub recorded_build: String,
    /// This build.
    pub this_build: String,
    /// What the user should know about the recording and the re-run.
    pub notes: Vec<String>,
}

impl Source {
    /// The [`RerunOf`] keys of a re-run with `overrides` and `notes`.
    pub(super) fn rerun_of(&self, overrides: &[String], notes: Vec<String>) -> RerunOf {
        RerunOf {
            mcap: self.path.display().to_string(),
            recorded_controller: self.recorded_controller.kind().name().to_string(),
            controller: self.controller.kind().name().to_string(),
            overrides: overrides.to_vec(),
            last_tick: self.last_tick,
            same_build: self.same_build(),
            recorded_build: self.recorded_build.clone(),
            this_build: self.this_build.clone(),
            notes,
        }
    }
}
