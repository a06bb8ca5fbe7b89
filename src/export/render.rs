//! Software rasteriser: a state as a shaded picture, in pure Rust.
//!
//! # Method
//! * **Camera.** A perspective camera orbits the centre of a bounding box (the state's own, or
//!   [`RenderSettings::bounds`] so that every frame of an animation shares one camera) at
//!   azimuth `φ` about +y (0 = looking along −z) and elevation `θ`; its distance makes the box's
//!   bounding sphere fill the field of view, then the eight projected corners of the box are
//!   scaled and centred to fill the panel with a 6 % margin.
//! * **Cloth** ([`Topology::Grid`]): two triangles per cell, rasterised with edge functions,
//!   perspective-correct interpolation and a z-buffer. Both faces are lit: a triangle seen from
//!   behind flips its normal and takes the back colour. Shading is per pixel from interpolated
//!   area-weighted vertex normals: `c = base · (a + (1 − a) max(0, n·l)) + s max(0, n·h)^24` with
//!   ambient `a` = 0.3, a key light `l` above-left of the camera and Blinn highlight `h`. Grid
//!   lines are drawn where cells are at least 6 px wide.
//! * **Ropes and points**: segments as shaded tubes and particles as shaded spheres (impostor
//!   discs whose normal comes from the disc coordinates), z-buffered with the cloth.
//! * **Colouring**: an optional per-particle scalar maps through [`super::scalars::viridis`]
//!   over a range (given, or the scalars' own) and a colour bar with labels is drawn at the right.
//! * Every panel is rendered at `supersample²` samples per pixel and box-filtered; text uses the
//!   bundled DejaVu Sans. Everything is sequential f64 arithmetic, so the same input gives the
//!   same PNG bytes.

use super::mesh::{check_state, segments, triangles, vertex_normals, Bounds};
use super::scalars::{range, viridis};
use crate::error::{Error, Result};
use crate::system::Topology;
use glam::DVec3;
use image::RgbImage;
use std::path::Path;

/// How to draw a picture. `Default` gives an 800 × 600 view from front-right, slightly above.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderSettings {
    /// Image width, px (whole image; panels share it). Default 800.
    pub width: u32,
    /// Image height, px. Default 600.
    pub height: u32,
    /// Camera azimuth about +y, degrees; 0 looks along −z (at the front of a cloth hanging in
    /// the xy plane), positive moves the camera towards +x. Default 30.
    pub azimuth_deg: f64,
    /// Camera elevation above the horizontal, degrees, in (−90, 90). Default 20.
    pub elevation_deg: f64,
    /// Vertical field of view, degrees, in (0, 120). Default 30.
    pub fov_deg: f64,
    /// Samples per pixel along each axis (anti-aliasing), 1–4. Default 2.
    pub supersample: u32,
    /// Box the camera frames; `None` = the union of the drawn states' boxes.
    pub bounds: Option<Bounds>,
    /// Range of the colour map; `None` = the scalars' own range (shared by all panels).
    pub color_range: Option<(f64, f64)>,
    /// Label of the colour bar, e.g. `distance (m)`. Default empty.
    pub color_label: String,
    /// Title of a single-panel picture. Default none.
    pub title: Option<String>,
    /// Radius of particle dots, px; `None` = 1.2 % of the panel's smaller side, 2–10 px.
    pub point_radius_px: Option<f64>,
    /// Draw grid lines on cloth cells wider than 6 px. Default true.
    pub wireframe: bool,
    /// Front face colour of a cloth (sRGB). Default a blue.
    pub front_color: [u8; 3],
    /// Back face colour of a cloth (sRGB). Default an orange.
    pub back_color: [u8; 3],
    /// Colour of ropes and particles without scalars. Default a dark slate.
    pub line_color: [u8; 3],
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 800,
            height: 600,
            azimuth_deg: 30.0,
            elevation_deg: 20.0,
            fov_deg: 30.0,
            supersample: 2,
            bounds: None,
            color_range: None,
            color_label: String::new(),
            title: None,
            point_radius_px: None,
            wireframe: true,
            front_color: [74, 128, 196],
            back_color: [222, 148, 72],
            line_color: [52, 62, 82],
        }
    }
}

