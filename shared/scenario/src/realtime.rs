//! The real-time section (`[realtime]`) of the process stack: scheduling, cores, memory and
//! power settings, and the hand-off mode ([`Handoff`]) by which plant and controller wait for
//! their input.

use serde::{Deserialize, Serialize};

/// The process stack's real-time settings (`[realtime]`). Every knob is optional at run time:
/// a refused one gives a warning and the run goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSpec {
    /// Held periods in a row (deadline misses and skipped releases, whoever caused them) that
    /// trigger a safe stop.
    #[serde(default = "d_misses")]
    pub max_consecutive_misses: u32,
    /// Run the three processes with SCHED_FIFO.
    #[serde(default = "d_true")]
    pub sched_fifo: bool,
    /// SCHED_FIFO priority of the supervisor (1..99).
    #[serde(default = "d_prio_sup")]
    pub priority_supervisor: i32,
    /// SCHED_FIFO priority of the plant.
    #[serde(default = "d_prio_plant")]
    pub priority_plant: i32,
    /// SCHED_FIFO priority of the controller.
    #[serde(default = "d_prio_controller")]
    pub priority_controller: i32,
    /// Pin each process to its core.
    #[serde(default = "d_true")]
    pub pin: bool,
    /// Core of the supervisor ([`RealtimeSpec::cores`]: `timed-poll` moves the default layout).
    #[serde(default = "d_one")]
    pub core_supervisor: usize,
    /// Core of the plant.
    #[serde(default = "d_one")]
    pub core_plant: usize,
    /// Core of the controller.
    #[serde(default = "d_one")]
    pub core_controller: usize,
    /// How plant and controller learn that their input is there ([`Handoff`]).
    #[serde(default)]
    pub handoff: Handoff,
    /// `timed-poll`: a process starts polling this long before its input is due, µs.
    #[serde(default = "d_poll_lead")]
    pub poll_lead_us: u64,
    /// `timed-poll`: the longest a process polls for one input before it falls back to the
    /// event wait, µs.
    #[serde(default = "d_poll_window")]
    pub poll_window_us: u64,
    /// `timed-poll`: when the controller's state is due after the release, µs; 0 (the
    /// default): learnt (the smallest arrival of the previous 256 ticks).
    #[serde(default)]
    pub poll_offset_us: u64,
    /// mlockall in every process.
    #[serde(default = "d_true")]
    pub mlockall: bool,
    /// Timer slack 1 ns in every process.
    #[serde(default = "d_true")]
    pub timer_slack: bool,
    /// Hold /dev/cpu_dma_latency at 0 while the run lasts.
    #[serde(default = "d_true")]
    pub pm_qos: bool,
    /// The supervisor wakes this long before each release and spins to it (0: sleep straight
    /// to the release). The only busy-wait of the stack, bounded by this lead.
    #[serde(default = "d_lead")]
    pub wake_lead_us: u64,
    /// Keep each control core out of halt while a realtime run is on: a `SCHED_IDLE` thread
    /// per core that spins (`auto`: where idle is a halt nothing else can switch off).
    #[serde(default)]
    pub keep_awake: KeepAwake,
}

/// `realtime.keep_awake` (`--keep-awake`): whether each control core of a realtime run gets a
/// `SCHED_IDLE` thread that spins, so the core never halts between ticks and a wake-up costs
/// no halted vCPU's exit. It runs only when no other thread wants the core (any SCHED_FIFO or
/// normal thread preempts it) and costs that core at 100 % (power, a shared host's CPU quota).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KeepAwake {
    /// On where it helps: the control core is not core 0, the machine has two CPUs or more,
    /// and idle is a halt the stack cannot switch off another way (no cpuidle driver, the
    /// `haltpoll` driver, which halts after a short poll, or `/dev/cpu_dma_latency` not
    /// writable).
    #[default]
    Auto,
    /// On every control core of the run, whatever the machine.
    On,
    /// Never.
    Off,
}

impl KeepAwake {
    /// Every setting.
    pub const ALL: [KeepAwake; 3] = [KeepAwake::Auto, KeepAwake::On, KeepAwake::Off];
    /// The accepted names, for error messages.
    pub const NAMES: &'static str = "auto, on, off";

    /// The name in scenario files, on the command line and in the outputs.
    pub fn name(self) -> &'static str {
        match self {
            KeepAwake::Auto => "auto",
            KeepAwake::On => "on",
            KeepAwake::Off => "off",
        }
    }

    /// The setting of a name, if it is one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

fn d_misses() -> u32 {
    20
}
fn d_true() -> bool {
    true
}
fn d_prio_sup() -> i32 {
    80
}
fn d_prio_plant() -> i32 {
    75
}
fn d_prio_controller() -> i32 {
    78
}
fn d_one() -> usize {
    1
}
fn d_poll_lead() -> u64 {
    50
}
fn d_poll_window() -> u64 {
    150
}
fn d_lead() -> u64 {
    30
}

/// How a reactive process (plant, controller) learns that its input is there. Every mode
/// publishes the same samples and notifies the same events; they differ in how the receiver
/// waits. Only realtime runs use `timed-poll`; lock-step and in-process runs have no clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Handoff {
    /// Block on the process's iceoryx2 wake-up event (iceoryx2's default trigger, a Unix
    /// datagram socket): what lock-step runs and runs with an external controller use.
    Event,
    /// Time-triggered: sleep on the absolute-time timer until shortly before the input is due
    /// by the tick schedule, poll the subscriber for a bounded window, then fall back to the
    /// event wait.
    TimedPoll,
    /// As `event`, with a POSIX semaphore in shared memory as the trigger of every wake-up
    /// event of the run instead of a socket (`topology::IpcSemaphore`, a futex on Linux). The
    /// default of realtime runs: the best mode that keeps all three processes on one core
    /// (`timed-poll` measures better still, but takes both cores of a 2-vCPU machine, leaving
    /// none for a lock-step run beside it; README, "Hand-off modes").
    #[default]
    EventSemaphore,
}

