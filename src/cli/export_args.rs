//! Export flags shared by `simulate`, `compare` and `render`: `--png`, `--gif`, `--obj`,
//! `--glb`, `--html` and their settings.

use crate::cli::progress::Progress;
use anyhow::Context;
use regcloth::export::gif::{sample_frames, AnimationSettings};
use regcloth::export::render::{encode_png, render_panels, Panel, RenderSettings};
use regcloth::export::scalars::{range, ColorBy};
use regcloth::export::viewer::ViewerSettings;
use regcloth::export::{gif, glb, obj, viewer};
use regcloth::io::Staging;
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
    /// Playback rate of GIF/GLB/HTML and OBJ sampling, frames per second (0 < FPS <= 100);
    /// long runs are sampled to play at real time.
    #[arg(long, default_value_t = 30.0, value_name = "FPS")]
    pub fps: f64,
    /// Most frames kept in a GIF, GLB, OBJ sequence or viewer (sampled evenly beyond it).
    #[arg(long, default_value_t = 300, value_name = "N")]
    pub max_frames: usize,
    /// Picture size of PNG and GIF, pixels: width and height 16-4096 (up to 8192 with
    /// --allow-large).
    #[arg(long, default_value = "800x600", value_name = "WxH", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Colour by none, stretch, speed or distance (default: distance for two runs, else none).
    #[arg(long, value_name = "WHAT", value_parser = parse_color_by)]
    pub color_by: Option<ColorBy>,
    /// Camera azimuth and elevation, degrees.
    #[arg(long, default_value = "30,20", value_name = "AZ,EL", value_parser = parse_camera, allow_hyphen_values = true)]
    pub camera: (f64, f64),
}

/// Largest width or height of a picture without `--allow-large`, pixels.
pub const SIZE_LIMIT: u32 = 4096;
/// Largest width or height of a picture with `--allow-large`, pixels.
pub const SIZE_LIMIT_LARGE: u32 = 8192;
/// Highest playback rate of every command's `--fps`, frames per second.
pub const FPS_LIMIT: f64 = 100.0;

/// Parses `WxH`.
fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("invalid --size '{s}': expected WxH, e.g. 800x600"))?;
    let p = |v: &str| v.trim().parse::<u32>().ok().filter(|v| (16..=SIZE_LIMIT_LARGE).contains(v));
    match (p(w), p(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(format!(
            "invalid --size '{s}': width and height must be integers in 16..={SIZE_LIMIT} \
             (up to {SIZE_LIMIT_LARGE} with --allow-large)"
        )),
    }
}

/// Checks an `--fps` value: the same bounds in every command.
pub fn check_fps(fps: f64) -> anyhow::Result<()> {
    if !(fps.is_finite() && fps > 0.0 && fps <= FPS_LIMIT) {
        anyhow::bail!("invalid --fps {fps}: must be in (0, {FPS_LIMIT}] frames per second");
    }
    Ok(())
}

/// An output that was staged: the line printed once every output is in place, and for an OBJ
/// sequence its folder and files (older frames beyond them are removed after the commit).
pub struct Staged {
    line: String,
    obj: Option<(PathBuf, Vec<PathBuf>)>,
}

