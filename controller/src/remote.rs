//! The controller on another host (`puma-controller --remote ENDPOINT`): it connects to the
//! supervisor's bridge listening on ENDPOINT (waiting up to `--connect-timeout-ms`), joins the
//! run, builds its [`ControllerNode`] from the scenario the hello carries, and answers each
//! state with a voltage straight from the link's receive path. No iceoryx2, no shared memory
//! on this host. It exits with the run (a stop frame, or a shutdown tick: status 0), or when
//! nothing came over the link for the run's watchdog time (status 1, naming the link).

use crate::node::{ControllerNode, Decision};
use crate::process::{parse_choice, UnknownController};
use puma_link::wire::{self, Frame, Kind, Plain, FRAME_MAX};
use puma_link::{Hello, HelloError, Join, Link, LinkError, Side};
use puma_messages::{State, Tick, TickMode};
use puma_runtime::child::ChildArgs;
use puma_runtime::clock::monotonic_ns;
use puma_scenario::{ControllerChoice, Scenario, ScenarioError};
use std::time::{Duration, Instant};

/// Why the remote controller stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    /// `--controller` named no law.
    #[error(transparent)]
    Controller(#[from] UnknownController),
    /// The link could not open or failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// No hello within the connect timeout.
    #[error("link {endpoint}: connected, but no hello from the supervisor within {ms} ms (is `puma-supervisor run --controller-remote {endpoint}` running?)")]
    NoHello {
        /// The endpoint.
        endpoint: String,
        /// The connect timeout, ms.
        ms: u64,
    },
    /// The supervisor refused this controller.
    #[error("link {endpoint}: refused by the supervisor: {reason}")]
    Refused {
        /// The endpoint.
        endpoint: String,
        /// Its reason.
        reason: String,
    },
    /// The hello could not be read.
    #[error("link {endpoint}: {source}")]
    Hello {
        /// The endpoint.
        endpoint: String,
        /// Why.
        #[source]
        source: HelloError,
    },
    /// The supervisor is of another build.
    #[error("link {endpoint}: the supervisor is of another build (build id {theirs:016x}; this controller's is {ours:016x}): run the same build on both hosts")]
    OtherBuild {
        /// The endpoint.
        endpoint: String,
        /// This build.
        ours: u64,
        /// The supervisor's.
        theirs: u64,
    },
    /// The scenario of the hello is not valid here.
    #[error("the scenario of run {run_id}: {source}")]
    Scenario {
        /// The run.
        run_id: String,
        /// Why.
        #[source]
        source: ScenarioError,
    },
    /// Nothing came for the watchdog time.
    #[error("link {endpoint} lost: nothing from the supervisor for {ms} ms")]
    Lost {
        /// The endpoint.
        endpoint: String,
        /// The watchdog, ms.
        ms: u64,
    },
}

/// Join the run at the other end of `link`: the hello for this session.
fn join(link: &Link, controller: &str, timeout: Duration) -> Result<Hello, RemoteError> {
    let endpoint = link.endpoint().to_string();
    let join = Join {
        session: link.id,
        build_id: puma_messages::build_id(),
        controller: controller.to_string(),
    };
    let frame = wire::with_payload(Kind::Join, link.id, &join.encode());
    let start = Instant::now();
    let mut rx = Vec::with_capacity(4096);
    while start.elapsed() < timeout {
        link.send(&frame)?;
        let until = Instant::now() + Duration::from_millis(100);
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            if !link.recv(Some(left), &mut rx)? {
                break;
            }
            let Ok(f) = Frame::parse(&rx) else { continue };
            let for_us = f.payload.len() >= 8 && f.payload[..8] == link.id.to_le_bytes();
            match f.kind {
                Kind::Refused if for_us => {
                    return Err(RemoteError::Refused {
                        endpoint,
                        reason: String::from_utf8_lossy(&f.payload[8..]).into_owned(),
                    })
                }
                Kind::Hello if for_us => {
                    return Hello::decode(f.payload)
                        .map_err(|source| RemoteError::Hello { endpoint, source })
                }
                _ => {}
            }
        }
    }
    Err(RemoteError::NoHello {
        endpoint,
        ms: timeout.as_millis() as u64,
    })
}

