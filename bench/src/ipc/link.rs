//! [`Link`]: the initiator's side of a transport, as the runner drives it.

use super::child::Control;
use super::error::IpcError;
use super::protocol::Msg;

/// The initiator's end of an entry's transport: iceoryx2 ports or a stream.
pub(super) trait Link {
    /// Start-up: repeat hellos until the echo answers; returns its reply.
    fn hello(&mut self, ctl: &Control) -> Result<Msg, IpcError>;
    /// Send one message.
    fn send(&mut self, m: &Msg) -> Result<(), IpcError>;
    /// Wait for the reply to `seq` (older replies are skipped).
    fn recv(&mut self, seq: u64, ctl: &Control) -> Result<Msg, IpcError>;
    /// Tell the echo to exit.
    fn stop(&mut self) -> Result<(), IpcError>;
}
