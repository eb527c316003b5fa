//! `run.mcap`: every channel of a run, Foxglove-ready, written so that a crash loses at most the
//! last second.
//!
//! - Messages are JSON with `jsonschema` schemas; Foxglove's well-known schemas are registered
//!   under their exact names (`foxglove.JointStates`, `foxglove.FrameTransforms`,
//!   `foxglove.Log`), ours are `puma.Control`, `puma.Tracking`, `puma.Disturbance`,
//!   `puma.Timing` (`recording/schemas/`).
//! - `log_time` is the simulated time of the tick (`seq * dt`, ns); every message of a tick shares
//!   it. `publish_time` is the wall clock (CLOCK_REALTIME ns) at which the sample was published.
//! - In a process run the writer is a thread of its own (SCHED_OTHER), fed by the supervisor's
//!   loop through a bounded queue of records ([`LogSender::send`] never blocks and never
//!   allocates; what does not fit is counted as `log_dropped`). zstd compresses on the writer
//!   thread itself (no worker pool); a chunk is closed at least once a second and right after a
//!   fault or a safe stop, so a SIGKILL loses at most about a second; the normal end,
//!   SIGINT/SIGTERM and a panic that unwinds all finish the file.
//! - A write that fails (a full disk, an I/O error) stops the recording, never the run: the
//!   writer cuts the file back to its last complete chunk (readable; `recover` makes it a
//!   finished file), remembers the error and the last tick in the file ([`RecorderFailure`]),
//!   and from then on every record is discarded and counted: the loop's sends return at once
//!   (lock-step included), the queue keeps being drained. `summary.json` reports it
//!   ([`RecordingStatus`]).

mod error;
mod inprocess;

mod sink;
mod thread;

pub use crate::schemas::*;
pub use error::{Durable, LogError, RecorderFailure, RecordingStatus};
pub use inprocess::{write_record, RecordWriter};
pub use sink::{wall_offset_ns, LogInfo, McapSink, CHUNK_BYTES};
pub use thread::{LogSender, LogStats, Logger, Recorded, QUEUE_CAPACITY};
