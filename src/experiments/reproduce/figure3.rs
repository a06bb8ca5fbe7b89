//! Figure 3: hanging cloths under gravity, reference beside learnt, and the per-particle
//! difference on the large mesh. Drawn with plotters as 2D (x–y) projections of the grid.

use super::report::{num, table, write_csv, write_json, Block};
use super::{plot, scene_system, train, Ctx, Figure3Config, ReproduceConfig, Section};
use crate::error::{Error, Result};
use crate::experiments::compare::{max_distance, rmse};
use crate::export::render::{render_panels, save_png, Panel, RenderSettings};
use crate::learning::LinearFit;
use crate::stepper::{Assembly, Integrator, Stepper};
use crate::system::System;
use crate::{Simulation, Trajectory};
use glam::DVec3;

/// One row of `figure3.csv`: a method's final frame on the hanging cloth at one `k`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    /// Spring stiffness (and the stiffness the learnt spring was trained on), N/m.
    pub k: f64,
    /// `msm` (the reference), `averaged` or `superposed`, as in the tables' files.
    pub method: String,
    /// How far the centre particle of the lowest row has dropped, m (`None`: diverged).
    pub sag: Option<f64>,
    /// RMSE of the final positions against the reference's, m (0 for the reference).
    pub rmse_to_reference: Option<f64>,
    /// Largest distance of a final position to the reference's, m.
    pub max_distance_to_reference: Option<f64>,
    /// The step the run diverged at (1-based), if it did.
    pub diverged_at_step: Option<u64>,
}

impl Row {
    /// The row of `method` at `k`, from its final state `run` and the reference's.
    fn of(sys: &System, k: f64, method: &str, run: &FinalState, reference: &FinalState) -> Self {
        let (sag, diverged_at_step) = match run {
            Ok(x) => (Some(sag(sys, x)), None),
            Err(s) => (None, Some(s + 1)),
        };
        let (rmse_to_reference, max_distance_to_reference) = match (reference, run) {
            (Ok(a), Ok(b)) => (Some(rmse(a, b)), Some(max_distance(a, b))),
            _ => (None, None),
        };
        Row { k, method: method.into(), sag, rmse_to_reference, max_distance_to_reference, diverged_at_step }
    }

    /// The row's CSV fields (empty where a value is `None`).
    fn csv(&self) -> Vec<String> {
        let opt = |v: Option<f64>| v.map_or_else(String::new, |v| format!("{v}"));
        vec![
            format!("{}", self.k),
            self.method.clone(),
            opt(self.sag),
            opt(self.rmse_to_reference),
            opt(self.max_distance_to_reference),
            self.diverged_at_step.map_or_else(String::new, |s| s.to_string()),
        ]
    }
}

/// Final positions after some steps, or the step it diverged at (0-based).
pub(crate) type FinalState = std::result::Result<Vec<DVec3>, u64>;

/// Final positions after `steps`, or the step it diverged at.
fn final_state(
    sys: &System,
    stepper: Box<dyn Stepper>,
    dt: f64,
    steps: u64,
) -> Result<std::result::Result<Vec<DVec3>, u64>> {
    let mut sim = Simulation::new(sys.clone(), stepper, dt)?;
    match sim.run(steps) {
        Ok(()) => Ok(Ok(sim.system.particles.position.clone())),
        Err(Error::Diverged(d)) => Ok(Err(d.step)),
        Err(e) => Err(e),
    }
}

fn segments(sys: &System, x: &[DVec3]) -> Vec<((f64, f64), (f64, f64))> {
    (0..sys.springs.len())
        .map(|s| {
            let (i, j) = (sys.springs.i[s] as usize, sys.springs.j[s] as usize);
            ((x[i].x, x[i].y), (x[j].x, x[j].y))
        })
        .collect()
}

fn bounds(states: &[&[DVec3]]) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for s in states {
        for p in *s {
            x0 = x0.min(p.x);
            x1 = x1.max(p.x);
            y0 = y0.min(p.y);
            y1 = y1.max(p.y);
        }
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1e-9);
    (x0 - pad, x1 + pad, y0 - pad, y1 + pad)
}

fn sag(sys: &System, x: &[DVec3]) -> f64 {
    if let crate::system::Topology::Grid { width, height } = sys.topology {
        let p = (height - 1) * width + width / 2;
        sys.particles.position[p].y - x[p].y
    } else {
        0.0
    }
}