/// The node the hello asks for.
fn node_of(hello: &Hello) -> Result<ControllerNode, RemoteError> {
    if hello.build_id != puma_messages::build_id() {
        return Err(RemoteError::OtherBuild {
            endpoint: String::new(),
            ours: puma_messages::build_id(),
            theirs: hello.build_id,
        });
    }
    let path = std::path::Path::new("<the supervisor's hello>");
    let scenario =
        Scenario::from_toml(&hello.scenario, path).map_err(|source| RemoteError::Scenario {
            run_id: hello.run_id.clone(),
            source,
        })?;
    let choice = ControllerChoice::from_name(&hello.controller);
    Ok(ControllerNode::from_scenario(&scenario, choice))
}

/// The real-time knobs of this host: `--fifo-priority`, `--core`, … as given; without
/// `--fifo-priority`, the scenario's controller priority when its realtime section asks for
/// SCHED_FIFO (the core only with `--core`: this host's cores are its own). Every thread of the
/// process takes the priority, Zenoh's included. Returns the knobs granted, as bits.
fn raise(args: &ChildArgs, hello: &Hello) -> u32 {
    let mut req = args.rt();
    let path = std::path::Path::new("<hello>");
    if let (None, Ok(s)) = (
        req.fifo_priority,
        Scenario::from_toml(&hello.scenario, path),
    ) {
        req.fifo_priority = s
            .realtime
            .sched_fifo
            .then_some(s.realtime.priority_controller);
    }
    let (mut granted, _pm_qos, warnings) = puma_runtime::rt::apply(&req, "puma-controller");
    warnings.iter().for_each(|w| eprintln!("warning: {w}"));
    if let Some(p) = req
        .fifo_priority
        .filter(|_| granted.sched_fifo == Some(true))
    {
        let (_, refused) = puma_runtime::rt::raise_all_threads(p);
        if refused > 0 {
            eprintln!("warning: puma-controller: {refused} thread(s) kept their scheduling");
            granted.sched_fifo = Some(false);
        }
    }
    granted.to_bits()
}

/// Run the controller on this host until the run ends. Returns the exit status.
pub fn run(args: &ChildArgs, endpoint: &str) -> Result<i32, RemoteError> {
    let choice = parse_choice(args.controller.as_deref())?;
    let timeout = Duration::from_millis(args.connect_timeout_ms);
    let link = Link::open(Side::Controller, endpoint, timeout)?;
    let asked = choice.map_or("", |c| c.kind().name());
    let hello = join(&link, asked, timeout)?;
    let mut node = node_of(&hello).map_err(|e| match e {
        RemoteError::OtherBuild { ours, theirs, .. } => RemoteError::OtherBuild {
            endpoint: endpoint.to_string(),
            ours,
            theirs,
        },
        e => e,
    })?;
    eprintln!(
        "puma-controller: joined run {} over {endpoint} ({})",
        hello.run_id, hello.controller
    );
    let rt_bits = raise(args, &hello);
    let watchdog = Duration::from_millis(hello.watchdog_ms.max(1000));
    let (mut tick, mut last_fault_seq): (Option<Tick>, u64) = (None, 0);
    let (mut rx, mut buf) = (Vec::with_capacity(4096), [0u8; FRAME_MAX]);
    loop {
        if !link.recv(Some(watchdog), &mut rx)? {
            return Err(RemoteError::Lost {
                endpoint: endpoint.to_string(),
                ms: watchdog.as_millis() as u64,
            });
        }
        let received = monotonic_ns();
        let Ok(f) = Frame::parse(&rx) else { continue };
        match f.kind {
            Kind::Stop => {
                link.close();
                return Ok(0);
            }
            Kind::Tick => {
                if let Ok(t) = f.sample::<Tick>() {
                    if t.mode() == Some(TickMode::Shutdown) {
                        link.close();
                        return Ok(0);
                    }
                    tick = Some(t);
                }
            }
            Kind::Fault => {
                if let Ok(c) = f.sample::<puma_messages::ControllerFault>() {
                    if c.seq > last_fault_seq {
                        last_fault_seq = c.seq;
                        node.add_fault(&c);
                    }
                }
            }
            Kind::State => {
                let (Some(t), Ok(s)) = (tick, f.sample::<State>()) else {
                    continue;
                };
                let decision = node.on_state(&t, &s, received, monotonic_ns);
                if let (Decision::Command(_), Some(ms)) = (&decision, node.stall_ms(t.seq)) {
                    std::thread::sleep(Duration::from_secs_f64(ms * 1e-3));
                }
                if let Some(v) = decision.sample() {
                    let mut v = *v;
                    v.rt_granted = rt_bits;
                    v.faults_applied = node.faults_received();
                    v.t_sent_ns = monotonic_ns();
                    link.send(v.encode(link.id, &mut buf))?;
                }
            }
            _ => {}
        }
    }
}
