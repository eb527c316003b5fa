//! The text report of `puma-bench ipc` ([`table`]).

use super::echo_args::poll_defaults;
use super::options::{CROSS_INITIATOR_CORE, ECHO_CORE};
use super::protocol::PAYLOAD_BYTES;
use super::results::{last_rt_granted, IpcEntry};
use puma_runtime::rt::RtGranted;
use std::fmt::Write as _;

fn fmt_us(v: f64) -> String {
    if v < 10.0 {
        format!("{v:.2}")
    } else if v < 1000.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

fn knobs(g: &RtGranted) -> String {
    let k = [
        ("fifo", g.sched_fifo),
        ("pin", g.affinity),
        ("pm-qos", g.pm_qos),
        ("mlock", g.mlockall),
        ("slack", g.timer_slack),
    ];
    let parts: Vec<String> = k
        .iter()
        .filter_map(|(name, v)| {
            v.map(|ok| {
                if ok {
                    name.to_string()
                } else {
                    format!("{name}:refused")
                }
            })
        })
        .collect();
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join(",")
    }
}

/// "back-to-back" or "1 per N us".
fn cadence_label(period_us: Option<u64>, keep_awake: bool) -> String {
    let c = match period_us {
        None => "back-to-back".to_string(),
        Some(p) => format!("1 per {p} us"),
    };
    if keep_awake {
        c + ", awake"
    } else {
        c
    }
}

/// A readable table of the entries (µs), with notes on the method and, for entries of the last
/// [`run`], the real-time knobs each process was granted.
///
/// [`run`]: super::run
pub fn table(entries: &[IpcEntry]) -> String {
    let mut s = String::new();
    write_rows(&mut s, entries);
    write_method_notes(&mut s);
    write_knob_notes(&mut s, entries);
    s
}

/// The title and two rows per entry (one way, round trip).
fn write_rows(s: &mut String, entries: &[IpcEntry]) {
    let _ = writeln!(
        s,
        "IPC latency between two processes, {PAYLOAD_BYTES}-byte payload (µs)"
    );
    let _ = writeln!(
        s,
        "{:<24} {:<11} {:<20} {:<10} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8}",
        "transport", "placement", "cadence", "path", "p50", "p90", "p99", "p99.9", "max", "count"
    );
    for e in entries {
        let cadence = cadence_label(e.period_us, e.keep_awake);
        for (path, p) in [("one-way", &e.one_way_us), ("round-trip", &e.round_trip_us)] {
            let _ = writeln!(
                s,
                "{:<24} {:<11} {:<20} {:<10} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8}",
                e.transport,
                e.placement,
                cadence,
                path,
                fmt_us(p.p50),
                fmt_us(p.p90),
                fmt_us(p.p99),
                fmt_us(p.p999),
                fmt_us(p.max),
                p.count
            );
        }
    }
}

/// The notes on the method (cadence, stamps, placements, each transport).
fn write_method_notes(s: &mut String) {
    let _ = writeln!(s, "notes:");
    let _ = writeln!(
        s,
        "- cadence: back-to-back sends the next message as soon as the reply is in (the receiver is still awake); \"1 per N us\" sleeps to the next period first, so the receiver has gone idle, as in the loop; \", awake\": a SCHED_IDLE pause loop kept the echo's core {ECHO_CORE} out of halt meanwhile (realtime.keep_awake), measured next to the same entry without it"
    );
    let _ = writeln!(
        s,
        "- one-way = echo's receive stamp - initiator's send stamp (one CLOCK_MONOTONIC); round-trip = initiator's receipt of the echo - send stamp"
    );
    let _ = writeln!(
        s,
        "- same-core: both processes on core {ECHO_CORE}; cross-core: initiator on core {CROSS_INITIATOR_CORE}, echo on core {ECHO_CORE}"
    );
    let _ = writeln!(
        s,
        "- iceoryx2-busy-poll: the receivers spin on Subscriber::receive (bounded by timeouts) and stay SCHED_OTHER even with rt (a SCHED_FIFO spinner starves its core); same-core busy-poll yields (sched_yield) on every empty poll, so it measures a context switch"
    );
    let _ = writeln!(
        s,
        "- iceoryx2-event: Listener::blocking_wait, then drain the subscriber (event service with iceoryx2's defaults, event_id_max_value 255; trigger: a Unix datagram socket); unix-socket / pipe: blocking read of whole messages"
    );
    let _ = writeln!(
        s,
        "- iceoryx2-event-semaphore: iceoryx2-event with every service of the project's IpcSemaphore service type (trigger: a POSIX semaphore in shared memory, iceoryx2_cal SemaphoreShmCountingBitSet)"
    );
    let (lead, window) = poll_defaults();
    let _ = writeln!(
        s,
        "- iceoryx2-timed-poll: the stack's timed-poll (socket trigger): sleep to due - {lead} us, poll has_samples for at most {window} us, then the event wait; the echo's message is due one period after the last send stamp, the reply at once. Back to back every message is due at once, so it is a busy-poll of at most {window} us, then the event, and stays SCHED_OTHER like busy-poll; at the cadence it runs with the rt knobs (each spin is bounded by the window); same-core it yields on every empty poll"
    );
}

