//! Export flags shared by `simulate`, `compare` and `render`: `--png`, `--gif`, `--obj`,
//! `--glb`, `--html` and their settings.

use crate::cli::progress::Progress;
use anyhow::Context;
use regcloth::export::gif::{sample_frames, AnimationSettings};
use regcloth::export::render::{render_panels, save_png, Panel, RenderSettings};
use regcloth::export::scalars::{range, ColorBy};
use regcloth::export::viewer::ViewerSettings;
use regcloth::export::{gif, glb, obj, viewer};
use regcloth::Trajectory;
use std::path::PathBuf;

/// Pictures, animations, meshes and the browser viewer of a run (or two side by side).
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// Render one frame (the last, or --png-frame) as a PNG picture.
    #[arg(long, value_name = "FILE.png")]
    pub png: Option<PathBuf>,
    /// Frame rendered by --png (default: the last).
    #[arg(long, value_name = "N", requires = "png")]
    pub png_frame: Option<usize>,
    /// Write an animated GIF.
    #[arg(long, value_name = "FILE.gif")]
    pub gif: Option<PathBuf>,
    /// Write an OBJ sequence DIR/frame_0000.obj, … (one sub-folder per run for two runs).
    #[arg(long, value_name = "DIR")]
    pub obj: Option<PathBuf>,
    /// Write one glTF 2.0 binary with the animation as morph targets (Blender imports it).
    #[arg(long, value_name = "FILE.glb")]
    pub glb: Option<PathBuf>,
    /// Write a self-contained HTML viewer (WebGL, no network needed).
    #[arg(long, value_name = "FILE.html")]
    pub html: Option<PathBuf>,
    /// Playback rate of GIF/GLB/HTML and OBJ sampling, frames per second; long runs are
    /// sampled to play at real time.
    #[arg(long, default_value_t = 30.0, value_name = "FPS")]
    pub fps: f64,
    /// Most frames kept in a GIF, GLB, OBJ sequence or viewer (sampled evenly beyond it).
    #[arg(long, default_value_t = 300, value_name = "N")]
    pub max_frames: usize,
    /// Picture size of PNG and GIF, pixels.
    #[arg(long, default_value = "800x600", value_name = "WxH", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Colour by none, stretch, speed or distance (default: distance for two runs, else none).
    #[arg(long, value_name = "WHAT", value_parser = parse_color_by)]
    pub color_by: Option<ColorBy>,
    /// Camera azimuth and elevation, degrees.
    #[arg(long, default_value = "30,20", value_name = "AZ,EL", value_parser = parse_camera, allow_hyphen_values = true)]
    pub camera: (f64, f64),
}

/// Parses `WxH`.
fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("invalid --size '{s}': expected WxH, e.g. 800x600"))?;
    let p = |v: &str| v.trim().parse::<u32>().ok().filter(|v| (16..=8192).contains(v));
    match (p(w), p(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(format!("invalid --size '{s}': width and height must be integers in 16..=8192")),
    }
}

fn parse_color_by(s: &str) -> Result<ColorBy, String> {
    s.parse::<ColorBy>().map_err(|e| e.to_string())
}

/// Parses `AZ,EL`.
fn parse_camera(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("invalid --camera '{s}': expected AZ,EL in degrees, e.g. 30,20, with -90 < EL < 90");
    let (a, e) = s.split_once(',').ok_or_else(bad)?;
    let a: f64 = a.trim().parse().map_err(|_| bad())?;
    let e: f64 = e.trim().parse().map_err(|_| bad())?;
    if !(a.is_finite() && e > -90.0 && e < 90.0) {
        return Err(bad());
    }
    Ok((a, e))
}

impl ExportArgs {
    /// True when some output is asked for.
    pub fn any(&self) -> bool {
        self.png.is_some() || self.gif.is_some() || self.obj.is_some() || self.glb.is_some() || self.html.is_some()
    }

    /// The render settings these flags give.
    pub fn render_settings(&self) -> RenderSettings {
        RenderSettings {
            width: self.size.0,
            height: self.size.1,
            azimuth_deg: self.camera.0,
            elevation_deg: self.camera.1,
            ..RenderSettings::default()
        }
    }

    fn color_by(&self, runs: &[(&str, &Trajectory)]) -> anyhow::Result<ColorBy> {
        let two_same = runs.len() == 2 && runs[0].1.particles == runs[1].1.particles;
        match self.color_by {
            Some(ColorBy::Distance) if !two_same => {
                anyhow::bail!("invalid --color-by distance: needs two runs with the same particle count")
            }
            Some(c) => Ok(c),
            None if two_same => Ok(ColorBy::Distance),
            None => Ok(ColorBy::None),
        }
    }

    /// Checks the settings and every output path for `runs` runs of `frames` frames each at
    /// most (`None`: not known yet), so that a bad flag fails before a run, not after it and
    /// after some of the outputs were written.
    pub fn check(&self, frames: Option<usize>, runs: usize) -> anyhow::Result<()> {
        if !self.any() {
            return Ok(());
        }
        AnimationSettings { fps: self.fps, max_frames: self.max_frames }.validate()?;
        self.render_settings().validate()?;
        if let (Some(f), Some(n)) = (self.png_frame, frames) {
            if f >= n {
                anyhow::bail!("invalid --png-frame {f}: the run has {n} frames (0..={})", n.saturating_sub(1));
            }
        }
        if matches!(self.color_by, Some(ColorBy::Distance)) && runs != 2 {
            anyhow::bail!("invalid --color-by distance: needs two runs with the same particle count");
        }
        for (flag, path) in [("--png", &self.png), ("--gif", &self.gif), ("--glb", &self.glb), ("--html", &self.html)] {
            if let Some(path) = path {
                regcloth::io::output_target(path).with_context(|| flag.to_string())?;
            }
        }
        if let Some(dir) = &self.obj {
            if dir.exists() && !dir.is_dir() {
                anyhow::bail!("invalid --obj {}: not a directory", dir.display());
            }
        }
        Ok(())
    }