impl RenderSettings {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        if !(16..=8192).contains(&self.width) {
            return Err(Error::invalid("render.width", self.width, "must be 16–8192 px"));
        }
        if !(16..=8192).contains(&self.height) {
            return Err(Error::invalid("render.height", self.height, "must be 16–8192 px"));
        }
        if !self.azimuth_deg.is_finite() {
            return Err(Error::invalid("render.azimuth_deg", self.azimuth_deg, "must be finite"));
        }
        if !(self.elevation_deg > -90.0 && self.elevation_deg < 90.0) {
            return Err(Error::invalid("render.elevation_deg", self.elevation_deg, "must be in (-90, 90) degrees"));
        }
        if !(self.fov_deg > 0.0 && self.fov_deg < 120.0) {
            return Err(Error::invalid("render.fov_deg", self.fov_deg, "must be in (0, 120) degrees"));
        }
        if !(1..=4).contains(&self.supersample) {
            return Err(Error::invalid("render.supersample", self.supersample, "must be 1–4"));
        }
        if let Some((lo, hi)) = self.color_range {
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(Error::invalid("render.color_range", format!("({lo}, {hi})"), "needs finite min < max"));
            }
        }
        if let Some(r) = self.point_radius_px {
            if !(r.is_finite() && r > 0.0 && r <= 100.0) {
                return Err(Error::invalid("render.point_radius_px", r, "must be in (0, 100] px"));
            }
        }
        if let Some(b) = self.bounds {
            if !(b.min.is_finite() && b.max.is_finite() && b.min.cmple(b.max).all()) {
                return Err(Error::invalid("render.bounds", format!("{b:?}"), "needs finite min <= max"));
            }
        }
        Ok(())
    }
}

/// One picture of a side-by-side image.
#[derive(Debug, Clone, Copy)]
pub struct Panel<'a> {
    /// Title above the panel (empty for none).
    pub title: &'a str,
    /// Particle positions, m.
    pub state: &'a [DVec3],
    /// Layout of the particles.
    pub topology: &'a Topology,
    /// Optional per-particle scalar to colour by (same length as `state`).
    pub scalars: Option<&'a [f64]>,
}

/// Renders one state. Title from [`RenderSettings::title`].
pub fn render_image(
    settings: &RenderSettings,
    state: &[DVec3],
    topology: &Topology,
    scalars: Option<&[f64]>,
) -> Result<RgbImage> {
    let title = settings.title.as_deref().unwrap_or("");
    render_panels(settings, &[Panel { title, state, topology, scalars }])
}

/// Renders one state as PNG bytes.
pub fn render_png(
    settings: &RenderSettings,
    state: &[DVec3],
    topology: &Topology,
    scalars: Option<&[f64]>,
) -> Result<Vec<u8>> {
    encode_png(&render_image(settings, state, topology, scalars)?)
}

/// Renders two states side by side (e.g. reference | learnt) with one camera and one colour
/// scale.
pub fn render_side_by_side(settings: &RenderSettings, left: Panel<'_>, right: Panel<'_>) -> Result<RgbImage> {
    render_panels(settings, &[left, right])
}

