//! The runner: [`run`] over every transport x placement, one entry each (its echo, the
//! initiator's knobs, the handshake, warm-up and measured round trips, back to back or at the
//! cadence).

use super::child::{failure, Control, Echo};
use super::echo_args::{poll_defaults, EchoArgs};
use super::error::IpcError;
use super::iox::{drive_iceoryx2, BenchService};
use super::link::Link;
use super::options::{IpcOptions, Placement, Transport, FIFO_PRIORITY};
use super::protocol::{Msg, ECHO_IDLE_TIMEOUT, EXIT_TIMEOUT, HELLO_BIT};
use super::results::{record_report, IpcEntry, RtReport};
use super::sched::{RtScope, ThreadSched};
use super::stream;
use puma_record::stats::LatencyHistogram;
use puma_runtime::clock::monotonic_ns;
use puma_runtime::keep_awake::Spinners;
use puma_runtime::rt::{self, RtGranted, RtRequest};
use puma_runtime::semaphore_service::IpcSemaphore;
use puma_runtime::topology::{config_with_prefix, quiet_iceoryx_logs, Ipc, Topology};
use std::sync::Arc;

/// One entry: `transport` in `placement` at `opts`'s cadence, the echo's core kept out of halt
/// if `keep_awake` (and it is pinned); its result and the knobs granted.
fn run_one(
    transport: Transport,
    placement: Placement,
    keep_awake: bool,
    opts: &IpcOptions,
) -> Result<(IpcEntry, RtReport), IpcError> {
    let id = Topology::fresh_run_id();
    let (init_core, echo_core) = placement.cores();
    let available = core_affinity::get_core_ids().unwrap_or_default();
    let pinned = [init_core, echo_core]
        .iter()
        .all(|c| available.iter().any(|a| a.id == *c));
    let yield_spin = transport.polls() && (placement == Placement::SameCore || !pinned);
    let fifo = (opts.rt && !transport.spins_unbounded(opts.period_us)).then_some(FIFO_PRIORITY);
    let mut echo_args = echo_args(
        transport,
        pinned.then_some(echo_core),
        fifo,
        yield_spin,
        opts,
    );

    let ctl = Arc::new(Control::default());
    let initiator_req = RtRequest {
        fifo_priority: fifo,
        core: pinned.then_some(init_core),
        mlockall: false,
        timer_slack: false,
        pm_qos: opts.rt,
    };
    // Started before the echo, so the echo's core never halts while the entry runs; a spinner
    // that cannot be placed is not started (the entry then says keep-awake off).
    let spinners = (keep_awake && pinned).then(|| Spinners::start(&[echo_core]).0);
    let awake = spinners.as_ref().is_some_and(|s| !s.cpus().is_empty());
    // Each arm keeps our ends and closes the child's once it has them.
    let (initiator, echo_bits, one_way, round_trip) = match transport {
        Transport::Iceoryx2BusyPoll | Transport::Iceoryx2Event | Transport::Iceoryx2TimedPoll => {
            drive_iceoryx2::<Ipc>(&id, yield_spin, &mut echo_args, &ctl, opts, &initiator_req)?
        }
        Transport::Iceoryx2EventSemaphore => drive_iceoryx2::<IpcSemaphore>(
            &id,
            yield_spin,
            &mut echo_args,
            &ctl,
            opts,
            &initiator_req,
        )?,
        Transport::UnixSocket => stream::drive_socket(&mut echo_args, &ctl, opts, &initiator_req)?,
        Transport::Pipe => stream::drive_pipe(&mut echo_args, &ctl, opts, &initiator_req)?,
    };
    if let Some(s) = spinners {
        s.stop();
    }
    Ok((
        IpcEntry {
            transport,
            placement,
            one_way_us: one_way.percentiles(),
            round_trip_us: round_trip.percentiles(),
            period_us: opts.period_us,
            keep_awake: awake,
        },
        RtReport {
            transport,
            placement,
            pinned,
            yielding: yield_spin,
            period_us: opts.period_us,
            keep_awake: awake,
            initiator,
            echo: RtGranted::from_bits(echo_bits),
        },
    ))
}

/// The echo's command line of an entry; the transport's set-up adds its run id or descriptors.
fn echo_args(
    transport: Transport,
    core: Option<usize>,
    fifo: Option<i32>,
    yield_spin: bool,
    opts: &IpcOptions,
) -> EchoArgs {
    let (poll_lead_us, poll_window_us) = poll_defaults();
    EchoArgs {
        transport,
        core,
        fifo,
        pm_qos: opts.rt,
        yield_spin,
        run_id: None,
        fds: None,
        parent_pid: Some(std::process::id()),
        idle_timeout_ms: ECHO_IDLE_TIMEOUT.as_millis() as u64,
        period_us: opts.period_us,
        poll_lead_us,
        poll_window_us,
    }
}

/// What [`drive`] returns: the initiator's knobs, the echo's RT bits, and the one-way and
/// round-trip histograms (ns).
pub(super) type Measured = (RtGranted, u32, LatencyHistogram, LatencyHistogram);

