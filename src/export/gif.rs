//! Animated GIF of a run, or of two runs side by side (e.g. reference | learnt).
//!
//! Frames are sampled by [`sample_frames`] so that the animation shows about
//! [`AnimationSettings::fps`] frames per simulated second, and each frame stays for the
//! simulated time it covers ([`frame_interval`]): playback at real time when the trajectory's
//! frame interval is known, at `fps` otherwise. One camera frames
//! the bounding box of every frame of every run and one colour range covers every sampled
//! frame, so nothing jumps. Each frame is quantised to 256 colours by NeuQuant (deterministic).

use super::mesh::trajectory_bounds;
use super::render::{render_panels, Panel, RenderSettings};
use super::scalars::{range, ColorBy};
use crate::error::{Error, Result};
use crate::Trajectory;
use std::path::Path;

/// Timing of an animation. Default 30 fps, at most 300 frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnimationSettings {
    /// Playback frames per second, (0, 100]. Default 30.
    pub fps: f64,
    /// Most frames to keep; longer runs are sampled more sparsely. Default 300.
    pub max_frames: usize,
}

impl Default for AnimationSettings {
    fn default() -> Self {
        AnimationSettings { fps: 30.0, max_frames: 300 }
    }
}

impl AnimationSettings {
    /// Checks the fields, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 100.0) {
            return Err(Error::invalid("fps", self.fps, "must be in (0, 100] frames per second"));
        }
        if self.max_frames == 0 {
            return Err(Error::invalid("max_frames", 0, "must be at least 1"));
        }
        Ok(())
    }
}

/// Indices of the recorded frames to show: every `stride`-th frame from 0, with
/// `stride = round(1 / (fps · frame_dt))` (at least 1; 1 when `frame_dt` is unknown, ≤ 0), made
/// larger if needed so that at most `max_frames` remain.
#[must_use]
pub fn sample_frames(frames: usize, frame_dt: f64, fps: f64, max_frames: usize) -> Vec<usize> {
    if frames == 0 {
        return Vec::new();
    }
    let mut stride = if frame_dt > 0.0 && fps > 0.0 { (1.0 / (fps * frame_dt)).round().max(1.0) as usize } else { 1 };
    let max_frames = max_frames.max(1);
    if frames.div_ceil(stride) > max_frames {
        stride = frames.div_ceil(max_frames);
    }
    (0..frames).step_by(stride).collect()
}

/// Frame `f` of `run`, or its last frame when it is shorter (a run that stopped early).
fn clamp_frame(run: &Trajectory, f: usize) -> usize {
    f.min(run.frames().saturating_sub(1))
}

/// Seconds each shown frame stays on screen: the recorded time between two shown frames when
/// `frame_dt` is known (playback at real time), else `1 / fps`.
#[must_use]
pub fn frame_interval(shown: &[usize], frame_dt: f64, fps: f64) -> f64 {
    match shown {
        [a, b, ..] if frame_dt > 0.0 => (b - a) as f64 * frame_dt,
        _ => 1.0 / fps,
    }
}

/// GIF delay of a frame shown for `seconds`, centiseconds (at least 2: browsers slow smaller
/// delays down).
#[must_use]
pub fn delay_centiseconds(seconds: f64) -> u16 {
    (100.0 * seconds).round().clamp(2.0, 65535.0) as u16
}

/// Checks a list of runs for the animation exporters: one or two, none empty.
pub(crate) fn check_runs(runs: &[(&str, &Trajectory)]) -> Result<()> {
    if runs.is_empty() || runs.len() > 2 {
        return Err(Error::invalid("runs", runs.len(), "need one run, or two to show side by side"));
    }
    for (label, t) in runs {
        if t.frames() == 0 {
            return Err(Error::invalid(format!("run '{label}'"), "0 frames", "has no frames"));
        }
        super::mesh::check_state(t.frame(0), &t.topology)?;
    }
    Ok(())
}

/// Titles of the panels at frame `f`: the run's label and its time.
fn title(label: &str, run: &Trajectory, f: usize) -> String {
    if run.frame_dt > 0.0 {
        format!("{label}   t = {:.2} s", f as f64 * run.frame_dt)
    } else {
        format!("{label}   frame {f}")
    }
}