/// The hanging cloth at one stiffness: its final states under each stepper.
pub(crate) struct Cloth {
    /// Spring stiffness, N/m.
    pub k: f64,
    /// The cloth at rest.
    pub sys: System,
    /// The reference's final state.
    pub reference: FinalState,
    /// The averaged learnt cloth's final state.
    pub averaged: FinalState,
    /// The superposed learnt cloth's final state.
    pub superposed: FinalState,
}

/// The large mesh: final states, and the animated runs of the reference and the averaged cloth.
pub(crate) struct Large {
    /// The cloth at rest, at the large mesh's stiffness.
    pub cloth: Cloth,
    /// The animated runs, reference and averaged (`None`: no animation, or a run diverged).
    pub animation: Option<(Trajectory, Trajectory)>,
}

/// Everything Figure 3 computes.
pub(crate) struct Results {
    /// One hanging cloth per stiffness.
    pub cloths: Vec<Cloth>,
    /// The rows of `figure3.csv`.
    pub rows: Vec<Row>,
    /// The large mesh.
    pub large: Large,
}

/// Runs the hanging cloths, the large mesh and its animation.
pub(crate) fn compute(ctx: &mut Ctx<'_, '_>) -> Result<Results> {
    let cfg = ctx.cfg;
    let f3 = &cfg.figure3;
    let (dt, c) = (cfg.dt, f3.damping);
    let scene = cfg.cloth.scene.as_str();
    let fits = train(cfg, &f3.stiffness, dt, c)?;
    let total = f3.stiffness.len() as u64 + 1;
    let mut cloths = Vec::new();
    let mut rows = Vec::new();
    for (i, (&k, fit)) in f3.stiffness.iter().zip(&fits).enumerate() {
        let sys = scene_system(scene, k, c)?;
        let cloth = hang(ctx, sys, k, fit.clone())?;
        for (method, run) in
            [("msm", &cloth.reference), ("averaged", &cloth.averaged), ("superposed", &cloth.superposed)]
        {
            rows.push(Row::of(&cloth.sys, k, method, run, &cloth.reference));
        }
        cloths.push(cloth);
        ctx.tick("figure3", i as u64 + 1, total);
    }
    let k = f3.large_stiffness;
    let big_fit = train(cfg, &[k], dt, c)?.remove(0);
    let sys = scene_system(&f3.large_scene, k, c)?;
    let cloth = hang(ctx, sys, k, big_fit.clone())?;
    ctx.tick("figure3", total, total);
    let animation = animate(ctx, &cloth.sys, &big_fit, dt)?;
    Ok(Results { cloths, rows, large: Large { cloth, animation } })
}

/// The final states of `sys` under the reference and both assemblies of `fit`.
fn hang(ctx: &Ctx<'_, '_>, sys: System, k: f64, fit: LinearFit) -> Result<Cloth> {
    let (dt, steps) = (ctx.cfg.dt, ctx.cfg.figure3.steps);
    let reference = final_state(&sys, Integrator::SEMI_IMPLICIT_EULER.stepper(), dt, steps)?;
    let averaged = final_state(&sys, Assembly::AVERAGED.stepper(fit.clone()), dt, steps)?;
    let superposed = final_state(&sys, Assembly::SUPERPOSED.stepper(fit), dt, steps)?;
    Ok(Cloth { k, sys, reference, averaged, superposed })
}

/// The large mesh run, reference and averaged, for the animation (`None` when
/// `animation_frames` is 0 or a run diverges).
fn animate(ctx: &Ctx<'_, '_>, sys: &System, model: &LinearFit, dt: f64) -> Result<Option<(Trajectory, Trajectory)>> {
    let f3 = &ctx.cfg.figure3;
    let frames = f3.animation_frames;
    if frames == 0 {
        return Ok(None);
    }
    let run = crate::experiments::compare::compare(
        sys,
        Integrator::SEMI_IMPLICIT_EULER.stepper(),
        Assembly::AVERAGED.stepper(model.clone()),
        dt,
        frames,
        animation_substeps(f3),
        |_| {},
    );
    match run {
        Ok((_, reference, averaged)) => Ok(Some((reference, averaged))),
        Err(Error::Diverged(_)) => Ok(None),
        Err(e) => Err(e),
    }
}

/// Steps between two frames of the animation.
fn animation_substeps(f3: &Figure3Config) -> usize {
    (f3.steps as usize / f3.animation_frames).max(1)
}

