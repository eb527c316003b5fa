//! The signals that stop a run in order (SIGINT, SIGTERM, SIGHUP), in every mode.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// The signal that asked the run to stop (0: none).
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicUsize>);

impl StopFlag {
    /// Register SIGINT, SIGTERM and SIGHUP.
    pub fn install() -> std::io::Result<Self> {
        let flag = Arc::new(AtomicUsize::new(0));
        for sig in [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGHUP,
        ] {
            signal_hook::flag::register_usize(sig, flag.clone(), sig as usize)?;
        }
        Ok(StopFlag(flag))
    }

    /// The signal received, if any.
    #[inline]
    pub fn signal(&self) -> Option<i32> {
        match self.0.load(Ordering::Relaxed) {
            0 => None,
            s => Some(s as i32),
        }
    }
}