/// The initiator's part of one entry once the echo runs: its RT knobs (the echo and the
/// watchdog exist already, so they do not inherit them), the measurement, the stop, the echo's
/// exit. Returns the initiator's knobs, the echo's RT bits and the histograms.
pub(super) fn drive<L: Link>(
    mut link: L,
    mut echo: Echo,
    ctl: &Control,
    opts: &IpcOptions,
    req: &RtRequest,
) -> Result<Measured, IpcError> {
    let saved = ThreadSched::save();
    let (initiator, pm_qos, _warnings) = rt::apply(req, "ipc initiator");
    let scope = RtScope {
        saved,
        _pm_qos: pm_qos,
    };
    let result = measure(&mut link, opts, ctl, &echo);
    drop(scope);
    let (echo_bits, one_way, round_trip) = match result {
        Ok(v) => v,
        Err(e) => {
            let exit = echo.finish(true);
            drop(link);
            return Err(failure(e, ctl, &exit));
        }
    };
    echo.stop_watching();
    if let Some(reason) = ctl.reason() {
        return Err(IpcError::Echo(reason));
    }
    let stopped = link.stop();
    let exit = echo.finish(false);
    drop(link);
    stopped?;
    match exit.status {
        _ if exit.killed => Err(IpcError::Echo(format!(
            "did not exit within {} s of the stop message; killed it",
            EXIT_TIMEOUT.as_secs()
        ))),
        Some(s) if s.success() => Ok((initiator, echo_bits, one_way, round_trip)),
        Some(s) => Err(IpcError::Echo(format!("exited with {s}"))),
        None => Err(IpcError::Echo("exit status unknown".into())),
    }
}

/// Handshake, warm-up and the measured round trips. Returns the echo's RT bits and the one-way
/// and round-trip histograms (ns).
fn measure<L: Link>(
    link: &mut L,
    opts: &IpcOptions,
    ctl: &Control,
    echo: &Echo,
) -> Result<(u32, LatencyHistogram, LatencyHistogram), IpcError> {
    let hello = link.hello(ctl)?;
    let mut one_way = LatencyHistogram::new();
    let mut round_trip = LatencyHistogram::new();
    let warmup = opts.warmup as u64;
    let total = warmup + opts.iterations as u64;
    for seq in 0..total {
        let t0 = monotonic_ns();
        link.send(&Msg {
            seq,
            t_sent_ns: t0,
            ..Msg::default()
        })?;
        let reply = link.recv(seq, ctl)?;
        let t2 = monotonic_ns();
        if reply.t_sent_ns != t0 {
            return Err(IpcError::Protocol(format!(
                "reply to {seq} carries another send stamp"
            )));
        }
        if seq >= warmup {
            one_way.record_ns(reply.t_echo_ns.saturating_sub(t0));
            round_trip.record_ns(t2.saturating_sub(t0));
        }
        echo.feed(t2);
        if let Some(p) = opts.period_us {
            puma_runtime::clock::sleep_until_ns(t0 + p * 1_000);
        }
    }
    Ok((hello.rt_bits, one_way, round_trip))
}

/// Runs every transport x placement; returns one entry each. `on_progress(done, total)` is
/// called after each entry.
///
/// Each entry spawns a fresh echo process (`std::env::current_exe()` with [`ECHO_ARG`]), so the
/// binary's `main` must call [`maybe_run_echo`] first. The knobs granted are available from
/// [`last_rt_granted`] afterwards (and noted by [`table`]). Sets iceoryx2's log level to `Fatal`
/// unless `IOX2_LOG_LEVEL` says otherwise, like the project's binaries.
///
/// [`ECHO_ARG`]: super::ECHO_ARG
/// [`maybe_run_echo`]: super::maybe_run_echo
/// [`last_rt_granted`]: super::last_rt_granted
/// [`table`]: super::table()
pub fn run(
    opts: &IpcOptions,
    on_progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<IpcEntry>, IpcError> {
    if opts.iterations == 0 {
        return Err(IpcError::Options("iterations must be at least 1".into()));
    }
    if (opts.warmup as u64).saturating_add(opts.iterations as u64) >= HELLO_BIT {
        return Err(IpcError::Options("too many iterations".into()));
    }
    quiet_iceoryx_logs();
    Ipc::scan_dead_nodes(&config_with_prefix(Ipc::PREFIX)?);
    IpcSemaphore::scan_dead_nodes(&config_with_prefix(IpcSemaphore::PREFIX)?);
    if opts.keep_awake.is_empty() {
        return Err(IpcError::Options(
            "keep_awake: name at least one setting".into(),
        ));
    }
    let total = opts.transports.len() * opts.placements.len() * opts.keep_awake.len();
    let mut entries = Vec::with_capacity(total);
    for &t in &opts.transports {
        for &p in &opts.placements {
            for &k in &opts.keep_awake {
                let (entry, report) = run_one(t, p, k, opts)?;
                entries.push(entry);
                record_report(report);
                on_progress(entries.len(), total);
            }
        }
    }
    Ok(entries)
}
