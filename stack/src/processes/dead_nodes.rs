//! iceoryx2's dead-node scan of a run, on a thread of its own.

use puma_messages::Role;
use puma_runtime::topology::scan_dead_nodes;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

/// Bit of [`DeadNodeWatch::found`]: the run's plant node is dead.
pub(super) const DEAD_PLANT: u32 = 1;
/// Bit of [`DeadNodeWatch::found`]: the run's controller node is dead.
pub(super) const DEAD_CONTROLLER: u32 = 2;

/// iceoryx2's dead-node scan on a thread of its own (an ordinary thread, born before the loop
/// takes its real-time knobs): the loop asks for a scan during a miss streak and reads the
/// result from an atomic, so the scan's allocations and file-system walk stay off the loop.
pub(super) struct DeadNodeWatch {
    request: Arc<std::sync::atomic::AtomicBool>,
    found: Arc<std::sync::atomic::AtomicU32>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    sched: Arc<puma_runtime::placement::SchedCell>,
}

impl DeadNodeWatch {
    pub(super) fn start(run_id: &str) -> std::io::Result<Self> {
        use std::sync::atomic::{AtomicBool, AtomicU32};
        let request = Arc::new(AtomicBool::new(false));
        let found = Arc::new(AtomicU32::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (rq, fd, st, run) = (
            request.clone(),
            found.clone(),
            stop.clone(),
            run_id.to_string(),
        );
        let sched = Arc::new(puma_runtime::placement::SchedCell::default());
        let sc = sched.clone();
        let thread = std::thread::Builder::new()
            .name("dead-node-scan".into())
            .spawn(move || {
                sc.record();
                while !st.load(Ordering::Relaxed) {
                    std::thread::park_timeout(Duration::from_millis(50));
                    if !rq.swap(false, Ordering::AcqRel) {
                        continue;
                    }
                    let mut bits = 0;
                    for d in scan_dead_nodes() {
                        match d.name.as_deref().and_then(Role::parse_node_name) {
                            Some((Role::Plant, r)) if r == run => bits |= DEAD_PLANT,
                            Some((Role::Controller, r)) if r == run => bits |= DEAD_CONTROLLER,
                            _ => {}
                        }
                    }
                    fd.fetch_or(bits, Ordering::AcqRel);
                }
            })?;
        Ok(DeadNodeWatch {
            request,
            found,
            stop,
            thread: Some(thread),
            sched,
        })
    }

    /// Ask for a scan (never blocks, never allocates).
    #[inline]
    pub(super) fn request(&self) {
        self.request.store(true, Ordering::Release);
        if let Some(t) = &self.thread {
            t.thread().unpark();
        }
    }

    /// Dead nodes of this run seen so far ([`DEAD_PLANT`], [`DEAD_CONTROLLER`]).
    #[inline]
    pub(super) fn found(&self) -> u32 {
        self.found.load(Ordering::Acquire)
    }
}

impl DeadNodeWatch {
    /// How the scan's thread runs (once started).
    pub(super) fn sched(&self) -> Option<puma_runtime::rt::ThreadSched> {
        self.sched.get()
    }
}

impl Drop for DeadNodeWatch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}
