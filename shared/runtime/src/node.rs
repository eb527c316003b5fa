//! The one reactive node loop that plant and controller run (the way a copper-rs task leaves
//! waiting, draining and sending to its runtime): the process blocks on its wake-up event,
//! the node drains its inputs and decides, and the loop stamps, publishes and notifies.
//!
//! What differs between the two processes is only the [`ReactiveNode`]: which role it is, which
//! subscribers it drains, what it publishes and whom it wakes. The physics and the control law
//! stay in `puma-plant`'s `Plant` and `puma-controller`'s `ControllerNode`, free of IPC.
//!
//! Order of start-up, the same for both roles: name the process, check the parent, load the
//! scenario, start the watchdog (before the real-time knobs, so it never runs at SCHED_FIFO nor
//! on the control core), open every port, apply the knobs, lock memory, build the node, loop.

use crate::child::{parent_pid, set_process_name, ChildArgs, Watchdog};
use crate::clock::{monotonic_ns, sleep_until_ns};
use crate::rt::{self, RtGranted};
use crate::topology::{
    quiet_iceoryx_logs, retry, Ipc, Pub, Role, Topology, TopologyError, Trigger, Wake,
    WakeListener, WakeNotifier,
};
use iceoryx2::node::Node;
use iceoryx2::prelude::ZeroCopySend;
use puma_scenario::{Handoff, Scenario, ScenarioError};
use std::time::Duration;

/// The iceoryx2 node of a process.
pub type IpcNode = Node<Ipc>;

/// After this many wake-up waits in a row that failed, the process stops: a broken event
/// service must not leave a SCHED_FIFO process spinning.
pub const MAX_FAILED_WAITS: u32 = 1000;

/// Why a node could not start.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The scenario file could not be used.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A service or port could not be opened.
    #[error(transparent)]
    Topology(#[from] TopologyError),
    /// The node refused its configuration (e.g. an unknown control law).
    #[error("{0}")]
    Config(String),
}

/// Why a running node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The wake-up wait failed [`MAX_FAILED_WAITS`] times in a row.
    #[error(
        "waiting for the wake-up event failed {count} times in a row (last: {last}); stopping"
    )]
    Wait {
        /// Failures in a row.
        count: u32,
        /// The last error, as iceoryx2 reports it.
        last: String,
    },
}

/// Why a node process ended with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// At start-up.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// While running.
    #[error(transparent)]
    Run(#[from] RunError),
}

impl From<ScenarioError> for NodeError {
    fn from(e: ScenarioError) -> Self {
        NodeError::Open(OpenError::Scenario(e))
    }
}

impl From<TopologyError> for NodeError {
    fn from(e: TopologyError) -> Self {
        NodeError::Open(OpenError::Topology(e))
    }
}

/// A sample whose send time the loop stamps just before publishing.
pub trait Stamped {
    /// Set the CLOCK_MONOTONIC send time, ns.
    fn set_sent_ns(&mut self, ns: u64);
    /// Set the time the process has spent polling so far, ns (`timed-poll`).
    fn set_poll_ns(&mut self, _ns: u64) {}
}

impl Stamped for puma_messages::State {
    fn set_sent_ns(&mut self, ns: u64) {
        self.t_sent_ns = ns;
    }
    fn set_poll_ns(&mut self, ns: u64) {
        self.poll_ns = ns;
    }
}

impl Stamped for puma_messages::Voltage {
    fn set_sent_ns(&mut self, ns: u64) {
        self.t_sent_ns = ns;
    }
    fn set_poll_ns(&mut self, ns: u64) {
        self.poll_ns = ns;
    }
}

/// When a node's next input is due by the tick schedule (`timed-poll`), CLOCK_MONOTONIC ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Due {
    /// When the input is expected.
    pub expected_ns: u64,
}

/// The `timed-poll` knobs of a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PollPlan {
    /// Start polling this long before the input is due, ns.
    pub lead_ns: u64,
    /// Poll at most this long for one input, then fall back to the event wait, ns.
    pub window_ns: u64,
}

impl PollPlan {
    /// The plan of hand-off `handoff` with the scenario's knobs (`None`: not polled).
    pub fn of(handoff: Handoff, s: &Scenario) -> Option<Self> {
        (handoff == Handoff::TimedPoll).then(|| PollPlan {
            lead_ns: s.realtime.poll_lead_us * 1_000,
            window_ns: s.realtime.poll_window_us * 1_000,
        })
    }
}

/// What the node wants done after one wake-up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reply<T> {
    /// Publish this sample and wake the node's peer ([`ReactiveNode::PEER`]).
    pub publish: Option<T>,
    /// Wake the supervisor too (lock-step, shutdown).
    pub wake_supervisor: bool,
    /// A tick came in this wake-up (feeds the watchdog).
    pub tick_seen: bool,
    /// End the process with status 0 after this reply.
    pub stop: bool,
}

