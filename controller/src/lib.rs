//! # puma-controller
//!
//! The paper's adaptive neuro-sliding-mode controller ([`ansmc`], eq. 5-14) and the classical
//! sliding-mode controller it is compared with ([`smc`], eq. 30), behind one small interface
//! ([`law::ControlLaw`]: state + reference in, voltage out), and the per-tick message handling
//! ([`node`]) that the in-process runner and the `puma-controller` process share. Both laws use
//! only the nominal model (`M_hat`, `h_hat`, `K`), never the plant's. [`stability`] holds the
//! ANSMC's learning-rate limit, which every scenario run with it must pass. [`pd`] is a plain PD
//! law, the built-in twin of the Python example controller (`python/examples/pd.py`).

pub mod ansmc;
#[cfg(feature = "remote")]
pub mod bridge;
pub mod dispatch;
pub mod law;
#[cfg(feature = "remote")]
pub mod linkfault;
pub mod node;
pub mod pd;
#[cfg(feature = "process")]
pub mod process;
#[cfg(feature = "remote")]
pub mod remote;
pub mod smc;
pub mod stability;

pub use dispatch::Controller;
pub use law::{ControlLaw, ControlOutput};
pub use node::{ControllerNode, Decision};