impl Handoff {
    /// Every mode, in the order the benchmark runs them.
    pub const ALL: [Handoff; 3] = [Handoff::Event, Handoff::EventSemaphore, Handoff::TimedPoll];

    /// The name in scenario files, on the command line and in the outputs.
    pub fn name(self) -> &'static str {
        match self {
            Handoff::Event => "event",
            Handoff::TimedPoll => "timed-poll",
            Handoff::EventSemaphore => "event-semaphore",
        }
    }

    /// Whether the run's wake-up events use the semaphore trigger.
    pub fn semaphore(self) -> bool {
        self == Handoff::EventSemaphore
    }

    /// The mode of a name, if it is one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|h| h.name() == name)
    }

    /// The accepted names, for error messages.
    pub const NAMES: &'static str = "event, event-semaphore, timed-poll";

    /// The cores (supervisor, plant, controller) of this mode's default layout. Event wake-ups are cheapest within one core (a halted vCPU takes ~100 µs to wake), so
    /// the event modes keep all three processes on core 1 and leave core 0 to the recorder. A
    /// poller must have its core to itself while it polls, so `timed-poll` gives the plant core
    /// 0 and leaves the supervisor and the controller on core 1 (the controller only polls once
    /// the supervisor has released the tick and gone back to sleep).
    pub fn default_cores(self) -> [usize; 3] {
        match self {
            Handoff::Event | Handoff::EventSemaphore => [1, 1, 1],
            Handoff::TimedPoll => [1, 0, 1],
        }
    }
}

impl std::fmt::Display for Handoff {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl RealtimeSpec {
    /// The cores (supervisor, plant, controller) of a run with hand-off `handoff`: the
    /// scenario's, except that the default layout (all on core 1, which `timed-poll` cannot
    /// use: its plant polls for the controller's voltage) becomes the mode's own.
    pub fn cores(&self, handoff: Handoff) -> [usize; 3] {
        let given = [self.core_supervisor, self.core_plant, self.core_controller];
        if given == Handoff::Event.default_cores() {
            handoff.default_cores()
        } else {
            given
        }
    }
}

impl Default for RealtimeSpec {
    fn default() -> Self {
        RealtimeSpec {
            max_consecutive_misses: d_misses(),
            sched_fifo: true,
            priority_supervisor: d_prio_sup(),
            priority_plant: d_prio_plant(),
            priority_controller: d_prio_controller(),
            pin: true,
            core_supervisor: 1,
            core_plant: 1,
            core_controller: 1,
            handoff: Handoff::EventSemaphore,
            poll_lead_us: d_poll_lead(),
            poll_window_us: d_poll_window(),
            poll_offset_us: 0,
            mlockall: true,
            timer_slack: true,
            pm_qos: true,
            wake_lead_us: d_lead(),
            keep_awake: KeepAwake::Auto,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::test_support::set;
    use crate::{Handoff, Scenario};
    use std::path::Path;

    #[test]
    fn handoff_modes_parse_and_timed_poll_checks_its_layout() {
        let s = Scenario::from_toml(
            "duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n",
            Path::new("h.toml"),
        )
        .unwrap();
        assert_eq!(s.realtime.handoff, Handoff::EventSemaphore);
        assert_eq!(s.realtime.cores(Handoff::Event), [1, 1, 1]);
        assert_eq!(s.realtime.cores(Handoff::EventSemaphore), [1, 1, 1]);
        assert_eq!(s.realtime.cores(Handoff::TimedPoll), [1, 0, 1]);
        for h in Handoff::ALL {
            assert_eq!(Handoff::from_name(h.name()), Some(h));
            let t = set(&s, &[&format!("realtime.handoff=\"{}\"", h.name())]).unwrap();
            assert_eq!(t.realtime.handoff, h);
        }
        let e = set(&s, &["realtime.handoff=\"poll\""]).unwrap_err();
        assert!(e.message.contains("timed-poll"), "{e}");
        assert!(e.message.contains("event-semaphore"), "{e}");
        // The default layout passes; a poll window of a period, a shared plant and controller
        // core, or a poller above the supervisor on its core do not.
        let tp = set(&s, &["realtime.handoff=\"timed-poll\""]).unwrap();
        tp.validate_poll().unwrap();
        for (text, key, needle) in [
            (
                "realtime.poll_window_us=1000",
                "realtime.poll_window_us",
                "less than one period",
            ),
            (
                "realtime.poll_lead_us=0",
                "realtime.poll_lead_us",
                "accepted 1..1000",
            ),
            (
                "realtime.poll_offset_us=1000",
                "realtime.poll_offset_us",
                "accepted 0..1000",
            ),
            (
                "realtime.core_supervisor=0",
                "realtime.core_plant",
                "different cores",
            ),
            (
                "realtime.priority_controller=90",
                "realtime.priority_controller",
                "below",
            ),
        ] {
            let e = set(&tp, &[text]).unwrap_err();
            assert_eq!(e.key, key, "{e}");
            assert!(e.message.contains(needle), "{e}");
            // The same values are fine for the event mode.
            set(&s, &["realtime.handoff=\"event\"", text]).unwrap();
        }
    }
}
