//! The plant side's bridge of a remote controller (`puma-controller --run-id … --scenario …
//! --remote ENDPOINT`, which `puma-supervisor run --controller-remote ENDPOINT` starts in the
//! controller's place): on iceoryx2 it is the controller (it drains tick, state and controller
//! faults, publishes the voltage and wakes the plant, through the same node loop); on the link
//! it listens on ENDPOINT, pins the first controller that joins, forwards each state and waits
//! for its voltage.
//!
//! Every time stamp it puts on a voltage is on this host's clock: `t_state_received_ns` is when
//! the state went down the link, and the loop stamps `t_sent_ns` when the voltage is published,
//! so the controller hop of the run's timing (`timing.hops_us.controller_step`) is the link's
//! round trip (state sent -> voltage back, plus the publish) and the controller host's clock
//! never enters a verdict. The link faults (`link-delay`, `link-drop`) act here.

use crate::linkfault::LinkFaults;
use crate::process::{ControllerInputs, ControllerProcess};
use puma_link::wire::{self, Frame, Kind, Plain, FRAME_MAX};
use puma_link::{Hello, Join, Link, Side};
use puma_messages::{ControllerFault, State, Tick, TickMode, Voltage, TICK_FLAG_LOCKSTEP};
use puma_runtime::child::ChildArgs;
use puma_runtime::node::{self, has_samples, IpcNode, NodeError, OpenError, ReactiveNode, Reply};
use puma_runtime::topology::{drain, Pub, Role, Topology, TopologyError, Wake};
use std::time::Duration;

/// The controller name of a controller of the user's own (`--controller external`): it has
/// no build id of this project (its join carries 0), so none is compared.
const EXTERNAL: &str = "external";

/// Controller faults remembered before a controller joined.
const MAX_FAULTS: usize = 32;

/// The bridge: iceoryx2 on one side, the link on the other.
pub struct Bridge {
    link: Link,
    /// The run's hello (its `session` set when a controller is pinned).
    hello: Hello,
    /// The controller session let into the run.
    pinned: Option<u64>,
    /// The controller faults of the run (forwarded once a controller is pinned).
    faults: Vec<ControllerFault>,
    forwarded_faults: usize,
    last_fault_seq: u64,
    /// Link faults held here (not forwarded): added to the acknowledged count.
    link_faults: LinkFaults,
    tick: Option<Tick>,
    forwarded_tick: Option<(u64, u32)>,
    state: Option<State>,
    period_ns: u64,
    /// Lock-step: how long to wait for a voltage before the link counts as lost, ns.
    lost_after_ns: u64,
    rt_bits: u32,
    buf: [u8; FRAME_MAX],
    rx: Vec<u8>,
}

impl Bridge {
    fn send(&self, frame: &[u8]) {
        // A failed send is a lost frame: the plant's deadline decides what it costs.
        let _ = self.link.send(frame);
    }

    /// A frame from a controller that is not the pinned one: a join is answered (the hello
    /// again, or a refusal); the rest is ignored.
    fn on_join(&mut self, j: Join) {
        let ours = puma_messages::build_id();
        let (run_external, joins_external) =
            (self.hello.controller == EXTERNAL, j.controller == EXTERNAL);
        let why = if run_external != joins_external {
            Some(if run_external {
                format!(
                    "this run expects a controller of your own (puma-supervisor run \
                     --controller external), not puma-controller's {}: start yours with \
                     --remote {}, or the supervisor without --controller external",
                    if j.controller.is_empty() {
                        "built-in law"
                    } else {
                        &j.controller
                    },
                    self.link.endpoint()
                )
            } else {
                format!(
                    "this run's controller is {}, a built-in law: start `puma-controller \
                     --remote {}` there, or the supervisor with --controller external for a \
                     controller of your own",
                    self.hello.controller,
                    self.link.endpoint()
                )
            })
        } else if !run_external && j.build_id != ours {
            let why = format!(
                "the controller at {} is of another build (build id {:016x}; this supervisor's is {ours:016x}): run the same build on both hosts",
                self.link.endpoint(),
                j.build_id
            );
            self.refuse(j.session, &why);
            eprintln!("puma-controller: error: {why}");
            std::process::exit(1);
        } else if !run_external && !j.controller.is_empty() && j.controller != self.hello.controller
        {
            Some(format!(
                "--controller {}: this run's controller is {} (puma-supervisor run --controller)",
                j.controller, self.hello.controller
            ))
        } else {
            match self.pinned {
                None => {
                    self.pinned = Some(j.session);
                    eprintln!(
                        "puma-controller: link {}: controller session {:016x} joined",
                        self.link.endpoint(),
                        j.session
                    );
                    None
                }
                Some(p) if p == j.session => None,
                Some(_) => Some("another controller is in this run already".to_string()),
            }
        };
        match why {
            Some(w) => self.refuse(j.session, &w),
            None => {
                self.hello.session = j.session;
                let f = wire::with_payload(Kind::Hello, self.link.id, &self.hello.encode());
                self.send(&f);
            }
        }
    }