/// The knobs granted to each entry's processes in their latest run (nothing before [`run`]).
///
/// [`run`]: super::run
fn write_knob_notes(s: &mut String, entries: &[IpcEntry]) {
    let reports = last_rt_granted();
    let mut knob_lines = Vec::new();
    for e in entries {
        if let Some(r) = reports
            .iter()
            .find(|r| r.same_entry(e.transport, e.placement, e.period_us, e.keep_awake))
        {
            let mut line = format!(
                "  {:<24} {:<11} {:<20} initiator: {}; echo: {}",
                r.transport,
                r.placement,
                cadence_label(r.period_us, r.keep_awake),
                knobs(&r.initiator),
                knobs(&r.echo)
            );
            if !r.pinned {
                line.push_str(" (UNPINNED: a core of this placement is missing)");
            }
            if r.yielding {
                line.push_str(" (yielding spin)");
            }
            knob_lines.push(line);
        }
    }
    if !knob_lines.is_empty() {
        let _ = writeln!(s, "- knobs granted (the latest run of each entry):");
        for l in knob_lines {
            let _ = writeln!(s, "{l}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ipc::options::{Placement, Transport};
    use crate::ipc::results::{record_report, RtReport};
    use crate::ipc::Percentiles;

    #[test]
    fn table_lists_every_entry_twice() {
        let e = IpcEntry {
            transport: Transport::UnixSocket,
            placement: Placement::CrossCore,
            one_way_us: Percentiles {
                p50: 1.5,
                count: 3,
                ..Percentiles::default()
            },
            round_trip_us: Percentiles::default(),
            period_us: None,
            keep_awake: false,
        };
        let t = table(&[e]);
        assert_eq!(t.matches("unix-socket").count(), 3, "{t}"); // 2 rows + the notes line
        assert!(t.contains("1.50"));
    }
    #[test]
    fn knobs_are_reported_per_cadence() {
        // The only test that records reports (the table test's entry is another transport).
        let report = |period_us, fifo| RtReport {
            transport: Transport::Iceoryx2TimedPoll,
            placement: Placement::SameCore,
            pinned: true,
            yielding: true,
            period_us,
            keep_awake: false,
            initiator: RtGranted {
                sched_fifo: fifo,
                ..RtGranted::default()
            },
            echo: RtGranted::default(),
        };
        record_report(report(None, None));
        record_report(report(Some(1000), Some(true)));
        record_report(report(Some(1000), Some(false)));
        let mine: Vec<_> = last_rt_granted()
            .into_iter()
            .filter(|r| r.transport == Transport::Iceoryx2TimedPoll)
            .collect();
        assert_eq!(mine.len(), 2, "{mine:?}");
        assert_eq!(mine[0].period_us, None);
        assert_eq!(mine[1].initiator.sched_fifo, Some(false));
        let entry = |period_us| IpcEntry {
            transport: Transport::Iceoryx2TimedPoll,
            placement: Placement::SameCore,
            one_way_us: Percentiles::default(),
            round_trip_us: Percentiles::default(),
            period_us,
            keep_awake: false,
        };
        let t = table(&[entry(None), entry(Some(1000))]);
        let lines: Vec<_> = t
            .lines()
            .filter(|l| l.contains("initiator:") && l.contains("iceoryx2-timed-poll"))
            .collect();
        assert_eq!(lines.len(), 2, "{t}");
        assert!(lines[0].contains("back-to-back") && lines[0].contains("initiator: none"));
        assert!(lines[1].contains("1 per 1000 us") && lines[1].contains("fifo:refused"));
        assert!(lines.iter().all(|l| l.contains("(yielding spin)")));
    }
}
