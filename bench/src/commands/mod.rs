//! One module per subcommand of `puma-bench` (part of the binary, not of the `puma_bench`
//! library): each runs its benchmarks from the library and prints the table or the JSON
//! envelope ([`crate::output::emit`]). [`performance`] is the README table `all` prints.

pub(crate) mod all;
pub(crate) mod controllers;
pub(crate) mod dynamics;
pub(crate) mod ipc;
pub(crate) mod live;
pub(crate) mod loop_;
mod performance;
pub(crate) mod record;
pub(crate) mod remote;
pub(crate) mod review;
pub(crate) mod sim;
pub(crate) mod sweep;
pub(crate) mod timer;