    fn refuse(&self, session: u64, why: &str) {
        let mut p = session.to_le_bytes().to_vec();
        p.extend_from_slice(why.as_bytes());
        self.send(&wire::with_payload(Kind::Refused, self.link.id, &p));
    }

    /// Handle one received frame; returns the voltage it carried, if from the pinned session.
    fn on_frame(&mut self, n: usize) -> Option<Voltage> {
        let bytes = &self.rx[..n];
        let f = Frame::parse(bytes).ok()?;
        match f.kind {
            Kind::Join => {
                let j = Join::decode(f.payload).ok()?;
                self.on_join(j);
                None
            }
            Kind::Voltage if Some(f.session) == self.pinned => f.sample::<Voltage>().ok(),
            _ => None,
        }
    }

    /// Read what the link holds (`until_ns` 0: only what is there), until a voltage of `seq`.
    fn receive(&mut self, seq: Option<u64>, until_ns: u64) -> Option<Voltage> {
        loop {
            let now = puma_runtime::clock::monotonic_ns();
            let wait = (until_ns > now).then(|| Duration::from_nanos(until_ns - now));
            let mut rx = std::mem::take(&mut self.rx);
            let got = self.link.recv(wait, &mut rx).unwrap_or(false);
            let n = rx.len();
            self.rx = rx;
            if !got {
                return None;
            }
            if let Some(v) = self.on_frame(n) {
                if Some(v.seq) == seq {
                    return Some(v);
                }
            }
        }
    }

    /// Forward the faults not yet sent.
    fn forward_faults(&mut self) {
        let id = self.link.id;
        while self.forwarded_faults < self.faults.len() {
            let f = self.faults[self.forwarded_faults];
            // A failed send is a lost frame (see `send`); encoded in place, no copy.
            let _ = self.link.send(f.encode(id, &mut self.buf));
            self.forwarded_faults += 1;
        }
    }

    fn drain_inputs(&mut self, inputs: &ControllerInputs) -> bool {
        let (faults, last, link) = (
            &mut self.faults,
            &mut self.last_fault_seq,
            &mut self.link_faults,
        );
        drain(&inputs.faults, |f| {
            if f.seq > *last {
                *last = f.seq;
                if !link.take(&f) && faults.len() < MAX_FAULTS {
                    faults.push(f);
                }
            }
        });
        let tick = &mut self.tick;
        drain(&inputs.ticks, |t| {
            if tick.is_none_or(|old| t.seq >= old.seq) {
                *tick = Some(t);
            }
        });
        let (state, mut fresh) = (&mut self.state, false);
        drain(&inputs.states, |s| {
            if state.is_none_or(|old| s.seq >= old.seq) {
                *state = Some(s);
                fresh = true;
            }
        });
        fresh
    }
}

impl ReactiveNode for Bridge {
    const ROLE: Role = Role::Controller;
    const PEER: Wake = Wake::Plant;
    type Output = Voltage;
    type Inputs = ControllerInputs;

    fn open_inputs(
        topo: &Topology,
        node: &IpcNode,
        timeout: Duration,
    ) -> Result<ControllerInputs, TopologyError> {
        ControllerProcess::open_inputs(topo, node, timeout)
    }

    fn open_output(
        topo: &Topology,
        node: &IpcNode,
        timeout: Duration,
    ) -> Result<Pub<Voltage>, TopologyError> {
        ControllerProcess::open_output(topo, node, timeout)
    }

