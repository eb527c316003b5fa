//! The PUMA 560 plant.
