//! Experiments: stiffness measurement, run comparison and the paper reproduction.

pub mod bench;