/// Writes Figure 3's files and pictures and returns its section of the report.
pub(crate) fn write(ctx: &Ctx<'_, '_>, r: &Results) -> Result<Section> {
    plot_cloths(ctx, &r.cloths)?;
    let rendered = render_cloths(ctx, &r.cloths)?;
    write_csv(
        &ctx.out.join("figure3.csv"),
        &["k", "method", "sag", "rmse_to_reference", "max_distance_to_reference", "diverged_at_step"],
        &r.rows.iter().map(Row::csv).collect::<Vec<_>>(),
    )?;
    write_json(&ctx.out.join("figure3.json"), &r.rows)?;
    let mut blocks = cloth_blocks(ctx.cfg, &r.cloths);
    for (k, stem) in &rendered {
        blocks.push(Block::Png {
            stem: stem.clone(),
            caption: format!("Figure 3, k = {k}: shaded render of the final frames, reference | averaged | superposed (shared camera)."),
        });
    }
    blocks.extend(write_large(ctx, &r.large.cloth)?);
    let animated = write_animation(ctx, &r.large, &mut blocks)?;
    let mut files: Vec<String> = vec![
        "figure3.csv".into(),
        "figure3.json".into(),
        "figure3.png".into(),
        "figure3.svg".into(),
        "figure3_large.png".into(),
        "figure3_large.svg".into(),
    ];
    files.extend(rendered.iter().map(|(_, stem)| format!("{stem}.png")));
    files.push("figure3_large_render.png".into());
    files.extend(animated);
    Ok(Section { title: "Figure 3".into(), blocks, files })
}

/// `figure3.png/.svg`: the final frames, reference | averaged | superposed, one row per k,
/// on shared axes.
fn plot_cloths(ctx: &Ctx<'_, '_>, cloths: &[Cloth]) -> Result<()> {
    let finals: Vec<&[DVec3]> = cloths
        .iter()
        .flat_map(|cl| [&cl.reference, &cl.averaged, &cl.superposed])
        .filter_map(|r| r.as_ref().ok().map(Vec::as_slice))
        .collect();
    let bb = bounds(&finals);
    let mut charts = Vec::new();
    for Cloth { k, sys, reference: a, averaged: b, superposed: cc } in cloths {
        for (name, r) in [("reference MSM", a), ("learnt, averaged", b), ("learnt, superposed", cc)] {
            let (segs, pts, title) = match r {
                Ok(x) => (segments(sys, x), x.iter().map(|p| (p.x, p.y)).collect(), format!("k = {k}: {name}")),
                Err(s) => (vec![], vec![], format!("k = {k}: {name} (diverged at step {})", s + 1)),
            };
            charts.push(plot::MeshChart {
                title,
                segments: segs,
                points: pts,
                values: None,
                value_label: String::new(),
                bounds: bb,
                value_max: 1.0,
            });
        }
    }
    let rows_n = cloths.len() as u32;
    plot::save(&plot::Panels { charts, cols: 3 }, ctx.out, "figure3", (3 * 300, 300 * rows_n))
}

/// Shaded renders (src/export/render.rs): reference | averaged | superposed per k, for the
/// stiffnesses where no run diverged. Returns `(k, file stem)` of each.
fn render_cloths(ctx: &Ctx<'_, '_>, cloths: &[Cloth]) -> Result<Vec<(f64, String)>> {
    let mut rendered = Vec::new();
    for Cloth { k, sys, reference: a, averaged: b, superposed: cc } in cloths {
        if let (Ok(a), Ok(b), Ok(cc)) = (a, b, cc) {
            let settings = RenderSettings { width: 1200, height: 420, ..RenderSettings::default() };
            let topo = sys.topology;
            let panels: Vec<Panel<'_>> = [("reference MSM", a), ("learnt, averaged", b), ("learnt, superposed", cc)]
                .into_iter()
                .map(|(title, state)| Panel { title, state: state.as_slice(), topology: &topo, scalars: None })
                .collect();
            let img = render_panels(&settings, &panels)?;
            let stem = format!("figure3_render_k{k}");
            save_png(&ctx.out.join(format!("{stem}.png")), &img)?;
            rendered.push((*k, stem));
        }
    }
    Ok(rendered)
}