/// Renders panels left to right, each `(width − colour bar) / n` wide, with a shared camera
/// (framing [`RenderSettings::bounds`] or the union of the states) and a shared colour range.
pub fn render_panels(settings: &RenderSettings, panels: &[Panel<'_>]) -> Result<RgbImage> {
    settings.validate()?;
    if panels.is_empty() {
        return Err(Error::invalid("panels", 0, "need at least one panel"));
    }
    for (k, p) in panels.iter().enumerate() {
        check_state(p.state, p.topology)?;
        if let Some(s) = p.scalars {
            if s.len() != p.state.len() {
                return Err(Error::invalid(
                    format!("panels[{k}].scalars"),
                    format!("{} values", s.len()),
                    format!("need one per particle ({})", p.state.len()),
                ));
            }
        }
    }
    let (w, h) = (settings.width, settings.height);
    let fs = (f64::from(h) / 30.0).clamp(11.0, 28.0).round();
    let any_title = panels.iter().any(|p| !p.title.is_empty());
    let any_scalars = panels.iter().any(|p| p.scalars.is_some());
    let title_h = if any_title { (fs * 1.8).round() as u32 } else { 0 };
    let bar_w = if any_scalars { ((fs * 7.5).round() as u32).min(w / 3) } else { 0 };
    let n = panels.len() as u32;
    let pw = w.saturating_sub(bar_w) / n;
    let ph = h.saturating_sub(title_h);
    if pw < 8 {
        return Err(Error::invalid("render.width", w, format!("too small for {n} panels")));
    }
    if ph < 8 {
        return Err(Error::invalid("render.height", h, "too small for the picture below its title"));
    }
    let bounds = match settings.bounds {
        Some(b) => b,
        None => panels.iter().filter_map(|p| Bounds::of(p.state)).reduce(Bounds::union).expect("checked non-empty"),
    };
    let crange = settings.color_range.unwrap_or_else(|| {
        let all: Vec<f64> = panels.iter().filter_map(|p| p.scalars).flatten().copied().collect();
        range(&all)
    });

    let mut img = RgbImage::new(w, h);
    for (y, row) in img.rows_mut().enumerate() {
        let c = background(y as f64 / f64::from(h.max(2) - 1));
        for px in row {
            px.0 = c;
        }
    }
    for (k, p) in panels.iter().enumerate() {
        let tile = render_tile(settings, p, &bounds, crange, pw, ph, (title_h, h));
        let x0 = k as u32 * pw;
        for (x, y, px) in tile.enumerate_pixels() {
            img.put_pixel(x0 + x, title_h + y, *px);
        }
    }
    draw_text_overlay(&mut img, settings, panels, fs, title_h, pw, bar_w, crange)?;
    Ok(img)
}

/// Encodes an image as PNG bytes (deterministic: fixed filter and compression).
pub fn encode_png(img: &RgbImage) -> Result<Vec<u8>> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Default,
        image::codecs::png::FilterType::Adaptive,
    )
    .write_image(img.as_raw(), img.width(), img.height(), image::ExtendedColorType::Rgb8)
    .map_err(|e| Error::Export(format!("PNG encoding: {e}")))?;
    Ok(out)
}

/// Writes an image as a PNG file, atomically.
pub fn save_png(path: &Path, img: &RgbImage) -> Result<()> {
    crate::io::write_bytes_atomic(path, &encode_png(img)?)
}

/// Background colour at height fraction `t` (0 top, 1 bottom): a light vertical gradient.
fn background(t: f64) -> [u8; 3] {
    let top = [250.0, 250.0, 252.0];
    let bottom = [222.0, 226.0, 234.0];
    std::array::from_fn(|i| (top[i] + (bottom[i] - top[i]) * t).round() as u8)
}

/// A perspective camera mapping world points to supersampled pixel coordinates.
#[derive(Debug, Clone, Copy)]
struct Camera {
    /// The centre of the framed box, world units: the camera works in coordinates relative to
    /// it and divided by `unit`, so that any scale of coordinates (1e-50 m or 1e200 m) frames
    /// alike, and a box of no size (every particle at one point) is shown as a dot in the middle.
    origin: DVec3,
    /// World length of one camera unit (the box's largest side, or 1 for a box of no size).
    unit: f64,
    eye: DVec3,
    right: DVec3,
    up: DVec3,
    fwd: DVec3,
    scale: f64,
    center: (f64, f64),
    offset: (f64, f64),
}