    fn on_wake(&mut self, inputs: &ControllerInputs, now_ns: fn() -> u64) -> Reply<Voltage> {
        let fresh = self.drain_inputs(inputs);
        // Joins and voltages that came late (their tick is over: dropped here).
        let _ = self.receive(None, 0);
        let Some(t) = self.tick else {
            return Reply::idle();
        };
        if self.pinned.is_none() {
            return Reply::ticked();
        }
        self.forward_faults();
        let id = self.link.id;
        if self.forwarded_tick != Some((t.seq, t.mode)) {
            let _ = self.link.send(t.encode(id, &mut self.buf));
            self.forwarded_tick = Some((t.seq, t.mode));
        }
        match t.mode() {
            Some(TickMode::Shutdown) => {
                self.send(&wire::empty(Kind::Stop, id));
                // Let the stop frame leave before the process (and its session) ends.
                std::thread::sleep(Duration::from_millis(20));
                return Reply {
                    stop: true,
                    ..Reply::ticked()
                };
            }
            Some(TickMode::Hello) | Some(TickMode::Run) => {}
            _ => return Reply::ticked(),
        }
        let Some(s) = self.state.filter(|s| fresh && s.seq == t.seq) else {
            return Reply::ticked();
        };
        let sent_ns = now_ns();
        let _ = self.link.send(s.encode(id, &mut self.buf));
        let until = if t.t_release_ns == 0 {
            sent_ns + self.lost_after_ns
        } else {
            (t.t_release_ns + self.period_ns).max(sent_ns + 100_000)
        };
        let Some(mut v) = self.receive(Some(t.seq), until) else {
            if t.t_release_ns == 0 {
                eprintln!(
                    "puma-controller: error: link {} lost: no voltage {} within {} ms",
                    self.link.endpoint(),
                    t.seq,
                    self.lost_after_ns / 1_000_000
                );
                std::process::exit(1);
            }
            return Reply::ticked();
        };
        if !self.link_faults.pass(t.seq, now_ns) {
            return Reply::ticked();
        }
        v.t_state_received_ns = sent_ns;
        // The build the supervisor checks is this bridge's: the remote's was checked at its
        // join (and a controller of the user's own has none).
        v.build_id = puma_messages::build_id();
        v.rt_granted = self.rt_bits;
        v.faults_applied += self.link_faults.held();
        Reply {
            publish: Some(v),
            wake_supervisor: t.flags & TICK_FLAG_LOCKSTEP != 0,
            ..Reply::ticked()
        }
    }

    fn input_ready(&self, inputs: &ControllerInputs) -> bool {
        has_samples(&inputs.states) || has_samples(&inputs.ticks)
    }
}

/// Run the bridge until the run's shutdown tick. Returns the process exit status.
pub fn run(args: &ChildArgs, endpoint: &str) -> Result<i32, NodeError> {
    // `external`: a controller of the user's own joins (`puma-supervisor run --controller
    // external --controller-remote ENDPOINT`).
    let external = args.controller.as_deref() == Some(EXTERNAL);
    let choice = if external {
        None
    } else {
        crate::process::parse_choice(args.controller.as_deref()).map_err(OpenError::from)?
    };
    let text = std::fs::read_to_string(&args.scenario)
        .map_err(|e| OpenError::Config(format!("reading {}: {e}", args.scenario.display())))?;
    let timeout = Duration::from_millis(args.connect_timeout_ms);
    let args2 = args.clone();
    node::run(args, move |scenario, granted| {
        // Opened once the process's real-time knobs are applied: Zenoh's threads, born here,
        // inherit its SCHED_FIFO priority and its core.
        let link = Link::open(Side::Plant, endpoint, timeout)
            .map_err(|e| OpenError::Config(e.to_string()))?;
        let controller = match external {
            true => EXTERNAL.to_string(),
            false => choice
                .unwrap_or(scenario.controller.kind)
                .kind()
                .name()
                .to_string(),
        };
        let hello = Hello {
            session: 0,
            build_id: puma_messages::build_id(),
            run_id: args2.run_id.clone(),
            controller,
            handoff: args2.handoff.name().to_string(),
            watchdog_ms: args2.watchdog_ms,
            fingerprint: puma_link::hello::fingerprint(&text),
            scenario: text,
        };
        Ok(Bridge {
            link,
            hello,
            pinned: None,
            faults: Vec::with_capacity(MAX_FAULTS),
            forwarded_faults: 0,
            last_fault_seq: 0,
            link_faults: LinkFaults::default(),
            tick: None,
            forwarded_tick: None,
            state: None,
            period_ns: puma_runtime::clock::dt_ns(scenario.dt_s),
            lost_after_ns: args2.watchdog_ms.max(1000) * 1_000_000,
            rt_bits: granted.to_bits(),
            buf: [0; FRAME_MAX],
            rx: Vec::with_capacity(4096),
        })
    })
}
