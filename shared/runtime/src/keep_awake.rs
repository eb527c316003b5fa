//! Keeping the control cores out of halt (`realtime.keep_awake`, `--keep-awake`).
//!
//! On a VM whose idle is a plain `hlt` (no cpuidle driver), every hand-off to a process that went
//! idle pays the halted vCPU's wake-up — tens of microseconds, half the loop. A thread of the
//! lowest policy there is (`SCHED_IDLE`) spinning on each control core keeps it out of halt: it
//! runs only when nothing else wants the core, so every SCHED_FIFO process of the run (and any
//! normal thread) preempts it at once. What it costs: the core at 100 % (power, a shared host's
//! CPU quota). [`decide`] says where it runs and why ([`KeepAwakeReport`], `timing.rt.keep_awake`
//! of `summary.json`); [`Spinners`] are the threads.

use crate::rt::RtPlan;
use puma_scenario::KeepAwake;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// What the machine's idle is, as far as keeping a core awake is concerned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IdleFacts {
    /// Online CPUs.
    pub cpus: usize,
    /// The cpuidle driver (`/sys/devices/system/cpu/cpuidle/current_driver`; `None`: none, idle
    /// is the architecture's default, a halt).
    pub cpuidle_driver: Option<String>,
    /// Whether `/dev/cpu_dma_latency` can be held at 0 (the way to keep a cpuidle driver in its
    /// polling state).
    pub dma_latency_writable: bool,
}

impl IdleFacts {
    /// This machine's (reads sysfs and tries `/dev/cpu_dma_latency` for writing).
    pub fn probe() -> Self {
        let driver = std::fs::read_to_string("/sys/devices/system/cpu/cpuidle/current_driver")
            .ok()
            .map(|d| d.trim().to_string())
            .filter(|d| !d.is_empty() && d != "none");
        let writable = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")
            .is_ok();
        IdleFacts {
            cpus: crate::placement::online_cores().len(),
            cpuidle_driver: driver,
            dma_latency_writable: writable,
        }
    }
}

/// Where the run keeps cores awake, and why (`timing.rt.keep_awake` of `summary.json`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct KeepAwakeReport {
    /// Whether a spinner ran.
    pub on: bool,
    /// The cores it ran on.
    pub cpus: Vec<usize>,
    /// Why (on or off).
    pub why: String,
}

impl KeepAwakeReport {
    fn off(why: impl Into<String>) -> Self {
        KeepAwakeReport {
            on: false,
            cpus: Vec::new(),
            why: why.into(),
        }
    }

    /// The `rt:` line's words: `keep_awake on (cpu 1: …)` or `keep_awake off (…)`.
    pub fn line(&self) -> String {
        if self.on {
            let cpus: Vec<String> = self.cpus.iter().map(|c| c.to_string()).collect();
            format!("keep_awake on (cpu {}: {})", cpus.join(","), self.why)
        } else {
            format!("keep_awake off ({})", self.why)
        }
    }
}