/// Encodes the animation of one run, or two side by side, as GIF bytes.
///
/// `render` sets the size and camera (its `bounds` default to every frame's, its colour range
/// to every sampled frame's); `color_by` picks the scalar ([`ColorBy::Distance`] needs two
/// runs); `progress(done, total)` is called after each frame.
pub fn render_gif(
    render: &RenderSettings,
    anim: &AnimationSettings,
    runs: &[(&str, &Trajectory)],
    color_by: ColorBy,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<u8>> {
    anim.validate()?;
    render.validate()?;
    check_runs(runs)?;
    if color_by == ColorBy::Distance && runs.len() != 2 {
        return Err(Error::invalid("color-by", "distance", "needs two runs"));
    }
    if render.width > u32::from(u16::MAX) || render.height > u32::from(u16::MAX) {
        return Err(Error::invalid("size", format!("{}x{}", render.width, render.height), "too large for a GIF"));
    }
    let longest = runs.iter().map(|(_, t)| t.frames()).max().unwrap_or(0);
    let dt = runs.iter().map(|(_, t)| t.frame_dt).find(|d| *d > 0.0).unwrap_or(0.0);
    let frames = sample_frames(longest, dt, anim.fps, anim.max_frames);
    let traj: Vec<&Trajectory> = runs.iter().map(|(_, t)| *t).collect();
    let mut settings = render.clone();
    if settings.bounds.is_none() {
        settings.bounds = trajectory_bounds(&traj);
    }
    // Scalars of every sampled frame of every run, for one fixed colour range.
    let scalars: Vec<Vec<Option<Vec<f64>>>> = frames
        .iter()
        .map(|&f| {
            runs.iter()
                .enumerate()
                .map(|(k, (_, t))| color_by.compute(t, clamp_frame(t, f), runs.get(1 - k).map(|r| r.1)))
                .collect()
        })
        .collect();
    if settings.color_range.is_none() && color_by != ColorBy::None {
        let all: Vec<f64> = scalars.iter().flatten().flatten().flatten().copied().collect();
        settings.color_range = Some(range(&all));
    }
    if settings.color_label.is_empty() {
        settings.color_label = color_by.label().to_string();
    }

    let mut out = Vec::new();
    {
        let mut enc = ::gif::Encoder::new(&mut out, settings.width as u16, settings.height as u16, &[])
            .map_err(|e| Error::Export(format!("GIF encoder: {e}")))?;
        enc.set_repeat(::gif::Repeat::Infinite).map_err(|e| Error::Export(format!("GIF encoder: {e}")))?;
        let delay = delay_centiseconds(frame_interval(&frames, dt, anim.fps));
        // Frames are rendered and quantised in parallel batches (each frame on its own, so the
        // bytes do not depend on the thread count) and written in order.
        let (w, h) = (settings.width as u16, settings.height as u16);
        let render_one = |i: usize, f: usize| -> Result<::gif::Frame<'static>> {
            let titles: Vec<String> = runs.iter().map(|(label, t)| title(label, t, clamp_frame(t, f))).collect();
            let panels: Vec<Panel<'_>> = runs
                .iter()
                .enumerate()
                .map(|(k, (_, t))| Panel {
                    title: &titles[k],
                    state: t.frame(clamp_frame(t, f)),
                    topology: &t.topology,
                    scalars: scalars[i][k].as_deref(),
                })
                .collect();
            let img = render_panels(&settings, &panels)?;
            let mut frame = ::gif::Frame::from_rgb_speed(w, h, img.as_raw(), 10);
            frame.delay = delay;
            Ok(frame)
        };
        let batch = 2 * rayon::current_num_threads().max(1);
        let indexed: Vec<(usize, usize)> = frames.iter().copied().enumerate().collect();
        let mut done = 0;
        for chunk in indexed.chunks(batch) {
            use rayon::prelude::*;
            let encoded: Vec<Result<::gif::Frame<'static>>> =
                chunk.par_iter().map(|&(i, f)| render_one(i, f)).collect();
            for frame in encoded {
                enc.write_frame(&frame?).map_err(|e| Error::Export(format!("GIF frame {done}: {e}")))?;
                done += 1;
                progress(done, frames.len());
            }
        }
    }
    Ok(out)
}

/// Writes [`render_gif`]'s animation to `path`, atomically.
pub fn write_gif(
    path: &Path,
    render: &RenderSettings,
    anim: &AnimationSettings,
    runs: &[(&str, &Trajectory)],
    color_by: ColorBy,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<()> {
    let bytes = render_gif(render, anim, runs, color_by, progress)?;
    crate::io::write_bytes_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampling_follows_real_time() {
        // 100 Hz recording at 25 fps: every 4th frame.
        assert_eq!(sample_frames(10, 0.01, 25.0, 300), vec![0, 4, 8]);
        // Unknown interval: every frame.
        assert_eq!(sample_frames(3, 0.0, 30.0, 300), vec![0, 1, 2]);
        // Capped.
        let s = sample_frames(1000, 0.0, 30.0, 100);
        assert!(s.len() <= 100 && s.len() >= 90 && s[1] == 10);
        // Slow recording: never skips below stride 1.
        assert_eq!(sample_frames(4, 1.0, 30.0, 300), vec![0, 1, 2, 3]);
        assert!(sample_frames(0, 0.01, 30.0, 10).is_empty());
    }

    #[test]
    fn delays() {
        assert_eq!(delay_centiseconds(1.0 / 25.0), 4);
        assert_eq!(delay_centiseconds(0.001), 2);
        assert_eq!(delay_centiseconds(1.0), 100);
        // 10 Hz recording at 30 fps: every frame, shown 0.1 s (real time).
        let shown = sample_frames(50, 0.1, 30.0, 300);
        assert_eq!(shown.len(), 50);
        assert!((frame_interval(&shown, 0.1, 30.0) - 0.1).abs() < 1e-12);
        assert!((frame_interval(&[0, 1], 0.0, 20.0) - 0.05).abs() < 1e-12);
    }
}
