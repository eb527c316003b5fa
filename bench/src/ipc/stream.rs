//! The stream transports (`unix-socket`, `pipe`): blocking reads and writes of whole messages,
//! on descriptors the echo inherits across `exec`. The initiator's side ([`StreamLink`]), how
//! an entry is set up, and the echo's loop.

use super::child::{Control, Echo};
use super::echo_args::EchoArgs;
use super::error::{io_err, IpcError};
use super::link::Link;
use super::options::IpcOptions;
use super::protocol::{Msg, HELLO_BIT, PAYLOAD_BYTES, STOP_SEQ};
use super::runner::{drive, Measured};
use puma_runtime::clock::monotonic_ns;
use puma_runtime::rt::{self, RtRequest};
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::net::UnixStream;
use std::sync::Arc;

/// Socket or pipes: blocking reads and writes of whole messages of `PAYLOAD_BYTES`.
struct StreamLink {
    r: File,
    w: Option<File>,
    buf: [u8; PAYLOAD_BYTES],
}

impl StreamLink {
    fn read_msg(&mut self) -> Result<Msg, IpcError> {
        self.r
            .read_exact(&mut self.buf)
            .map_err(io_err("reading a reply (the echo closed its end?)"))?;
        Ok(Msg::from_bytes(&self.buf))
    }
}

impl Link for StreamLink {
    fn hello(&mut self, _ctl: &Control) -> Result<Msg, IpcError> {
        // A stream loses nothing: one hello, one reply (the watchdog kills a hung echo, and a
        // dead one closes its end).
        self.send(&Msg {
            seq: HELLO_BIT,
            ..Msg::default()
        })?;
        let m = self.read_msg()?;
        if m.seq != HELLO_BIT {
            return Err(IpcError::Protocol(format!(
                "expected the hello reply, got seq {:#x}",
                m.seq
            )));
        }
        Ok(m)
    }

    #[inline]
    fn send(&mut self, m: &Msg) -> Result<(), IpcError> {
        m.write_bytes(&mut self.buf);
        let w = self
            .w
            .as_mut()
            .ok_or_else(|| IpcError::Protocol("send after stop".into()))?;
        w.write_all(&self.buf)
            .map_err(io_err("writing a message (the echo closed its end?)"))
    }

    #[inline]
    fn recv(&mut self, seq: u64, _ctl: &Control) -> Result<Msg, IpcError> {
        let m = self.read_msg()?;
        if m.seq != seq {
            return Err(IpcError::Protocol(format!(
                "expected the reply to {seq}, got {}",
                m.seq
            )));
        }
        Ok(m)
    }

    fn stop(&mut self) -> Result<(), IpcError> {
        self.send(&Msg {
            seq: STOP_SEQ,
            ..Msg::default()
        })?;
        // Closing our write end also ends the echo (EOF).
        self.w = None;
        Ok(())
    }
}

fn new_pipe() -> Result<(OwnedFd, OwnedFd), IpcError> {
    let mut fds = [0 as libc::c_int; 2];
    // SAFETY: `fds` has room for the two descriptors pipe2 writes.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(IpcError::Io {
            what: "pipe2".into(),
            source: std::io::Error::last_os_error(),
        });
    }
    // SAFETY: pipe2 just returned these descriptors; nothing else owns them.
    Ok(unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) })
}

/// A `unix-socket` entry: a socket pair, one end inherited by the echo, then [`drive`].
pub(super) fn drive_socket(
    echo_args: &mut EchoArgs,
    ctl: &Arc<Control>,
    opts: &IpcOptions,
    req: &RtRequest,
) -> Result<Measured, IpcError> {
    let (ours, theirs) = UnixStream::pair().map_err(io_err("socketpair"))?;
    let fd = theirs.as_raw_fd();
    echo_args.fds = Some((fd, fd));
    let echo = Echo::start(echo_args, &[fd], ctl, None)?;
    drop(theirs);
    let w = ours.try_clone().map_err(io_err("dup"))?;
    let link = StreamLink {
        r: File::from(OwnedFd::from(ours)),
        w: Some(File::from(OwnedFd::from(w))),
        buf: [0; PAYLOAD_BYTES],
    };
    drive(link, echo, ctl, opts, req)
}

/// A `pipe` entry: two pipes, the echo inheriting the read end of one and the write end of the
/// other, then [`drive`].
pub(super) fn drive_pipe(
    echo_args: &mut EchoArgs,
    ctl: &Arc<Control>,
    opts: &IpcOptions,
    req: &RtRequest,
) -> Result<Measured, IpcError> {
    let (ping_r, ping_w) = new_pipe()?;
    let (pong_r, pong_w) = new_pipe()?;
    let fds = (ping_r.as_raw_fd(), pong_w.as_raw_fd());
    echo_args.fds = Some(fds);
    let echo = Echo::start(echo_args, &[fds.0, fds.1], ctl, None)?;
    drop((ping_r, pong_w));
    let link = StreamLink {
        r: File::from(pong_r),
        w: Some(File::from(ping_w)),
        buf: [0; PAYLOAD_BYTES],
    };
    drive(link, echo, ctl, opts, req)
}

/// The echo of a stream entry on the descriptors it inherited (`--fds`), until the stop message
/// or EOF.
pub(super) fn echo_inherited(a: &EchoArgs, req: &RtRequest) -> Result<(), IpcError> {
    let (rfd, wfd) = a.fds.expect("checked by from_argv");
    for fd in [rfd, wfd] {
        // SAFETY: F_GETFD only queries the descriptor.
        if fd < 0 || unsafe { libc::fcntl(fd, libc::F_GETFD) } < 0 {
            return Err(IpcError::Args(format!("descriptor {fd} is not open")));
        }
    }
    // SAFETY: the initiator passed these descriptors to us across exec; nothing else in
    // this process owns them.
    let r = unsafe { OwnedFd::from_raw_fd(rfd) };
    let w = if wfd == rfd {
        r.try_clone().map_err(io_err("dup"))?
    } else {
        // SAFETY: as above.
        unsafe { OwnedFd::from_raw_fd(wfd) }
    };
    echo_stream(File::from(r), File::from(w), req)
}

fn echo_stream(mut r: File, mut w: File, req: &RtRequest) -> Result<(), IpcError> {
    let (granted, _pm_qos, _warnings) = rt::apply(req, "ipc echo");
    let bits = granted.to_bits();
    let mut buf = [0u8; PAYLOAD_BYTES];
    loop {
        match r.read_exact(&mut buf) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(()),
            Err(e) => return Err(io_err("reading a message")(e)),
        }
        let t1 = monotonic_ns();
        let mut m = Msg::from_bytes(&buf);
        if m.seq == STOP_SEQ {
            return Ok(());
        }
        m.t_echo_ns = t1;
        m.rt_bits = bits;
        m.write_bytes(&mut buf);
        w.write_all(&buf).map_err(io_err("writing a reply"))?;
    }
}
