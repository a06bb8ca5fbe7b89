//! The trajectory reader: any text is read as a `frame,particle,x,y,z` CSV.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    match regcloth::Trajectory::parse_csv(text, regcloth::Topology::Points) {
        Ok(t) => assert_eq!(t.positions.len(), t.frames() * t.particles),
        Err(e) => common::assert_named(&e),
    }
});
