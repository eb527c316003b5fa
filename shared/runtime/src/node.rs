//! The reactive node loop.
