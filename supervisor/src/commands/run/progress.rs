//! The progress bar of a long run on a terminal.

use std::time::Duration;

/// A progress bar on stderr for runs longer than two seconds when stdout is a terminal; fed
/// from the tick loop through an atomic (the loop never touches the terminal).
pub(crate) struct Progress {
    pub(crate) tick: std::sync::Arc<std::sync::atomic::AtomicU64>,
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    sched: std::sync::Arc<puma_runtime::placement::SchedCell>,
}

impl Progress {
    pub(crate) fn start(expected_s: f64, ticks: u64) -> Option<Self> {
        use std::io::IsTerminal;
        use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
        if !(std::io::stdout().is_terminal() && expected_s > 2.0 && expected_s.is_finite()) {
            return None;
        }
        let tick = std::sync::Arc::new(AtomicU64::new(0));
        let done = std::sync::Arc::new(AtomicBool::new(false));
        let (t, d) = (tick.clone(), done.clone());
        let sched = std::sync::Arc::new(puma_runtime::placement::SchedCell::default());
        let sc = sched.clone();
        let thread = std::thread::Builder::new()
            .name("progress".into())
            .spawn(move || {
                sc.record();
                let pb = indicatif::ProgressBar::new(ticks);
                pb.set_style(
                    indicatif::ProgressStyle::with_template(
                        "{spinner} [{elapsed_precise}] {bar:40} tick {pos}/{len} ({eta} left)",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                );
                while !d.load(Ordering::Relaxed) {
                    pb.set_position(t.load(Ordering::Relaxed));
                    std::thread::sleep(Duration::from_millis(100));
                }
                pb.finish_and_clear();
            })
            .ok()?;
        Some(Progress {
            tick,
            done,
            thread: Some(thread),
            sched,
        })
    }

    pub(crate) fn sched(&self) -> Option<puma_runtime::rt::ThreadSched> {
        self.sched.get()
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.done.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