impl Camera {
    /// Frames `bounds` in a `w × h` pixel viewport.
    fn frame(settings: &RenderSettings, bounds: &Bounds, w: f64, h: f64) -> Camera {
        let (az, el) = (settings.azimuth_deg.to_radians(), settings.elevation_deg.to_radians());
        let dir = DVec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
        let fwd = -dir;
        let right = fwd.cross(DVec3::Y).normalize();
        let up = right.cross(fwd);
        // Halves first, so that a box from -1e308 to 1e308 does not overflow.
        let origin = bounds.min * 0.5 + bounds.max * 0.5;
        let half = bounds.max * 0.5 - bounds.min * 0.5;
        let largest = 2.0 * half.abs().max_element();
        let unit = if largest > 0.0 && largest.is_finite() { largest } else { 1.0 };
        let local_half = half / unit;
        let radius = local_half.length();
        let radius = if radius > 1e-9 { radius } else { 0.5 };
        let dist = radius / (0.5 * settings.fov_deg.to_radians()).sin();
        let eye = dir * dist;
        let mut cam =
            Camera { origin, unit, eye, right, up, fwd, scale: 1.0, center: (w * 0.5, h * 0.5), offset: (0.0, 0.0) };
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..8 {
            let p = DVec3::new(
                if k & 1 == 0 { bounds.min.x } else { bounds.max.x },
                if k & 2 == 0 { bounds.min.y } else { bounds.max.y },
                if k & 4 == 0 { bounds.min.z } else { bounds.max.z },
            );
            let (x, y, _) = cam.view(p);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let margin = 0.06;
        let sx = if x1 - x0 > 1e-12 { w * (1.0 - 2.0 * margin) / (x1 - x0) } else { f64::INFINITY };
        let sy = if y1 - y0 > 1e-12 { h * (1.0 - 2.0 * margin) / (y1 - y0) } else { f64::INFINITY };
        let s = sx.min(sy);
        cam.scale = if s.is_finite() { s } else { 0.4 * w.min(h) / (radius / dist) };
        cam.offset = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        cam
    }

    /// Normalised view coordinates `(x/z, y/z, z)`, z along the view direction.
    fn view(&self, p: DVec3) -> (f64, f64, f64) {
        let d = (p - self.origin) / self.unit - self.eye;
        let z = d.dot(self.fwd).max(1e-12);
        (d.dot(self.right) / z, d.dot(self.up) / z, z)
    }

    /// Pixel coordinates (y down) and depth.
    fn project(&self, p: DVec3) -> (f64, f64, f64) {
        let (x, y, z) = self.view(p);
        (self.center.0 + (x - self.offset.0) * self.scale, self.center.1 - (y - self.offset.1) * self.scale, z)
    }

    /// World length of one pixel at depth `z`.
    fn pixel_size(&self, z: f64) -> f64 {
        z / self.scale
    }
}

/// Supersampled colour + depth buffers of one panel.
struct Target {
    w: usize,
    h: usize,
    color: Vec<[f64; 3]>,
    depth: Vec<f64>,
}

impl Target {
    fn plot(&mut self, x: usize, y: usize, z: f64, c: [f64; 3]) {
        let i = y * self.w + x;
        if z < self.depth[i] {
            self.depth[i] = z;
            self.color[i] = c;
        }
    }
}

/// Lighting shared by every primitive.
struct Light {
    key: DVec3,
    view: DVec3,
    half: DVec3,
}

impl Light {
    fn new(cam: &Camera) -> Light {
        let key = (-0.35 * cam.right + 0.6 * cam.up - 0.72 * cam.fwd).normalize();
        let view = -cam.fwd;
        Light { key, view, half: (key + view).normalize() }
    }

