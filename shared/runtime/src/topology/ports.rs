//! Helpers around a port: retrying an open until the creator is there, draining a subscriber.

use super::Sub;
use iceoryx2::prelude::*;
use std::time::Duration;

/// Retry `f` with a growing back-off (1 ms doubling up to 50 ms) until it succeeds or `timeout`
/// passes; then its last error (children opening the services the supervisor creates).
pub fn retry<T, E>(timeout: Duration, mut f: impl FnMut() -> Result<T, E>) -> Result<T, E> {
    let start = std::time::Instant::now();
    let mut wait = Duration::from_millis(1);
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if start.elapsed() >= timeout => return Err(e),
            Err(_) => {
                std::thread::sleep(wait);
                wait = (wait * 2).min(Duration::from_millis(50));
            }
        }
    }
}

/// Drain a subscriber to empty, calling `f` with each sample (copied). A receive error (e.g. the
/// publisher's process died and its resources were cleaned up) ends the drain and is reported
/// as `false`, never as a failure of the receiving process: a dead peer is the liveness checks'
/// business, not a reason to stop.
#[inline]
pub fn drain<T: core::fmt::Debug + Copy + ZeroCopySend + 'static>(
    sub: &Sub<T>,
    mut f: impl FnMut(T),
) -> bool {
    loop {
        match sub.receive() {
            Ok(Some(s)) => f(*s),
            Ok(None) => return true,
            Err(_) => return false,
        }
    }
}