/// One line of the report's table.
fn md_row(cl: &Cloth) -> Vec<String> {
    let cell = |r: &FinalState| match r {
        Ok(x) => num(sag(&cl.sys, x), 5),
        Err(s) => format!("diverged at step {}", s + 1),
    };
    let cmp = |r: &FinalState| match (&cl.reference, r) {
        (Ok(a), Ok(b)) => (format!("{:.3e}", rmse(a, b)), format!("{:.3e}", max_distance(a, b))),
        _ => ("–".into(), "–".into()),
    };
    let (ra, ma) = cmp(&cl.averaged);
    let (rs, ms) = cmp(&cl.superposed);
    vec![num(cl.k, 4), cell(&cl.reference), cell(&cl.averaged), cell(&cl.superposed), ra, ma, rs, ms]
}

/// The section's opening: the setting, the final frames and the table.
fn cloth_blocks(cfg: &ReproduceConfig, cloths: &[Cloth]) -> Vec<Block> {
    let f3 = &cfg.figure3;
    let (dt, c) = (cfg.dt, f3.damping);
    let scene = cfg.cloth.scene.as_str();
    vec![
        Block::Heading("Figure 3: hanging cloths".into()),
        Block::Para(format!(
            "`{scene}` under gravity (−9.8 m/s²), top row pinned, c = {c} N·s/m (the hanging runs need damping to \
             come to rest; the springs are trained at this damping), {} steps of Δt = {dt} s ({} s). Left: the \
             reference; middle: the paper's averaged learnt cloth; right: the superposed learnt cloth. All panels \
             share the same axes (m).",
            f3.steps,
            num(f3.steps as f64 * dt, 3)
        )),
        Block::Image {
            stem: "figure3".into(),
            caption: "Figure 3: final frames, reference | averaged | superposed, one row per k.".into(),
        },
        table(
            &[
                "k",
                "sag ref (m)",
                "sag averaged (m)",
                "sag superposed (m)",
                "RMSE avg (m)",
                "max dist avg (m)",
                "RMSE sup (m)",
                "max dist sup (m)",
            ],
            cloths.iter().map(md_row).collect(),
        ),
        Block::Para(
            "Sag = how far the centre particle of the lowest row has dropped. Under gravity every free particle is \
             loaded, so the averaged cloth's interior (valence 8) also carries n-times larger effective loads and it \
             hangs much lower than the reference: the softening of Table 3 seen directly. The superposed cloth \
             coincides with the reference."
                .into(),
        ),
    ]
}

/// The large mesh's pictures: the shaded render and the per-particle distance panels, and
/// their blocks with the distances in words.
fn write_large(ctx: &Ctx<'_, '_>, large: &Cloth) -> Result<Vec<Block>> {
    let f3 = &ctx.cfg.figure3;
    let Cloth { k, sys, reference, averaged, .. } = large;
    let mut blocks = Vec::new();
    let (big_text, big_charts) = distance_charts(f3, large);
    if let (Ok(xr), Ok(xa)) = (reference, averaged) {
        let d: Vec<f64> = xr.iter().zip(xa).map(|(a, b)| a.distance(*b)).collect();
        let vmax = d.iter().copied().fold(0.0, f64::max).max(1e-12);
        let settings = RenderSettings {
            width: 1100,
            height: 520,
            color_range: Some((0.0, vmax)),
            color_label: "distance (m)".into(),
            ..RenderSettings::default()
        };
        let topo = sys.topology;
        let zeros = vec![0.0; xr.len()];
        let img = render_panels(
            &settings,
            &[
                Panel { title: "reference MSM", state: xr, topology: &topo, scalars: Some(&zeros) },
                Panel {
                    title: "learnt, averaged (colour = distance to reference)",
                    state: xa,
                    topology: &topo,
                    scalars: Some(&d),
                },
            ],
        )?;
        save_png(&ctx.out.join("figure3_large_render.png"), &img)?;
        blocks.push(Block::Png {
            stem: "figure3_large_render".into(),
            caption: format!(
                "Figure 3e, shaded: `{}` at k = {k}, reference (left) and averaged learnt cloth coloured by the per-particle distance to the reference (right).",
                f3.large_scene
            ),
        });
    }
    if !big_charts.is_empty() {
        let n = big_charts.len() as u32;
        plot::save(&plot::Panels { charts: big_charts, cols: 2 }, ctx.out, "figure3_large", (560 * n, 520))?;
        blocks.push(Block::Image {
            stem: "figure3_large".into(),
            caption: format!(
                "Figure 3e: `{}` at k = {k}, final frame of the learnt cloth coloured by the per-particle distance to \
                 the reference's final frame (same colour scale in both panels).",
                f3.large_scene
            ),
        });
    }
    blocks.push(Block::Para(big_text));
    Ok(blocks)
}