    /// Writes every output asked for, of one run or two side by side (`(label, run)`), and prints
    /// one line per output.
    pub fn write(&self, runs: &[(&str, &Trajectory)]) -> anyhow::Result<()> {
        if !self.any() {
            return Ok(());
        }
        if runs.is_empty() || runs.len() > 2 {
            anyhow::bail!("export needs one run, or two to show side by side (got {})", runs.len());
        }
        if let Some((label, _)) = runs.iter().find(|(_, t)| t.frames() == 0) {
            anyhow::bail!("run '{label}' has no frames to export");
        }
        let anim = AnimationSettings { fps: self.fps, max_frames: self.max_frames };
        anim.validate()?;
        let color_by = self.color_by(runs)?;
        let mut render = self.render_settings();
        render.validate()?;
        let longest = runs.iter().map(|(_, t)| t.frames()).max().unwrap_or(0);
        let dt = runs.iter().map(|(_, t)| t.frame_dt).find(|d| *d > 0.0).unwrap_or(0.0);
        let frames = sample_frames(longest, dt, self.fps, self.max_frames);

        if let Some(path) = &self.png {
            let f = self.png_frame.unwrap_or(longest - 1);
            if f >= longest {
                anyhow::bail!("invalid --png-frame {f}: the run has {longest} frames (0..={})", longest - 1);
            }
            let clamp = |t: &Trajectory| f.min(t.frames() - 1);
            let scalars: Vec<Option<Vec<f64>>> = runs
                .iter()
                .enumerate()
                .map(|(k, (_, t))| color_by.compute(t, clamp(t), runs.get(1 - k).map(|r| r.1)))
                .collect();
            let titles: Vec<String> = runs
                .iter()
                .map(|(label, t)| {
                    if t.frame_dt > 0.0 {
                        format!("{label}   t = {:.2} s", clamp(t) as f64 * t.frame_dt)
                    } else {
                        format!("{label}   frame {}", clamp(t))
                    }
                })
                .collect();
            if color_by != ColorBy::None {
                let all: Vec<f64> = scalars.iter().flatten().flatten().copied().collect();
                render.color_range = Some(range(&all));
                render.color_label = color_by.label().to_string();
            }
            let panels: Vec<Panel<'_>> = runs
                .iter()
                .enumerate()
                .map(|(k, (_, t))| Panel {
                    title: &titles[k],
                    state: t.frame(clamp(t)),
                    topology: &t.topology,
                    scalars: scalars[k].as_deref(),
                })
                .collect();
            let img = render_panels(&render, &panels)?;
            save_png(path, &img).with_context(|| format!("writing --png {}", path.display()))?;
            out!("png              {}", path.display());
        }
        if let Some(path) = &self.gif {
            let mut progress: Option<Progress> = None;
            let bytes = gif::render_gif(&self.render_settings(), &anim, runs, color_by, &mut |done, total| {
                progress.get_or_insert_with(|| Progress::new("gif", total as u64)).set(done as u64);
            })?;
            if let Some(p) = progress {
                p.finish();
            }
            regcloth::io::write_bytes_atomic(path, &bytes)
                .with_context(|| format!("writing --gif {}", path.display()))?;
            let shown = gif::frame_interval(&frames, dt, self.fps);
            out!("gif              {} ({} frames, {:.3} s each)", path.display(), frames.len(), shown);
        }
        if let Some(dir) = &self.obj {
            let mut written = 0;
            let mut names: Vec<String> = runs.iter().map(|(l, _)| obj::sanitize(l)).collect();
            if names.len() == 2 && names[0] == names[1] {
                names[1].push_str("-2");
            }
            for ((label, t), name) in runs.iter().zip(&names) {
                let sub = if runs.len() == 2 { dir.join(name) } else { dir.clone() };
                let own: Vec<usize> = frames.iter().map(|&f| f.min(t.frames() - 1)).collect();
                written += obj::write_obj_sequence(&sub, t, label, &own)?.len();
            }
            out!("obj              {} ({written} files)", dir.display());
        }
        if let Some(path) = &self.glb {
            glb::write_glb(path, runs, &frames, self.fps)
                .with_context(|| format!("writing --glb {}", path.display()))?;
            out!("glb              {} ({} frames as morph targets)", path.display(), frames.len());
        }
        if let Some(path) = &self.html {
            let title = runs.iter().map(|(l, _)| *l).collect::<Vec<_>>().join(" | ");
            let settings = ViewerSettings { title, fps: self.fps, max_frames: self.max_frames };
            viewer::write_html(path, &settings, runs).with_context(|| format!("writing --html {}", path.display()))?;
            out!("html             {}", path.display());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parsers() {
        assert_eq!(parse_size("640x480"), Ok((640, 480)));
        assert!(parse_size("640").unwrap_err().contains("--size"));
        assert!(parse_size("0x10").is_err());
        assert_eq!(parse_camera("-30,45"), Ok((-30.0, 45.0)));
        assert!(parse_camera("0,90").unwrap_err().contains("--camera"));
        assert!(parse_color_by("colour").unwrap_err().contains("color-by"));
    }
}
