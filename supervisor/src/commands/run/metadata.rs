//! The `run` metadata of a recording (what `info`, `review`, `replay` and `resim` read back),
//! and the real-time plan of a process run.

use crate::cli::{CommonArgs, Mode};
use puma_messages::ControllerKind;
use puma_recording::mcap_log::{self, LogInfo};
use puma_runtime::rt::RtPlan;
use puma_scenario::Scenario;

/// The `run` metadata of the recording.
pub(crate) fn log_info(
    scenario: &Scenario,
    controller: ControllerKind,
    external: Option<&str>,
    common: &CommonArgs,
    run_id: &str,
) -> LogInfo {
    let machine = puma_runtime::system::machine();
    let mut m = std::collections::BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put("scenario", scenario.name.clone());
    put("scenario_file", scenario.path.display().to_string());
    put("scenario_toml", scenario.source.clone());
    put("effective_config", scenario.effective_toml());
    put("controller", controller.name().to_string());
    if let Some(c) = external {
        put("controller_command", c.to_string());
    }
    put("mode", common.mode.name().to_string());
    put("dt_s", format!("{}", scenario.dt_s));
    put("seed", scenario.seed.to_string());
    put("ticks_scheduled", scenario.ticks().to_string());
    put("cartesian", scenario.reference().is_cartesian().to_string());
    put("run_id", run_id.to_string());
    put("git_revision", puma_messages::GIT_REVISION.to_string());
    // What `replay` and `resim` need besides the effective configuration.
    put(
        "build_id",
        puma_runtime::system::build_id().unwrap_or_else(|| "unknown".into()),
    );
    put("replay_format", mcap_log::REPLAY_FORMAT.to_string());
    put(
        "inject",
        serde_json::to_string(&common.inject).unwrap_or_else(|_| "[]".into()),
    );
    put(
        "crate_versions",
        format!(
            "{{\"puma-rt\":\"{}\",\"iceoryx2\":\"0.10.0\",\"mcap\":\"0.26.0\",\"nalgebra\":\"0.35\"}}",
            env!("CARGO_PKG_VERSION")
        ),
    );
    put("host", machine.host.clone());
    put("kernel", machine.kernel.clone());
    put("cpu", machine.cpu_model.clone());
    put("cpuidle_driver", machine.cpuidle_driver.clone());
    put("started_utc", crate::output::utc_stamp());
    if common.mode != Mode::Inprocess {
        let plan = rt_plan(scenario, common, external.is_some());
        put("handoff", plan.handoff.name().to_string());
        put(
            "rt_requested",
            format!(
                "{{\"supervisor\":{},\"plant\":{},\"controller\":{}}}",
                serde_json::to_string(&plan.supervisor).unwrap_or_default(),
                serde_json::to_string(&plan.plant).unwrap_or_default(),
                serde_json::to_string(&plan.controller).unwrap_or_default()
            ),
        );
    }
    LogInfo {
        metadata: m,
        dt_s: scenario.dt_s,
        controller,
        wall_offset_ns: mcap_log::wall_offset_ns(),
    }
}

/// The RT knobs of a process run: the scenario's in realtime; in lock-step (no deadline) no
/// SCHED_FIFO and off the control core unless the command line asks ([`RtPlan::without_deadline`]).
/// With an external controller the hand-off is `event`, the one its iceoryx2 bindings speak.
/// A remote controller of the user's own is reached through the bridge, a built-in process:
/// the run's own hand-off.
pub(crate) fn rt_plan(scenario: &Scenario, common: &CommonArgs, external: bool) -> RtPlan {
    let mut o = common.rt.overrides();
    if external && common.controller_remote.is_none() {
        o.handoff = Some(puma_scenario::Handoff::Event);
    }
    if common.mode == Mode::Lockstep {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        RtPlan::without_deadline(scenario, &o, cores)
    } else {
        RtPlan::from_scenario(scenario, &o)
    }
}
