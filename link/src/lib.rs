//! # puma-link
//!
//! The loop across hosts: a controller on another computer, reached over
//! [Zenoh](https://zenoh.io). The plant's host keeps plant and supervisor on iceoryx2; a bridge
//! there (`puma-controller --run-id … --remote ENDPOINT`, started by `puma-supervisor run
//! --controller-remote ENDPOINT` in the controller's place) listens on `ENDPOINT` and forwards
//! tick, state and controller faults down the link and the voltages back up; on the other host
//! `puma-controller --remote ENDPOINT` connects, takes the scenario from the [`Hello`] and
//! answers every state from its Zenoh receive path (no iceoryx2, no shared memory there).
//!
//! Implementation: every frame is a 16-byte header (kind, payload length, the sender's session
//! id) and the sample's own bytes ([`wire`]): the samples are `#[repr(C)]` with no padding and
//! only integer and float fields, so their bytes are their encoding and no serializer runs on
//! the tick path. The two key expressions ([`DOWN`], [`UP`]) are fixed: the controller needs
//! to know nothing but the endpoint. Zenoh is this workspace's only crate that links zenoh.
//!
//! Performance: see `puma-bench remote` and the README, "Across two hosts". Zenoh allocates
//! per message (a buffer per `put`): the 1 ms path of the bridge and of the remote controller
//! is therefore not allocation-free, unlike the iceoryx2 path.

pub mod hello;
pub mod session;
pub mod wire;

pub use hello::{Hello, HelloError, Join};
pub use session::{Link, LinkError, Side};
pub use wire::{DecodeError, Frame, Kind, Plain, FRAME_MAX, HEADER_LEN};

/// The key expression of the plant side's frames (hello, tick, state, fault, stop).
pub const DOWN: &str = "puma-rt/link/down";
/// The key expression of the controller side's frames (join, voltage, refusal).
pub const UP: &str = "puma-rt/link/up";
