//! # puma-recording
//!
//! `run.mcap`, every channel of a run: JSON messages with jsonschema schemas, Foxglove's
//! well-known types under their exact names.
//!
//! - [`schemas`]: the topics of `run.mcap`, their schemas and messages;
//! - [`mcap_log`]: the writer ([`mcap_log::McapSink`]), the writer
//!   thread of a process run fed through a bounded queue ([`mcap_log::Logger`], whose
//!   [`mcap_log::LogSender`] is the stack's [`puma_record::log::LogSink`]) and the tick-by-tick
//!   writer of an in-process run ([`mcap_log::RecordWriter`]);
//! - [`mcap_read`]: the reader (`info`, `review`, `replay`, `resim`) and `recover`;
//! - [`live`]: the live Foxglove WebSocket tap (`run --live`), fed by the writer.
//!
//! No plotting: the figures are `puma-analysis`.

pub mod live;
pub mod mcap_log;
pub mod mcap_read;
pub mod schemas;