/// The learnt cloths of the large mesh against the reference: the distances in words, and
/// one panel per learnt cloth coloured by the per-particle distance (none when the
/// reference diverged).
fn distance_charts(f3: &Figure3Config, large: &Cloth) -> (String, Vec<plot::MeshChart>) {
    let Cloth { sys, reference, averaged, superposed, .. } = large;
    let mut big_text = String::new();
    let mut big_charts = Vec::new();
    if let Ok(xr) = reference {
        let learnt: Vec<(&str, &FinalState)> = vec![("averaged", averaged), ("superposed", superposed)];
        let dists: Vec<Option<Vec<f64>>> = learnt
            .iter()
            .map(|(_, r)| r.as_ref().ok().map(|x| xr.iter().zip(x).map(|(a, b)| a.distance(*b)).collect()))
            .collect();
        let vmax = dists.iter().flatten().flatten().copied().fold(0.0, f64::max);
        for ((name, r), d) in learnt.iter().zip(&dists) {
            match (r, d) {
                (Ok(x), Some(d)) => {
                    let m = d.iter().copied().fold(0.0, f64::max);
                    big_text.push_str(&format!(
                        "{name}: max distance {m:.3e} m, RMSE {:.3e} m, bottom-centre sag {} m (reference {} m). ",
                        rmse(xr, x),
                        num(sag(sys, x), 5),
                        num(sag(sys, xr), 5)
                    ));
                    let bb = bounds(&[xr.as_slice(), x.as_slice()]);
                    big_charts.push(plot::MeshChart {
                        title: format!("{}: learnt {name}, colour = |x_learnt − x_ref|", f3.large_scene),
                        segments: segments(sys, x),
                        points: x.iter().map(|p| (p.x, p.y)).collect(),
                        values: Some(d.clone()),
                        value_label: "distance (m)".into(),
                        bounds: bb,
                        value_max: vmax,
                    });
                }
                (Err(s), _) => big_text.push_str(&format!("{name}: diverged at step {}. ", s + 1)),
                _ => {}
            }
        }
    }
    (big_text, big_charts)
}

/// The large mesh animated, reference | averaged: a GIF coloured by the distance between the
/// runs and the 3D viewer, both embedded in the report. Returns the files written (none
/// without an animation).
fn write_animation(ctx: &Ctx<'_, '_>, large: &Large, blocks: &mut Vec<Block>) -> Result<Vec<String>> {
    let Some((reference, averaged)) = &large.animation else {
        return Ok(vec![]);
    };
    let f3 = &ctx.cfg.figure3;
    let (frames, substeps) = (f3.animation_frames, animation_substeps(f3));
    let runs = [("reference MSM", reference), ("learnt, averaged", averaged)];
    let render = RenderSettings { width: 900, height: 420, ..RenderSettings::default() };
    let anim = crate::export::gif::AnimationSettings { fps: 15.0, max_frames: frames + 1 };
    let gif = crate::export::gif::render_gif(
        &render,
        &anim,
        &runs,
        crate::export::scalars::ColorBy::Distance,
        &mut |_, _| {},
    )?;
    crate::io::write_bytes_atomic(&ctx.out.join("figure3_animation.gif"), &gif)?;
    let viewer = crate::export::viewer::ViewerSettings {
        title: format!("{}: reference vs averaged learnt cloth", f3.large_scene),
        fps: 15.0,
        max_frames: frames + 1,
    };
    crate::export::viewer::write_html(&ctx.out.join("figure3_viewer.html"), &viewer, &runs)?;
    let time = substeps as f64 * frames as f64 * ctx.cfg.dt;
    blocks.push(Block::Gif {
        file: "figure3_animation.gif".into(),
        caption: format!(
            "`{}` falling under gravity for {} s, reference (left) and the paper's averaged learnt cloth (right), \
             coloured by the per-particle distance between the two runs.",
            f3.large_scene,
            num(time, 3)
        ),
    });
    blocks.push(Block::Viewer {
        file: "figure3_viewer.html".into(),
        caption: "the same two runs in 3D (drag to rotate, wheel to zoom, scrubber to pick a frame).".into(),
    });
    Ok(vec!["figure3_animation.gif".into(), "figure3_viewer.html".into()])
}