/// Prints the lines of outputs committed, and removes the stale frames of OBJ folders.
pub fn report(staged: Vec<Staged>) -> anyhow::Result<()> {
    for s in staged {
        if let Some((dir, files)) = &s.obj {
            obj::remove_stale_frames(dir, files)?;
        }
        if !s.line.is_empty() {
            out!("{}", s.line);
        }
    }
    Ok(())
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
    /// after some of the outputs were written. Pictures larger than [`SIZE_LIMIT`] need
    /// `allow_large` (`--allow-large`).
    pub fn check(&self, frames: Option<usize>, runs: usize, allow_large: bool) -> anyhow::Result<()> {
        if !self.any() {
            return Ok(());
        }
        AnimationSettings { fps: self.fps, max_frames: self.max_frames }.validate()?;
        self.render_settings().validate()?;
        let (w, h) = self.size;
        if !allow_large && (w > SIZE_LIMIT || h > SIZE_LIMIT) {
            anyhow::bail!(
                "invalid --size {w}x{h}: larger than {SIZE_LIMIT}x{SIZE_LIMIT} pixels (about {} MB while drawing); \
                 add --allow-large to draw it anyway",
                (u64::from(w) * u64::from(h) * 12) >> 20
            );
        }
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
                regcloth::io::check_output(path).with_context(|| flag.to_string())?;
            }
        }
        if let Some(dir) = &self.obj {
            regcloth::io::check_output_dir(dir).context("--obj")?;
        }
        Ok(())
    }

    /// Writes every output asked for, all or nothing, and prints one line per output.
    pub fn write(&self, runs: &[(&str, &Trajectory)]) -> anyhow::Result<()> {
        let mut staging = regcloth::io::Staging::empty();
        let staged = self.stage(runs, &mut staging)?;
        staging.commit()?;
        report(staged)
    }

    /// Stages every output asked for, of one run or two side by side (`(label, run)`), in
    /// `staging`: nothing appears before its commit. Returns what [`report`] prints after it.
    pub fn stage(&self, runs: &[(&str, &Trajectory)], staging: &mut Staging) -> anyhow::Result<Vec<Staged>> {
        let mut done = Vec::new();
        if !self.any() {
            return Ok(done);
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
            let bytes = encode_png(&img)?;
            staging
                .stage_file(path, |w| w.write_all(&bytes))
                .with_context(|| format!("writing --png {}", path.display()))?;
            done.push(Staged { line: format!("png              {}", path.display()), obj: None });
        }
        if let Some(path) = &self.gif {
            let mut progress: Option<Progress> = None;
            let bytes = gif::render_gif(&self.render_settings(), &anim, runs, color_by, &mut |done, total| {
                progress.get_or_insert_with(|| Progress::new("gif", total as u64)).set(done as u64);
            })?;
            if let Some(p) = progress {
                p.finish();
            }
            staging
                .stage_file(path, |w| w.write_all(&bytes))
                .with_context(|| format!("writing --gif {}", path.display()))?;
            let shown = gif::frame_interval(&frames, dt, self.fps);
            let line = format!("gif              {} ({} frames, {:.3} s each)", path.display(), frames.len(), shown);
            done.push(Staged { line, obj: None });
        }
        if let Some(dir) = &self.obj {
            let mut files = Vec::new();
            let mut names: Vec<String> = runs.iter().map(|(l, _)| obj::sanitize(l)).collect();
            if names.len() == 2 && names[0] == names[1] {
                names[1].push_str("-2");
            }
            for ((label, t), name) in runs.iter().zip(&names) {
                let sub = if runs.len() == 2 { dir.join(name) } else { dir.clone() };
                let own: Vec<usize> = frames.iter().map(|&f| f.min(t.frames() - 1)).collect();
                let paths = obj::stage_obj_sequence(staging, &sub, t, label, &own)?;
                if runs.len() == 2 {
                    done.push(Staged { line: String::new(), obj: Some((sub, paths.clone())) });
                }
                files.extend(paths);
            }
            let line = format!("obj              {} ({} files)", dir.display(), files.len());
            let obj = if runs.len() == 2 { None } else { Some((dir.clone(), files)) };
            done.push(Staged { line, obj });
        }
        if let Some(path) = &self.glb {
            let bytes = glb::glb_bytes(runs, &frames, self.fps)?;
            staging
                .stage_file(path, |w| w.write_all(&bytes))
                .with_context(|| format!("writing --glb {}", path.display()))?;
            let line = format!("glb              {} ({} frames as morph targets)", path.display(), frames.len());
            done.push(Staged { line, obj: None });
        }
        if let Some(path) = &self.html {
            let title = runs.iter().map(|(l, _)| *l).collect::<Vec<_>>().join(" | ");
            let settings = ViewerSettings { title, fps: self.fps, max_frames: self.max_frames };
            let page = viewer::html(&settings, runs)?;
            staging
                .stage_file(path, |w| w.write_all(page.as_bytes()))
                .with_context(|| format!("writing --html {}", path.display()))?;
            done.push(Staged { line: format!("html             {}", path.display()), obj: None });
        }
        Ok(done)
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
