//! Sampling-based planners over action sequences.

pub mod cem;
