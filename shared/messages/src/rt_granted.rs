//! What the system granted a process of its real-time knobs, packed into a `u32` of its
//! samples ([`crate::State::rt_granted`], [`crate::Voltage::rt_granted`]).

use serde::{Deserialize, Serialize};

/// What the system granted; `None` where nothing was asked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RtGranted {
    /// SCHED_FIFO.
    pub sched_fifo: Option<bool>,
    /// Core pinning.
    pub affinity: Option<bool>,
    /// mlockall.
    pub mlockall: Option<bool>,
    /// Timer slack 1 ns.
    pub timer_slack: Option<bool>,
    /// /dev/cpu_dma_latency held at 0.
    pub pm_qos: Option<bool>,
}

impl RtGranted {
    /// Pack into a `u32` for a message: bit `i` = asked, bit `8 + i` = granted.
    pub fn to_bits(&self) -> u32 {
        let v = [
            self.sched_fifo,
            self.affinity,
            self.mlockall,
            self.timer_slack,
            self.pm_qos,
        ];
        v.iter().enumerate().fold(0, |acc, (i, k)| match k {
            Some(true) => acc | (1 << i) | (1 << (8 + i)),
            Some(false) => acc | (1 << i),
            None => acc,
        })
    }

    /// Unpack [`RtGranted::to_bits`].
    pub fn from_bits(b: u32) -> Self {
        let k = |i: usize| (b & (1 << i) != 0).then_some(b & (1 << (8 + i)) != 0);
        RtGranted {
            sched_fifo: k(0),
            affinity: k(1),
            mlockall: k(2),
            timer_slack: k(3),
            pm_qos: k(4),
        }
    }
}
