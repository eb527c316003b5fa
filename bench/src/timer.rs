//! The bare timer: a 1 ms absolute-deadline loop (`clock_nanosleep(TIMER_ABSTIME)`), the
//! cyclictest equivalent, with the same RT knobs as the supervisor. Its wake latency is the
//! floor the stack's own wake latency is compared with.

use puma_runtime::clock::{monotonic_ns, sleep_until_ns};
use puma_runtime::rt::{self, RtGranted, RtRequest};
use puma_stack::accounting::{LatencyHistogram, Percentiles};
use serde::Serialize;

/// What to run.
#[derive(Debug, Clone, Copy)]
pub struct TimerOptions {
    /// Length, s.
    pub seconds: f64,
    /// Period, ns.
    pub period_ns: u64,
    /// RT knobs of the timer thread.
    pub rt: RtRequest,
}

/// `timer` in the JSON.
#[derive(Debug, Clone, Serialize)]
pub struct TimerReport {
    /// Overshoot of the timer sleep: actual minus requested wake-up, µs.
    pub wake_latency_us: Percentiles,
    /// Wake-ups more than 100 µs late.
    pub over_100us: u64,
    /// Wake-ups more than 1 ms late.
    pub over_1ms: u64,
    /// Wake-ups later than one period (at 1 kHz the same as `over_1ms`).
    pub over_period: u64,
    /// Wake-ups.
    pub wakes: u64,
    /// RT knobs granted to the timer thread.
    pub rt: RtGranted,
}

/// Run the bare timer loop on its own thread (so its RT policy stays there).
pub fn run(opts: &TimerOptions, progress: &(dyn Fn(f64) + Sync)) -> TimerReport {
    std::thread::scope(|s| {
        s.spawn(|| {
            let (mut granted, _pm_qos, warnings) = rt::apply(&opts.rt, "puma-bench timer");
            if opts.rt.mlockall {
                let (ok, w) = rt::lock_memory("puma-bench timer");
                granted.mlockall = Some(ok);
                w.iter().for_each(|w| eprintln!("warning: {w}"));
            }
            warnings.iter().for_each(|w| eprintln!("warning: {w}"));
            let mut hist = LatencyHistogram::new();
            let n = (opts.seconds * 1e9 / opts.period_ns as f64)
                .round()
                .max(1.0) as u64;
            let (mut over_100us, mut over_1ms, mut over_period) = (0, 0, 0);
            let t0 = monotonic_ns() + opts.period_ns;
            for k in 0..n {
                let release = t0 + k * opts.period_ns;
                sleep_until_ns(release);
                let late = monotonic_ns().saturating_sub(release);
                hist.record_ns(late);
                over_100us += u64::from(late > 100_000);
                over_1ms += u64::from(late > 1_000_000);
                over_period += u64::from(late > opts.period_ns);
                if k % 500 == 0 {
                    progress(k as f64 / n as f64);
                }
            }
            progress(1.0);
            TimerReport {
                wake_latency_us: hist.percentiles(),
                over_100us,
                over_1ms,
                over_period,
                wakes: n,
                rt: granted,
            }
        })
        .join()
        .expect("timer thread")
    })
}
