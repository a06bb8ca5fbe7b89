//! The invariant every target checks: an error names a field (`name = value`, `` `field` ``,
//! `name[3]`) or a position (`line 3`, `row 2`, `byte 10`, `column 4`).

/// Panics (a finding) when `msg` names neither a field nor a position.
pub fn assert_named(msg: &str) {
    let named = msg.contains('=')
        || msg.contains('`')
        || msg.contains('[')
        || [
            "line", "row", "column", "byte", "offset", "header", "field", "frame", "particle", "version", "format",
            "samples", "sidecar", "model", "dtype", "shape", "magic",
        ]
            .iter()
            .any(|w| msg.contains(w));
    assert!(named, "an error that names no field or position: {msg}");
}
