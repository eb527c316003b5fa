//! Reading `run.mcap` back: `info` (topics, schemas, counts, duration, metadata), `recover` (a
//! valid file from a truncated one, every complete chunk kept) and the run record rebuilt from
//! the file alone, for `review`.
//!
//! The parts:
//!
//! - `error.rs`: why a recording could not be read ([`ReadError`]);
//! - `stream.rs`: the file read in one forward pass through a bounded buffer, as a truncated
//!   one is, and its summary section read by seeking to the footer;
//! - `pipe.rs`: the forward pass on two threads, the file read and decompressed on the second;
//! - `pass.rs`: one pass over a run's recording ([`stream_run`]): its ticks, voltages and
//!   timing rows handed to a [`RunVisitor`] as they are read, what it covers at the end;
//! - `window.rs`: the bounded window of ticks of a pass ([`WINDOW`]); `slab.rs`: its map of
//!   ticks, whose values stay in place;
//! - `info.rs`: `info` ([`info()`], [`FileInfo`]);
//! - `recover.rs`: `recover` ([`recover()`], [`Recovered`]);
//! - `load.rs`: the whole run collected in memory from a pass ([`load_run`], [`LoadedRun`]),
//!   and what the metadata records say of the run;
//! - `messages.rs`: the messages as the reader takes them back, and what each puts into its
//!   tick;
//! - `json.rs`: the fast path of their JSON, a scanner of a strict subset (`serde_json` decodes
//!   what it does not take);
//! - `coverage.rs`: what the recording covers of the run's ticks, from the `/timing` rows and
//!   the writer's `/log` lines ([`NOT_ANSWERED_LINE`]);
//! - `ranges.rs`: disjoint tick ranges, the arithmetic of the coverage.

mod coverage;
mod error;
mod info;
mod json;
mod load;
mod messages;
mod pass;
mod pipe;
mod ranges;
mod recover;
mod slab;
mod stream;
mod window;

pub use coverage::NOT_ANSWERED_LINE;
pub use error::ReadError;
pub use info::{info, FileInfo, TopicInfo};
pub use load::{load_run, LoadedRun};
pub use pass::{stream_run, RunStart, RunVisitor, StreamedRun};
pub use recover::{recover, Recovered};
pub use stream::{stream_messages, stream_metadata, Msg};
pub use window::WINDOW;
