//! The link faults of a remote controller's run (`--inject link-delay:…`, `link-drop:…`): the
//! supervisor sends them as controller faults; the plant side's bridge keeps them (they never
//! reach the controller) and applies them to the voltages coming back over the link.

use puma_messages::{ControllerFault, ControllerFaultKind};
use puma_model::disturbance::unit_uniform;
use std::time::Duration;

/// Link faults that can be scheduled at once.
pub const MAX_LINK_FAULTS: usize = 16;

/// The link faults of the run.
#[derive(Debug, Clone, Default)]
pub struct LinkFaults {
    faults: [Option<ControllerFault>; MAX_LINK_FAULTS],
    held: u32,
    /// Voltages the `link-drop` faults lost so far.
    pub dropped: u64,
    /// Voltages the `link-delay` faults held back so far.
    pub delayed: u64,
}

impl LinkFaults {
    /// Keep `f` if it is a link fault (true: it is, and is not to be forwarded).
    pub fn take(&mut self, f: &ControllerFault) -> bool {
        let link = matches!(
            ControllerFaultKind::from_wire(f.kind),
            Some(ControllerFaultKind::LinkDelay | ControllerFaultKind::LinkDrop)
        );
        if link {
            self.held += 1;
            if let Some(slot) = self.faults.iter_mut().find(|s| s.is_none()) {
                *slot = Some(*f);
            }
        }
        link
    }

    /// Link faults received (to add to the controller's acknowledged count).
    pub fn held(&self) -> u32 {
        self.held
    }

    /// Let the voltage of tick `k` through: `false` if a `link-drop` lost it; a `link-delay`
    /// holds it back (sleeps) first.
    pub fn pass(&mut self, k: u64, _now_ns: fn() -> u64) -> bool {
        let mut delay_ms = 0.0f64;
        for f in self.faults.iter().flatten() {
            if !(f.start_tick <= k && k < f.end_tick) {
                continue;
            }
            match ControllerFaultKind::from_wire(f.kind) {
                Some(ControllerFaultKind::LinkDrop) => {
                    let mut s = f.seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
                    if unit_uniform(&mut s) < f.value {
                        self.dropped += 1;
                        return false;
                    }
                }
                Some(ControllerFaultKind::LinkDelay) => delay_ms += f.value,
                _ => {}
            }
        }
        if delay_ms > 0.0 {
            self.delayed += 1;
            std::thread::sleep(Duration::from_secs_f64(delay_ms * 1e-3));
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fault(kind: ControllerFaultKind, value: f64) -> ControllerFault {
        ControllerFault {
            seq: 1,
            kind: kind as u32,
            reserved: 0,
            start_tick: 10,
            end_tick: 1010,
            value,
            seed: 7,
        }
    }

    #[test]
    fn a_drop_loses_about_its_share_inside_its_window_only() {
        let mut l = LinkFaults::default();
        assert!(!l.take(&fault(ControllerFaultKind::Stall, 5.0)));
        assert!(l.take(&fault(ControllerFaultKind::LinkDrop, 0.1)));
        assert_eq!(l.held(), 1);
        let now = || 0;
        let lost = (0..2000).filter(|&k| !l.pass(k, now)).count();
        assert!((60..140).contains(&lost), "{lost}");
        assert!((0..10).chain(1010..2000).all(|k| l.pass(k, now)));
    }
}
