//! The protocol's message ([`Msg`]: in a [`State`] for iceoryx2, as raw bytes for sockets and
//! pipes), its reserved sequence numbers, and the time limits of both sides.

use puma_messages::State;
use std::time::Duration;

/// Bytes per message: the size of the state sample.
pub(super) const PAYLOAD_BYTES: usize = core::mem::size_of::<State>();
// The raw-byte layout of [`Msg`] needs 28 bytes.
const _: () = assert!(PAYLOAD_BYTES >= 28);
/// Start-up messages carry this bit in `seq`.
pub(super) const HELLO_BIT: u64 = 1 << 63;
/// `seq` of the message that ends the echo.
pub(super) const STOP_SEQ: u64 = u64::MAX;
/// How long the start-up handshake may take.
pub(super) const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// No message completed for this long: the run is aborted and the echo killed.
pub(super) const STALL_TIMEOUT: Duration = Duration::from_secs(15);
/// A spinning initiator gives up waiting for one reply after this long.
pub(super) const SPIN_TIMEOUT: Duration = Duration::from_secs(20);
/// A spinning echo that sees nothing for this long gives up.
pub(super) const ECHO_IDLE_TIMEOUT: Duration = Duration::from_secs(25);
/// How long the echo may take to exit after the stop message.
pub(super) const EXIT_TIMEOUT: Duration = Duration::from_secs(5);
/// Spinning receivers check their timeout every this many empty polls (a power of two).
pub(super) const SPIN_CHECK_EVERY: u32 = 256;

/// The part of a message the protocol uses; the rest of the payload is padding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(super) struct Msg {
    pub(super) seq: u64,
    /// Initiator's send stamp, CLOCK_MONOTONIC ns.
    pub(super) t_sent_ns: u64,
    /// Echo's receive stamp, CLOCK_MONOTONIC ns.
    pub(super) t_echo_ns: u64,
    /// The echo's [`RtGranted::to_bits`].
    ///
    /// [`RtGranted::to_bits`]: puma_runtime::rt::RtGranted::to_bits
    pub(super) rt_bits: u32,
}

impl Msg {
    /// In a [`State`]: `seq`, `t_sent_ns`, `t_tick_received_ns` (echo stamp), `rt_granted`.
    pub(super) fn write_state(&self, s: &mut State) {
        s.seq = self.seq;
        s.t_sent_ns = self.t_sent_ns;
        s.t_tick_received_ns = self.t_echo_ns;
        s.rt_granted = self.rt_bits;
    }

    pub(super) fn from_state(s: &State) -> Self {
        Msg {
            seq: s.seq,
            t_sent_ns: s.t_sent_ns,
            t_echo_ns: s.t_tick_received_ns,
            rt_bits: s.rt_granted,
        }
    }

    /// As raw bytes (sockets, pipes): native-endian `seq`, `t_sent_ns`, `t_echo_ns`, `rt_bits`
    /// at offsets 0, 8, 16, 24; the rest untouched.
    pub(super) fn write_bytes(&self, b: &mut [u8; PAYLOAD_BYTES]) {
        b[0..8].copy_from_slice(&self.seq.to_ne_bytes());
        b[8..16].copy_from_slice(&self.t_sent_ns.to_ne_bytes());
        b[16..24].copy_from_slice(&self.t_echo_ns.to_ne_bytes());
        b[24..28].copy_from_slice(&self.rt_bits.to_ne_bytes());
    }

    pub(super) fn from_bytes(b: &[u8; PAYLOAD_BYTES]) -> Self {
        let u64_at = |i: usize| u64::from_ne_bytes(b[i..i + 8].try_into().expect("8 bytes"));
        Msg {
            seq: u64_at(0),
            t_sent_ns: u64_at(8),
            t_echo_ns: u64_at(16),
            rt_bits: u32::from_ne_bytes(b[24..28].try_into().expect("4 bytes")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_round_trip_through_bytes_and_state() {
        let m = Msg {
            seq: 42,
            t_sent_ns: 123_456_789,
            t_echo_ns: 123_457_000,
            rt_bits: 0x1f1f,
        };
        let mut b = [0u8; PAYLOAD_BYTES];
        m.write_bytes(&mut b);
        assert_eq!(Msg::from_bytes(&b), m);
        let mut s = State::zeroed(0);
        m.write_state(&mut s);
        assert_eq!(Msg::from_state(&s), m);
    }
}