/// Where a realtime run of `plan` keeps cores awake on a machine of `facts`: the plan's control
/// cores (those its processes are pinned to) when the setting is `on`; with `auto`, those
/// other than core 0 (the OS's core: a spinner there costs skipped ticks), on a machine of two
/// CPUs or more whose idle is a halt the stack cannot switch off another way: no cpuidle
/// driver, the `haltpoll` driver (it polls only briefly, then halts: measured), or a driver
/// `/dev/cpu_dma_latency` cannot hold because it is not writable.
pub fn decide(plan: &RtPlan, facts: &IdleFacts) -> KeepAwakeReport {
    let mut control: Vec<usize> = [plan.supervisor, plan.plant, plan.controller]
        .iter()
        .filter_map(|r| r.core)
        .collect();
    control.sort_unstable();
    control.dedup();
    match plan.keep_awake {
        KeepAwake::Off => return KeepAwakeReport::off("realtime.keep_awake = \"off\""),
        _ if control.is_empty() => {
            return KeepAwakeReport::off("the processes are not pinned: no control core")
        }
        KeepAwake::On => {
            return KeepAwakeReport {
                on: true,
                cpus: control,
                why: "realtime.keep_awake = \"on\"".into(),
            }
        }
        KeepAwake::Auto => {}
    }
    if facts.cpus < 2 {
        return KeepAwakeReport::off("auto: one CPU, nothing to spare");
    }
    let halt = match (facts.cpuidle_driver.as_deref(), facts.dma_latency_writable) {
        (None, _) => "auto: no cpuidle driver, idle is a halt".to_string(),
        // haltpoll polls for at most guest_halt_poll_ns (200 us by default) and then halts, PM
        // QoS or not: a core idle for most of a 1 ms period halts (measured: README,
        // "Keep-awake").
        (Some("haltpoll"), _) => {
            "auto: cpuidle driver haltpoll polls only briefly, then halts".to_string()
        }
        (Some(_), false) => "auto: /dev/cpu_dma_latency is not writable, idle may halt".into(),
        (Some(d), true) => {
            return KeepAwakeReport::off(format!(
                "auto: cpuidle driver {d}, kept out of deep idle by /dev/cpu_dma_latency"
            ))
        }
    };
    control.retain(|&c| c != 0);
    if control.is_empty() {
        return KeepAwakeReport::off("auto: the control core is core 0, the OS's");
    }
    KeepAwakeReport {
        on: true,
        cpus: control,
        why: halt,
    }
}

/// The spinning threads, one per core; stopped (and joined) by [`Spinners::stop`] or on drop.
#[derive(Debug, Default)]
pub struct Spinners {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    scheds: Vec<(usize, Arc<crate::placement::SchedCell>)>,
}

impl Spinners {
    /// A `SCHED_IDLE` spinner on each of `cpus`; the warnings of those that could not start
    /// (pinned elsewhere or at another policy, a spinner would compete: it is not started).
    pub fn start(cpus: &[usize]) -> (Self, Vec<String>) {
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        let mut warnings = Vec::new();
        let mut scheds = Vec::new();
        for &cpu in cpus {
            let st = stop.clone();
            let cell = Arc::new(crate::placement::SchedCell::default());
            let sc = cell.clone();
            let (tx, rx) = std::sync::mpsc::sync_channel(1);
            let spawned = std::thread::Builder::new()
                .name(format!("keep-awake-{cpu}"))
                .spawn(move || {
                    let placed = enter_idle_on(cpu);
                    sc.record();
                    let _ = tx.send(placed.clone());
                    if placed.is_ok() {
                        spin_until(&st);
                    }
                });
            match spawned {
                Ok(t) => {
                    match rx.recv() {
                        Ok(Ok(())) => scheds.push((cpu, cell)),
                        Ok(Err(e)) => {
                            warnings.push(format!("keep_awake: core {cpu}: {e}; not kept awake"))
                        }
                        Err(_) => warnings.push(format!("keep_awake: core {cpu}: thread ended")),
                    }
                    threads.push(t);
                }
                Err(e) => warnings.push(format!("keep_awake: core {cpu}: no thread ({e})")),
            }
        }
        let spinners = Spinners {
            stop,
            threads,
            scheds,
        };
        (spinners, warnings)
    }

    /// The cores a spinner runs on (those that started).
    pub fn cpus(&self) -> Vec<usize> {
        self.scheds.iter().map(|(c, _)| *c).collect()
    }

    /// How each spinner runs, by name (`keep-awake-<core>`), for `timing.rt.threads`.
    pub fn scheds(&self) -> Vec<(String, crate::rt::ThreadSched)> {
        self.scheds
            .iter()
            .filter_map(|(c, s)| Some((format!("keep-awake-{c}"), s.get()?)))
            .collect()
    }

