//! Experiments: stiffness measurement, run comparison and the paper reproduction.

pub mod bench;
pub mod compare;
pub mod reproduce;
pub mod stiffness;