    /// Shaded colour of a surface point with unit normal `n` facing the camera.
    fn shade(&self, base: [f64; 3], n: DVec3) -> [f64; 3] {
        let ambient = 0.3;
        let diffuse = n.dot(self.key).max(0.0);
        let spec = 0.12 * 255.0 * n.dot(self.half).max(0.0).powi(24);
        base.map(|b| (b * (ambient + (1.0 - ambient) * diffuse) + spec).min(255.0))
    }
}

fn to_f64(c: [u8; 3]) -> [f64; 3] {
    c.map(f64::from)
}

fn render_tile(
    settings: &RenderSettings,
    panel: &Panel<'_>,
    bounds: &Bounds,
    crange: (f64, f64),
    pw: u32,
    ph: u32,
    (y_offset, image_h): (u32, u32),
) -> RgbImage {
    let ss = settings.supersample as usize;
    let (w, h) = (pw as usize * ss, ph as usize * ss);
    let mut t = Target { w, h, color: vec![[0.0; 3]; w * h], depth: vec![f64::INFINITY; w * h] };
    let cam = Camera::frame(settings, bounds, w as f64, h as f64);
    let light = Light::new(&cam);
    let state = panel.state;
    let colors: Option<Vec<[f64; 3]>> =
        panel.scalars.map(|s| s.iter().map(|&v| viridis((v - crange.0) / (crange.1 - crange.0))).collect());
    let proj: Vec<(f64, f64, f64)> = state.iter().map(|p| cam.project(*p)).collect();

    if let Topology::Grid { .. } = panel.topology {
        let normals = vertex_normals(state, panel.topology);
        let wire_px = if settings.wireframe { 6.0 * ss as f64 } else { f64::INFINITY };
        for (k, tri) in triangles(panel.topology).iter().enumerate() {
            // Which vertex lies opposite the cell diagonal a–d: c (index 1) in the first
            // triangle of a cell, b (index 2) in the second.
            let diag_opposite = if k % 2 == 0 { 1 } else { 2 };
            raster_triangle(&mut t, settings, &light, tri, &proj, &normals, colors.as_deref(), diag_opposite, wire_px);
        }
    }
    let min_side = f64::from(pw.min(ph));
    let dot_r = settings.point_radius_px.unwrap_or_else(|| (min_side * 0.012).clamp(2.0, 10.0)) * ss as f64;
    let base_line = to_f64(settings.line_color);
    let color_of = |i: usize| colors.as_ref().map_or(base_line, |c| c[i]);
    let segs = segments(panel.topology);
    for [i, j] in &segs {
        let (i, j) = (*i as usize, *j as usize);
        let (a, b) = (proj[i], proj[j]);
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let steps = (len / (0.5 * ss as f64)).ceil().max(1.0) as usize;
        let (ci, cj) = (color_of(i), color_of(j));
        for s in 0..=steps {
            let f = s as f64 / steps as f64;
            let p = (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f, a.2 + (b.2 - a.2) * f);
            let c = std::array::from_fn(|k| ci[k] + (cj[k] - ci[k]) * f);
            stamp_sphere(&mut t, &cam, &light, p, 0.45 * dot_r, c);
        }
    }
    if !matches!(panel.topology, Topology::Grid { .. }) {
        for (i, p) in proj.iter().enumerate() {
            stamp_sphere(&mut t, &cam, &light, *p, dot_r, color_of(i));
        }
    }
    downsample(&t, ss, pw, ph, (y_offset, image_h))
}

#[allow(clippy::too_many_arguments)]
fn raster_triangle(
    t: &mut Target,
    settings: &RenderSettings,
    light: &Light,
    tri: &[u32; 3],
    proj: &[(f64, f64, f64)],
    normals: &[DVec3],
    colors: Option<&[[f64; 3]]>,
    diag_opposite: usize,
    wire_px: f64,
) {
    let idx = tri.map(|i| i as usize);
    let v = idx.map(|i| proj[i]);
    let edge =
        |a: (f64, f64, f64), b: (f64, f64, f64), px: f64, py: f64| (b.0 - a.0) * (py - a.1) - (b.1 - a.1) * (px - a.0);
    let area = edge(v[0], v[1], v[2].0, v[2].1);
    if area.abs() < 1e-12 {
        return;
    }
    // Screen y points down, so a counter-clockwise (front) face has negative area.
    let front = area < 0.0;
    let sign = if front { 1.0 } else { -1.0 };
    let base_side = to_f64(if front { settings.front_color } else { settings.back_color });
    let base: [[f64; 3]; 3] = match colors {
        Some(c) => idx.map(|i| if front { c[i] } else { c[i].map(|x| x * 0.85) }),
        None => [base_side; 3],
    };
    // Screen length of the edge opposite each vertex, for the grid lines.
    let opp_len: [f64; 3] = std::array::from_fn(|k| {
        let (a, b) = (v[(k + 1) % 3], v[(k + 2) % 3]);
        ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt()
    });
    // Grid lines only where both grid edges of the triangle are long enough to read.
    let grid_edges_long = (0..3).filter(|&k| k != diag_opposite).all(|k| opp_len[k] >= wire_px);
    let draw_wire: [bool; 3] = std::array::from_fn(|k| k != diag_opposite && grid_edges_long);
    let line_half = 0.6 * settings.supersample as f64;

    let xmin = v.iter().map(|p| p.0).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
    let xmax = v.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max).ceil().min(t.w as f64 - 1.0);
    let ymin = v.iter().map(|p| p.1).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
    let ymax = v.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max).ceil().min(t.h as f64 - 1.0);
    if xmax < 0.0 || ymax < 0.0 {
        return;
    }
    let (xmax, ymax) = (xmax as usize, ymax as usize);
    let n = idx.map(|i| normals[i] * sign);
    let iz = v.map(|p| 1.0 / p.2);
    for y in ymin..=ymax {
        let py = y as f64 + 0.5;
        for x in xmin..=xmax {
            let px = x as f64 + 0.5;
            let w = [edge(v[1], v[2], px, py), edge(v[2], v[0], px, py), edge(v[0], v[1], px, py)];
            let inside = if area > 0.0 { w.iter().all(|&e| e >= 0.0) } else { w.iter().all(|&e| e <= 0.0) };
            if !inside {
                continue;
            }
            let l = w.map(|e| e / area);
            let pz = l[0] * iz[0] + l[1] * iz[1] + l[2] * iz[2];
            let depth = 1.0 / pz;
            let i = y * t.w + x;
            if depth >= t.depth[i] {
                continue;
            }
            let pc = [l[0] * iz[0] / pz, l[1] * iz[1] / pz, l[2] * iz[2] / pz];
            let nn = (n[0] * pc[0] + n[1] * pc[1] + n[2] * pc[2]).try_normalize().unwrap_or(light.view);
            let b: [f64; 3] = std::array::from_fn(|k| base[0][k] * pc[0] + base[1][k] * pc[1] + base[2][k] * pc[2]);
            let mut c = light.shade(b, nn);
            let near_line = (0..3).any(|k| draw_wire[k] && w[k].abs() / opp_len[k] < line_half);
            if near_line {
                c = c.map(|x| x * 0.72);
            }
            t.depth[i] = depth;
            t.color[i] = c;
        }
    }
}

