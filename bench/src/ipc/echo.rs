//! The echo process's entry point ([`maybe_run_echo`]) and its dispatch to the transport's
//! echo loop.

use super::echo_args::{EchoArgs, ECHO_ARG};
use super::error::IpcError;
use super::iox::echo_iceoryx2;
use super::options::Transport;
use super::stream;
use puma_runtime::child::parent_pid;
use puma_runtime::rt::RtRequest;
use puma_runtime::semaphore_service::IpcSemaphore;
use puma_runtime::topology::{quiet_iceoryx_logs, Ipc};
use std::time::Duration;

/// If `args` (`std::env::args().collect()`) carry [`ECHO_ARG`] at index 1, run the echo side
/// and return `Some(exit code)` (0 on success; the error goes to stderr); otherwise `None`.
pub fn maybe_run_echo(args: &[String]) -> Option<i32> {
    if args.get(1).map(String::as_str) != Some(ECHO_ARG) {
        return None;
    }
    let code = match EchoArgs::from_argv(&args[1..]).and_then(|a| run_echo(&a)) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("puma-bench {ECHO_ARG}: {e}");
            match e {
                IpcError::Args(_) => 2,
                IpcError::Timeout(_) => 3,
                _ => 1,
            }
        }
    };
    Some(code)
}

fn run_echo(a: &EchoArgs) -> Result<(), IpcError> {
    // SAFETY: no pointers.
    unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGKILL as libc::c_ulong,
            0,
            0,
            0,
        )
    };
    if a.parent_pid.is_some_and(|p| p != parent_pid()) {
        return Err(IpcError::Echo("the initiator is gone".into()));
    }
    let req = RtRequest {
        fifo_priority: a.fifo,
        core: a.core,
        mlockall: false,
        timer_slack: false,
        pm_qos: a.pm_qos,
    };
    let idle = Duration::from_millis(a.idle_timeout_ms);
    match a.transport {
        Transport::Iceoryx2BusyPoll | Transport::Iceoryx2Event | Transport::Iceoryx2TimedPoll => {
            quiet_iceoryx_logs();
            echo_iceoryx2::<Ipc>(a, &req, idle)
        }
        Transport::Iceoryx2EventSemaphore => {
            quiet_iceoryx_logs();
            echo_iceoryx2::<IpcSemaphore>(a, &req, idle)
        }
        Transport::UnixSocket | Transport::Pipe => stream::echo_inherited(a, &req),
    }
}