impl<T> Reply<T> {
    /// Nothing to do (a wake-up without a usable input).
    pub fn idle() -> Self {
        Reply {
            publish: None,
            wake_supervisor: false,
            tick_seen: false,
            stop: false,
        }
    }

    /// Nothing to send, but a tick came.
    pub fn ticked() -> Self {
        Reply {
            tick_seen: true,
            ..Self::idle()
        }
    }
}

/// A reactive node: drains its subscribers when woken and answers with at most one sample.
pub trait ReactiveNode {
    /// The role (names the process, its iceoryx2 node and its wake-up event).
    const ROLE: Role;
    /// Whom the loop wakes after publishing.
    const PEER: Wake;
    /// The sample the node publishes.
    type Output: Copy + core::fmt::Debug + ZeroCopySend + Stamped + 'static;
    /// The subscribers the node drains.
    type Inputs;

    /// Open the node's subscribers (the services exist: the supervisor created them).
    fn open_inputs(
        topo: &Topology,
        node: &Node<Ipc>,
        timeout: Duration,
    ) -> Result<Self::Inputs, TopologyError>;

    /// Open the publisher of [`Self::Output`].
    fn open_output(
        topo: &Topology,
        node: &Node<Ipc>,
        timeout: Duration,
    ) -> Result<Pub<Self::Output>, TopologyError>;

    /// One wake-up: drain `inputs` and decide. `now_ns` reads the clock (the physics never
    /// sees it). Must not allocate, log synchronously or touch a file on the tick path.
    fn on_wake(&mut self, inputs: &Self::Inputs, now_ns: fn() -> u64) -> Reply<Self::Output>;

    /// A publish or wake-up failed (a peer died): the first time, say so; the supervisor runs
    /// the safe stop, so the node goes on.
    fn on_send_failed(&mut self, _sample: &Self::Output) {}

    /// `timed-poll`: when the next input is due, from the tick schedule and what the node has
    /// seen (`None`: not known yet, e.g. before the first tick; the loop waits for the event).
    fn due(&self) -> Option<Due> {
        None
    }

    /// `timed-poll`: the poll for the input [`Self::due`] named ran out; the node may name a
    /// later one (the plant gives up on a voltage and waits for the next tick).
    fn poll_expired(&mut self) {}

    /// `timed-poll`: an input is waiting (a look at the subscribers that receives nothing).
    /// Only a wake-up with an input ready reaches [`Self::on_wake`] in that mode.
    fn input_ready(&self, _inputs: &Self::Inputs) -> bool {
        true
    }
}

/// Whether subscriber `sub` holds a sample (an error, a dead publisher, counts as no).
#[inline]
pub fn has_samples<T: core::fmt::Debug + ZeroCopySend + 'static>(
    sub: &crate::topology::Sub<T>,
) -> bool {
    sub.has_samples().unwrap_or(false)
}

/// The ports of a running node (fields drop in order: the ports before their trigger's node).
struct Ports<N: ReactiveNode> {
    inputs: N::Inputs,
    output: Pub<N::Output>,
    listener: WakeListener,
    wake_peer: WakeNotifier,
    wake_supervisor: WakeNotifier,
    _trigger: Trigger,
}

fn open_ports<N: ReactiveNode>(
    topo: &Topology,
    node: &Node<Ipc>,
    handoff: Handoff,
    timeout: Duration,
) -> Result<Ports<N>, TopologyError> {
    let inputs = N::open_inputs(topo, node, timeout)?;
    let output = N::open_output(topo, node, timeout)?;
    let own = match N::ROLE {
        Role::Plant => Wake::Plant,
        Role::Controller => Wake::Controller,
        _ => Wake::Supervisor,
    };
    let trigger = topo.trigger(N::ROLE, handoff)?;
    let listener = retry(timeout, || topo.wake_listener(node, &trigger, own))?;
    let wake_peer = retry(timeout, || topo.wake_notifier(node, &trigger, N::PEER))?;
    let wake_supervisor = retry(timeout, || {
        topo.wake_notifier(node, &trigger, Wake::Supervisor)
    })?;
    Ok(Ports {
        inputs,
        output,
        listener,
        wake_peer,
        wake_supervisor,
        _trigger: trigger,
    })
}