/// A shaded sphere impostor of pixel radius `r` centred at projected `p`.
fn stamp_sphere(t: &mut Target, cam: &Camera, light: &Light, p: (f64, f64, f64), r: f64, base: [f64; 3]) {
    let x0 = (p.0 - r).floor().max(0.0) as usize;
    let y0 = (p.1 - r).floor().max(0.0) as usize;
    let x1 = (p.0 + r).ceil().min(t.w as f64 - 1.0);
    let y1 = (p.1 + r).ceil().min(t.h as f64 - 1.0);
    if x1 < 0.0 || y1 < 0.0 {
        return;
    }
    let world_r = r * cam.pixel_size(p.2);
    for y in y0..=y1 as usize {
        for x in x0..=x1 as usize {
            let dx = (x as f64 + 0.5 - p.0) / r;
            let dy = (y as f64 + 0.5 - p.1) / r;
            let d2 = dx * dx + dy * dy;
            if d2 > 1.0 {
                continue;
            }
            let nz = (1.0 - d2).sqrt();
            let n = (dx * cam.right - dy * cam.up + nz * light.view).normalize();
            t.plot(x, y, p.2 - nz * world_r, light.shade(base, n));
        }
    }
}

fn downsample(t: &Target, ss: usize, pw: u32, ph: u32, (y_offset, image_h): (u32, u32)) -> RgbImage {
    let inv = 1.0 / (ss * ss) as f64;
    let mut out = RgbImage::new(pw, ph);
    for (x, y, px) in out.enumerate_pixels_mut() {
        let mut acc = [0.0; 3];
        let (x, y) = (x as usize, y as usize);
        for sy in 0..ss {
            for sx in 0..ss {
                let i = (y * ss + sy) * t.w + x * ss + sx;
                // Empty samples show the image's background gradient.
                let c = if t.depth[i].is_finite() {
                    t.color[i]
                } else {
                    let row = f64::from(y_offset) + (y * ss + sy) as f64 / ss as f64;
                    to_f64(background(row / f64::from(image_h.max(2) - 1)))
                };
                for k in 0..3 {
                    acc[k] += c[k];
                }
            }
        }
        px.0 = acc.map(|a| (a * inv).round().clamp(0.0, 255.0) as u8);
    }
    out
}

/// A short label for a colour-bar value, with `span` (max − min) setting the precision.
#[must_use]
pub fn format_tick(v: f64, span: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if (1e-2..1e4).contains(&a) {
        let digits = (2.0 - span.abs().max(1e-300).log10().floor()).clamp(0.0, 6.0) as usize;
        format!("{v:.digits$}")
    } else {
        format!("{v:.2e}")
    }
}

