//! The scene-file parser and builder: any text is parsed, checked and, if small enough, built.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

/// Scenes larger than this are not built (bounded memory; the CLI refuses them too without
/// `--allow-large`).
const MAX_PARTICLES: usize = 20_000;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let spec = match regcloth::scene::SceneSpec::from_toml(text, std::path::Path::new("fuzz.toml")) {
        Ok(s) => s,
        Err(e) => return common::assert_named(&e.to_string()),
    };
    if let Err(e) = spec.check_time() {
        return common::assert_named(&e.to_string());
    }
    let cloth = spec.cloth.as_ref().map_or(0, |c| c.width.saturating_mul(c.height));
    let rope = spec.rope.as_ref().map_or(0, |r| r.nodes);
    if cloth.saturating_add(rope).saturating_add(spec.particles.len()) > MAX_PARTICLES
        || spec.springs.len() > MAX_PARTICLES
    {
        return;
    }
    match spec.build() {
        Ok(system) => assert!(system.particles.position.iter().all(|p| p.is_finite())),
        Err(e) => common::assert_named(&e.to_string()),
    }
});
