//! The training-data readers: CSV samples, NPY samples and the JSON sidecar of a data set.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((&selector, rest)) = data.split_first() else { return };
    match selector % 3 {
        0 => {
            if let Ok(text) = std::str::from_utf8(rest) {
                if let Err(e) = regcloth::learning::dataset::parse_csv(text) {
                    common::assert_named(&e);
                }
            }
        }
        1 => {
            if let Err(e) = regcloth::learning::npy::parse(rest) {
                common::assert_named(&e);
            }
        }
        _ => {
            // The sidecar beside a small valid data file, any bytes (one that is not UTF-8 is
            // refused with the offset of its first bad byte).
            let dir = tempfile::tempdir().unwrap();
            let csv = dir.path().join("d.csv");
            std::fs::write(&csv, "e,v,de,dv\n0.1,0,0,-0.1\n0.05,-0.1,-0.001,-0.05\n-0.02,0.1,0.001,0.02\n0.3,0.2,0.002,-0.3\n").unwrap();
            std::fs::write(regcloth::learning::dataset::sidecar_path(&csv), rest).unwrap();
            if let Err(e) = regcloth::learning::Dataset::load(&csv) {
                common::assert_named(&e.to_string());
            }
        }
    }
});
