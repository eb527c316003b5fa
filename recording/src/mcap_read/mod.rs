//! Reading `run.mcap` back: `info` (topics, schemas, counts, duration, metadata), `recover` (a
//! valid file from a truncated one, every complete chunk kept) and the run record rebuilt from
//! the file alone, for `review`.
//!
//! The parts:
//!
//! - `error.rs`: why a recording could not be read ([`ReadError`]);
//! - `stream.rs`: the file read as a stream from its start, as a truncated one is
//!   ([`stream_messages`], [`stream_metadata`]);
//! - `info.rs`: `info` ([`info()`], [`FileInfo`]);
//! - `recover.rs`: `recover` ([`recover()`], [`Recovered`]);
//! - `load.rs`: the run rebuilt from the file ([`load_run`], [`LoadedRun`]): its metadata, each
//!   topic's messages into its tick's parts, the record assembled;
//! - `messages.rs`: the messages as the reader takes them back, and what each puts into its
//!   tick;
//! - `coverage.rs`: what the recording covers of the run's ticks, from the `/timing` rows and
//!   the writer's `/log` lines ([`NOT_ANSWERED_LINE`]);
//! - `ranges.rs`: disjoint tick ranges, the arithmetic of the coverage.

mod coverage;
mod error;
mod info;
mod load;
mod messages;
mod ranges;
mod recover;
mod stream;

pub use coverage::NOT_ANSWERED_LINE;
pub use error::ReadError;
pub use info::{info, FileInfo, TopicInfo};
pub use load::{load_run, LoadedRun};
pub use recover::{recover, Recovered};
pub use stream::{stream_messages, stream_metadata, Msg};