#[allow(clippy::too_many_arguments)]
fn draw_text_overlay(
    img: &mut RgbImage,
    settings: &RenderSettings,
    panels: &[Panel<'_>],
    fs: f64,
    title_h: u32,
    pw: u32,
    bar_w: u32,
    crange: (f64, f64),
) -> Result<()> {
    use plotters::prelude::*;
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    super::font::register();
    let (w, h) = img.dimensions();
    let any_scalars = panels.iter().any(|p| p.scalars.is_some());
    // The colour bar gradient is drawn straight into the image.
    // Clipped to the image: on a small picture the bar's margins can reach past its edges.
    let bar_x0 = (w - bar_w + (fs * 0.6) as u32).min(w);
    let bar_x1 = (bar_x0 + fs as u32).min(w);
    let bar_y0 = (title_h + (fs * 2.6) as u32).min(h);
    let bar_y1 = h.saturating_sub((fs * 1.2) as u32).max(bar_y0 + 2).min(h);
    if any_scalars {
        for y in bar_y0..bar_y1 {
            let t = f64::from(bar_y1 - 1 - y) / f64::from((bar_y1 - bar_y0).max(2) - 1);
            let c = viridis(t).map(|x| x.round() as u8);
            for x in bar_x0..bar_x1 {
                img.put_pixel(x, y, image::Rgb(c));
            }
        }
    }
    let mut raw = std::mem::take(img).into_raw();
    let res: std::result::Result<(), String> = (|| {
        let root = BitMapBackend::with_buffer(&mut raw, (w, h)).into_drawing_area();
        let ink = RGBColor(30, 34, 44);
        let font = |size: f64| ("sans-serif", size).into_font().color(&ink);
        for (k, p) in panels.iter().enumerate() {
            if !p.title.is_empty() {
                let x = (k as u32 * pw + pw / 2) as i32;
                let style = font(fs).pos(Pos::new(HPos::Center, VPos::Center));
                root.draw(&Text::new(p.title.to_string(), (x, (title_h / 2) as i32), style))
                    .map_err(|e| e.to_string())?;
            }
        }
        if any_scalars {
            let small = fs * 0.8;
            let label_style = font(small).pos(Pos::new(HPos::Left, VPos::Top));
            let lx = (w - bar_w + (fs * 0.4) as u32) as i32;
            root.draw(&Text::new(settings.color_label.clone(), (lx, (title_h as f64 + fs * 0.9) as i32), label_style))
                .map_err(|e| e.to_string())?;
            let span = crange.1 - crange.0;
            let tick_x = (bar_x1 + (fs * 0.6) as u32) as i32;
            for k in 0..=4 {
                let f = f64::from(k) / 4.0;
                let v = crange.0 + span * f;
                let y = bar_y1 as f64 - 1.0 - f * f64::from(bar_y1 - bar_y0 - 1);
                let style = font(small).pos(Pos::new(HPos::Left, VPos::Center));
                root.draw(&Text::new(format_tick(v, span), (tick_x, y as i32), style)).map_err(|e| e.to_string())?;
                root.draw(&PathElement::new(
                    vec![(bar_x1 as i32, y as i32), (bar_x1 as i32 + (fs * 0.3) as i32, y as i32)],
                    ink,
                ))
                .map_err(|e| e.to_string())?;
            }
        }
        root.present().map_err(|e| e.to_string())?;
        Ok(())
    })();
    res.map_err(|e| Error::Export(format!("drawing text: {e}")))?;
    *img = RgbImage::from_raw(w, h, raw).expect("buffer keeps its size");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks() {
        assert_eq!(format_tick(0.0, 1e-15), "0");
        assert_eq!(format_tick(0.5, 1.0), "0.50");
        assert_eq!(format_tick(12.0, 100.0), "12");
        assert_eq!(format_tick(1.5e-5, 1e-5), "1.50e-5");
    }

    #[test]
    fn camera_centres_the_box() {
        let s = RenderSettings::default();
        let b = Bounds { min: DVec3::new(-1.0, -2.0, -0.5), max: DVec3::new(3.0, 1.0, 0.5) };
        let cam = Camera::frame(&s, &b, 400.0, 300.0);
        let (x, y, _) = cam.project(b.center());
        // The centre of the box projects near (not exactly at, by perspective) the middle.
        assert!((x - 200.0).abs() < 40.0 && (y - 150.0).abs() < 40.0, "{x} {y}");
        for k in 0..8 {
            let p = DVec3::new(
                if k & 1 == 0 { b.min.x } else { b.max.x },
                if k & 2 == 0 { b.min.y } else { b.max.y },
                if k & 4 == 0 { b.min.z } else { b.max.z },
            );
            let (x, y, z) = cam.project(p);
            assert!(z > 0.0 && (-1e-9..=400.0 + 1e-9).contains(&x) && (-1e-9..=300.0 + 1e-9).contains(&y));
        }
    }

    #[test]
    fn rejects_bad_settings() {
        let s = RenderSettings { elevation_deg: 90.0, ..Default::default() };
        assert!(s.validate().unwrap_err().to_string().contains("render.elevation_deg"));
        let s = RenderSettings { width: 3, ..Default::default() };
        assert!(s.validate().unwrap_err().to_string().contains("render.width"));
    }
}
