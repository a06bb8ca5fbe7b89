//! `regcloth view`: one self-contained HTML file that plays one run, or two side by side, in
//! WebGL.
//!
//! The page (`viewer/viewer.html` and `viewer/viewer.js`, plain WebGL 1 with no dependency,
//! compiled in with `include_str!`) needs no network: the script and the data are inlined. The
//! data is a JSON block whose positions are base64 little-endian `Float32` arrays, frame-major;
//! frames are sampled like the GIF's ([`sample_frames`]). In the page: drag to rotate, wheel to
//! zoom, play/pause, a frame scrubber (`<input type=range id="scrubber">`), colouring by the
//! per-particle distance between the two runs (or speed). `#frame=N` in the URL, or
//! `window.regcloth.setFrame(N)`, shows frame N paused (for tests and links).

use super::gif::{check_runs, sample_frames};
use crate::error::{Error, Result};
use crate::system::Topology;
use crate::Trajectory;
use base64::Engine;
use serde_json::json;
use std::path::Path;

const TEMPLATE: &str = include_str!("../../viewer/viewer.html");
const SCRIPT: &str = include_str!("../../viewer/viewer.js");

/// What to put in the page. Default: 30 fps, at most 300 frames, title "regcloth".
#[derive(Debug, Clone, PartialEq)]
pub struct ViewerSettings {
    /// Page title.
    pub title: String,
    /// Playback rate when the runs' frame interval is unknown, and the sampling rate of long
    /// runs, frames per second. Default 30.
    pub fps: f64,
    /// Most frames to embed (the page size grows with frames × particles × 12 bytes × 4/3).
    /// Default 300.
    pub max_frames: usize,
}

impl Default for ViewerSettings {
    fn default() -> Self {
        ViewerSettings { title: "regcloth".into(), fps: 30.0, max_frames: 300 }
    }
}

/// Escapes text for HTML element content.
fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The HTML page of one run, or two side by side.
pub fn html(settings: &ViewerSettings, runs: &[(&str, &Trajectory)]) -> Result<String> {
    check_runs(runs)?;
    if !(settings.fps.is_finite() && settings.fps > 0.0 && settings.fps <= 1000.0) {
        return Err(Error::invalid("fps", settings.fps, "must be in (0, 1000] frames per second"));
    }
    let longest = runs.iter().map(|(_, t)| t.frames()).max().unwrap_or(0);
    let dt = runs.iter().map(|(_, t)| t.frame_dt).find(|d| *d > 0.0).unwrap_or(0.0);
    let frames = sample_frames(longest, dt, settings.fps, settings.max_frames);
    let times: Vec<f64> =
        frames.iter().enumerate().map(|(k, &f)| if dt > 0.0 { f as f64 * dt } else { k as f64 }).collect();
    let b64 = base64::engine::general_purpose::STANDARD;
    let run_json: Vec<_> = runs
        .iter()
        .map(|(label, t)| {
            let mut bytes = Vec::with_capacity(frames.len() * t.particles * 12);
            for &f in &frames {
                for p in t.frame(f.min(t.frames() - 1)) {
                    for c in [p.x, p.y, p.z] {
                        bytes.extend_from_slice(&(c as f32).to_le_bytes());
                    }
                }
            }
            let topology = match t.topology {
                Topology::Grid { width, height } => json!({"kind": "grid", "width": width, "height": height}),
                Topology::Line { .. } => json!({"kind": "line"}),
                Topology::Points => json!({"kind": "points"}),
            };
            json!({"label": label, "topology": topology, "particles": t.particles, "positions": b64.encode(&bytes)})
        })
        .collect();
    let data = json!({
        "title": settings.title,
        "fps": settings.fps,
        "timeKnown": dt > 0.0,
        "frames": frames,
        "times": times,
        "runs": run_json,
    });
    // `<` only occurs inside JSON strings, where `\u003c` means the same: the block can never
    // close its <script> element early.
    let data_text =
        serde_json::to_string(&data).map_err(|e| Error::Export(format!("viewer JSON: {e}")))?.replace('<', "\\u003c");
    Ok(TEMPLATE
        .replacen("__REGCLOTH_TITLE__", &html_escape(&settings.title), 1)
        .replacen("__REGCLOTH_DATA__", &data_text, 1)
        .replacen("/*__REGCLOTH_JS__*/", SCRIPT, 1))
}

/// Writes [`html`] to `path`, atomically.
pub fn write_html(path: &Path, settings: &ViewerSettings, runs: &[(&str, &Trajectory)]) -> Result<()> {
    let page = html(settings, runs)?;
    crate::io::write_bytes_atomic(path, page.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn page_is_self_contained() {
        let mut t = Trajectory::new(Topology::Line { nodes: 2 }, 0.01);
        t.push(&[DVec3::ZERO, DVec3::X]);
        t.push(&[DVec3::ZERO, DVec3::Y]);
        let s = ViewerSettings { title: "a <b>".into(), ..Default::default() };
        let page = html(&s, &[("</script><x>", &t)]).unwrap();
        assert!(!page.contains("__REGCLOTH"));
        assert!(page.contains("<title>a &lt;b&gt;</title>"));
        assert!(!page.contains("</script><x>"));
        assert!(!page.contains("http://") && !page.contains("https://"), "no network references");
        assert!(page.contains("id=\"scrubber\""));
    }
}