/// Run the process of node `N` until a reply says stop. `build` makes the node from the
/// scenario and the real-time knobs the process was granted. Returns the exit status.
pub fn run<N: ReactiveNode>(
    args: &ChildArgs,
    build: impl FnOnce(&Scenario, &RtGranted) -> Result<N, OpenError>,
) -> Result<i32, NodeError> {
    let who = N::ROLE.name();
    set_process_name(who);
    quiet_iceoryx_logs();
    if args.parent_pid.is_some_and(|p| p != parent_pid()) {
        // The supervisor died between fork and exec.
        return Ok(3);
    }
    let scenario = Scenario::load(&args.scenario)?;
    // Born before the knobs: the watchdog is an ordinary thread, off the control core.
    let watchdog = Watchdog::spawn(
        who,
        args.parent_pid,
        Duration::from_millis(args.watchdog_ms),
    );
    let topo = Topology::new(&args.run_id).joining();
    let timeout = Duration::from_millis(args.connect_timeout_ms);
    let node = topo.node(N::ROLE)?;
    let ports = open_ports::<N>(&topo, &node, args.handoff, timeout)?;

    let (mut granted, _pm_qos, mut warnings) = rt::apply(&args.rt(), who);
    if args.mlockall {
        let (ok, w) = rt::lock_memory(who);
        granted.mlockall = Some(ok);
        warnings.extend(w);
    }
    warnings.iter().for_each(|w| eprintln!("warning: {w}"));
    let poll = PollPlan::of(args.handoff, &scenario);
    let mut n = build(&scenario, &granted)?;
    drop(scenario);

    let mut failed_waits = 0u32;
    let mut polled_ns = 0u64;
    loop {
        // Woken by a peer or the supervisor, or (timed-poll) finding the input by polling.
        let woke = match poll {
            Some(p) => wait_polled(&ports, &mut n, p, &mut polled_ns),
            None => wait_event(&ports, &n),
        };
        if let Err(e) = woke {
            failed_waits += 1;
            if failed_waits >= MAX_FAILED_WAITS {
                return Err(RunError::Wait {
                    count: failed_waits,
                    last: format!("{e:?}"),
                }
                .into());
            }
            continue;
        }
        failed_waits = 0;
        let reply = n.on_wake(&ports.inputs, monotonic_ns);
        if reply.tick_seen {
            watchdog.feed(monotonic_ns());
        }
        if let Some(mut sample) = reply.publish {
            sample.set_poll_ns(polled_ns);
            sample.set_sent_ns(monotonic_ns());
            let sent = ports.output.send_copy(sample).is_ok() & ports.wake_peer.notify().is_ok();
            if !sent {
                n.on_send_failed(&sample);
            }
        }
        if reply.wake_supervisor {
            let _ = ports.wake_supervisor.notify();
        }
        if reply.stop {
            return Ok(0);
        }
    }
}

/// How often a process waiting on its event looks at its subscribers anyway, so a lost
/// wake-up costs at most this long instead of the run.
pub const LOST_WAKEUP_CHECK: Duration = Duration::from_millis(20);

/// The event wait (`event`): until a notification comes, or an input is there without one. A
/// notification can be lost: with the listener blocked in its socket and notifier and listener
/// on two cores at once, a lock-step plant was seen blocked with its tick waiting and every
/// further notification (the supervisor's re-wakes) not reaching it. Looking every
/// [`LOST_WAKEUP_CHECK`] finds such an input; a wake-up that did come is handled as before.
fn wait_event<N: ReactiveNode>(
    ports: &Ports<N>,
    n: &N,
) -> Result<(), iceoryx2::port::listener::ListenerWaitError> {
    loop {
        if ports.listener.wait(LOST_WAKEUP_CHECK)? > 0 || n.input_ready(&ports.inputs) {
            return Ok(());
        }
    }
}

/// `timed-poll`: wait for the node's next input. Sleep until `lead` before it is due, poll the
/// subscribers for at most `window`, and fall back to the event wait when the window runs out
/// (an input that is late is received when it comes, as in the event modes). Adds the time
/// spent polling to `polled_ns`.
fn wait_polled<N: ReactiveNode>(
    ports: &Ports<N>,
    n: &mut N,
    p: PollPlan,
    polled_ns: &mut u64,
) -> Result<(), iceoryx2::port::listener::ListenerWaitError> {
    let mut last_expected = None;
    while let Some(due) = n.due() {
        if last_expected.is_some_and(|e| due.expected_ns <= e) {
            break;
        }
        last_expected = Some(due.expected_ns);
        let start = due.expected_ns.saturating_sub(p.lead_ns);
        // Asleep until the poll starts, on the absolute-time timer (the listener's timed wait
        // would not do: iceoryx2's socket trigger times out on a socket timeout, which the
        // kernel rounds to its tick). Nothing can come before the input named: the tick of
        // the next release, or the voltage of the tick just answered.
        if monotonic_ns() < start && !n.input_ready(&ports.inputs) {
            // The notifications of inputs already taken by polling are stale: drop them before
            // sleeping, off the path of any input (a full socket would refuse the peers').
            let _ = ports.listener.try_wait();
            sleep_until_ns(start);
        }
        let from = monotonic_ns();
        let until = from + p.window_ns;
        loop {
            if n.input_ready(&ports.inputs) {
                *polled_ns += monotonic_ns() - from;
                return Ok(());
            }
            if monotonic_ns() >= until {
                break;
            }
            core::hint::spin_loop();
        }
        *polled_ns += monotonic_ns() - from;
        n.poll_expired();
    }
    // Nothing due, or the poll ran out: the event wait, as in the event modes (only an input
    // ends it here).
    loop {
        ports.listener.wait(LOST_WAKEUP_CHECK)?;
        if n.input_ready(&ports.inputs) {
            return Ok(());
        }
    }
}
