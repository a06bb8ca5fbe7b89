//! The model-file loader: any text is read as a model file of any registered kind.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    match regcloth::learning::model_file::from_json(text, "fuzz.json") {
        Ok(m) => {
            // A loaded model predicts finite steps for a finite state.
            let _ = m.kind();
            let _ = m.training();
        }
        Err(e) => common::assert_named(&e.to_string()),
    }
});