    /// Stop every spinner and wait for it.
    pub fn stop(mut self) {
        self.halt();
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Spinners {
    fn drop(&mut self) {
        self.halt();
    }
}

/// The calling thread pinned to `cpu` at `SCHED_IDLE`.
fn enter_idle_on(cpu: usize) -> Result<(), String> {
    if !crate::placement::set_cpus(&[cpu]) {
        return Err(format!(
            "pinning refused ({})",
            std::io::Error::last_os_error()
        ));
    }
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: valid sched_param; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } != 0 {
        return Err(format!(
            "SCHED_IDLE refused ({})",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

/// A pause loop, no system calls, until `stop`.
fn spin_until(stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        for _ in 0..256 {
            std::hint::spin_loop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::RtRequest;

    fn plan(cores: [Option<usize>; 3], keep_awake: KeepAwake) -> RtPlan {
        let r = |core| RtRequest {
            core,
            ..Default::default()
        };
        RtPlan {
            supervisor: r(cores[0]),
            plant: r(cores[1]),
            controller: r(cores[2]),
            keep_awake,
            ..Default::default()
        }
    }

    fn facts(driver: Option<&str>, writable: bool, cpus: usize) -> IdleFacts {
        IdleFacts {
            cpus,
            cpuidle_driver: driver.map(String::from),
            dma_latency_writable: writable,
        }
    }

    #[test]
    fn auto_keeps_awake_the_control_cores_but_core_0_where_idle_is_a_halt() {
        let one = plan([Some(1); 3], KeepAwake::Auto);
        let halt = facts(None, true, 2);
        assert_eq!(decide(&one, &halt).cpus, vec![1]);
        assert!(decide(&one, &halt).on);
        let poll = plan([Some(1), Some(0), Some(1)], KeepAwake::Auto);
        assert_eq!(decide(&poll, &halt).cpus, vec![1]);
        // Not on core 0, not with one CPU, not where PM QoS keeps a cpuidle driver out of deep
        // idle (a bare-metal intel_idle, say).
        assert!(!decide(&plan([Some(0); 3], KeepAwake::Auto), &halt).on);
        assert!(!decide(&one, &facts(None, true, 1)).on);
        let intel = decide(&one, &facts(Some("intel_idle"), true, 2));
        assert!(!intel.on && intel.why.contains("intel_idle"), "{intel:?}");
        // A driver the stack cannot hold, or haltpoll (which halts after a short poll): on.
        assert!(decide(&one, &facts(Some("intel_idle"), false, 2)).on);
        let haltpoll = decide(&one, &facts(Some("haltpoll"), true, 2));
        assert!(
            haltpoll.on && haltpoll.why.contains("haltpoll"),
            "{haltpoll:?}"
        );
    }

    #[test]
    fn on_and_off_are_obeyed_and_unpinned_runs_have_no_control_core() {
        let halt = facts(None, true, 2);
        let on = decide(&plan([Some(1), Some(0), Some(1)], KeepAwake::On), &halt);
        assert_eq!((on.on, on.cpus), (true, vec![0, 1]));
        assert!(!decide(&plan([Some(1); 3], KeepAwake::Off), &halt).on);
        assert!(!decide(&plan([None; 3], KeepAwake::On), &halt).on);
        assert!(decide(&plan([Some(1); 3], KeepAwake::Off), &halt)
            .line()
            .starts_with("keep_awake off"));
    }

    #[test]
    fn a_spinner_runs_at_sched_idle_on_its_core_and_stops() {
        let core = *crate::placement::available_cores().last().unwrap();
        let (spinners, warnings) = Spinners::start(&[core]);
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(spinners.cpus(), vec![core]);
        let scheds = spinners.scheds();
        assert_eq!(scheds.len(), 1);
        assert_eq!(scheds[0].0, format!("keep-awake-{core}"));
        assert_eq!(scheds[0].1.policy, "SCHED_IDLE", "{scheds:?}");
        assert_eq!(scheds[0].1.cpus, vec![core]);
        std::thread::sleep(std::time::Duration::from_millis(20));
        spinners.stop();
    }
}
