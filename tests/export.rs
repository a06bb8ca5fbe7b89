//! The exporters' files decode back and hold what they claim: PNG, GIF, OBJ, GLB, HTML.
#![cfg(feature = "cli")]

use glam::DVec3;
use regcloth::export::gif::{render_gif, sample_frames, AnimationSettings};
use regcloth::export::glb::glb_bytes;
use regcloth::export::obj::write_obj_sequence;
use regcloth::export::render::{render_png, render_side_by_side, Panel, RenderSettings};
use regcloth::export::scalars::{distance, ColorBy};
use regcloth::export::viewer::{html, ViewerSettings};
use regcloth::stepper::Integrator;
use regcloth::{scene, Simulation, Topology, Trajectory};
use std::collections::HashSet;

/// A short run of the paper's 5×5 cloth (frame_dt = 0.1 s).
fn cloth_run(integrator: Integrator, frames: usize) -> Trajectory {
    let spec = scene::load("paper-cloth-5").unwrap();
    let mut sim = Simulation::new(spec.build().unwrap(), integrator.stepper(), spec.dt).unwrap();
    sim.record(frames, spec.substeps, |_| {}).unwrap()
}

fn rope_run(frames: usize) -> Trajectory {
    let spec = scene::load("rope-5").unwrap();
    let mut sim = Simulation::new(spec.build().unwrap(), Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt).unwrap();
    // Start the rope sideways so that it swings.
    for (i, p) in sim.system.particles.position.iter_mut().enumerate() {
        *p = DVec3::new(1.5 * i as f64, 0.0, 0.0);
    }
    sim.record(frames, spec.substeps, |_| {}).unwrap()
}

fn small() -> RenderSettings {
    RenderSettings { width: 240, height: 180, ..Default::default() }
}

fn distinct_colors(img: &image::RgbImage) -> usize {
    img.pixels().map(|p| p.0).collect::<HashSet<_>>().len()
}

#[test]
fn png_decodes_and_is_deterministic() {
    let run = cloth_run(Integrator::SEMI_IMPLICIT_EULER, 10);
    let s = RenderSettings { title: Some("cloth".into()), ..small() };
    let a = render_png(&s, run.last(), &run.topology, None).unwrap();
    let b = render_png(&s, run.last(), &run.topology, None).unwrap();
    assert_eq!(a, b, "same state, same bytes");
    let img = image::load_from_memory(&a).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (240, 180));
    assert!(distinct_colors(&img) > 100, "shaded cloth has many colours: {}", distinct_colors(&img));
    // The cloth is there: a good share of pixels is clearly blue (front face colour).
    let blue = img.pixels().filter(|p| p.0[2] as i32 - p.0[0] as i32 > 40).count();
    assert!(blue > 240 * 180 / 20, "blue pixels: {blue}");
    // A different state gives a different picture.
    let c = render_png(&s, run.frame(0), &run.topology, None).unwrap();
    assert_ne!(a, c);
}

/// Small pictures with a colour bar and a title draw inside the image (the bar's margins are
/// clipped, never drawn out of bounds), or are refused with the dimension that is too small:
/// never a panic, nor an allocation sized by an underflow.
#[test]
fn small_pictures_with_a_colour_bar_stay_inside_the_image() {
    let a = cloth_run(Integrator::SEMI_IMPLICIT_EULER, 3);
    let speed: Vec<f64> = (0..a.last().len()).map(|p| p as f64).collect();
    for (width, height) in [(16, 16), (40, 30), (64, 48), (100, 20), (20, 100), (64, 16)] {
        let s = RenderSettings {
            width,
            height,
            title: Some("t".into()),
            color_label: "speed".into(),
            ..Default::default()
        };
        let panel = Panel { title: "a", state: a.last(), topology: &a.topology, scalars: Some(&speed) };
        match regcloth::export::render::render_panels(&s, &[panel]) {
            Ok(img) => assert_eq!(img.dimensions(), (width, height)),
            Err(e) => assert!(height < 30 && e.to_string().contains("render.height"), "{width}x{height}: {e}"),
        }
    }
}

#[test]
fn side_by_side_with_colour_bar() {
    let a = cloth_run(Integrator::SEMI_IMPLICIT_EULER, 10);
    let b = cloth_run(Integrator::EXPLICIT_EULER, 10);
    let d = distance(a.last(), b.last());
    assert!(d.iter().any(|x| *x > 0.0));
    let s = RenderSettings { color_label: "distance (m)".into(), width: 400, height: 200, ..Default::default() };
    let left = Panel { title: "semi-implicit", state: a.last(), topology: &a.topology, scalars: Some(&d) };
    let right = Panel { title: "explicit", state: b.last(), topology: &b.topology, scalars: Some(&d) };
    let img = render_side_by_side(&s, left, right).unwrap();
    assert_eq!(img.dimensions(), (400, 200));
    // The colour bar column holds the viridis ends: dark purple near the bottom, yellow near
    // the top.
    let has = |pred: &dyn Fn([u8; 3]) -> bool| img.pixels().any(|p| pred(p.0));
    assert!(has(&|c| c[0] > 230 && c[1] > 210 && c[2] < 80), "yellow end of the bar");
    assert!(has(&|c| c[0] < 90 && c[1] < 20 && c[2] > 70), "purple end of the bar");
    // Wrong scalar length is an error naming the field.
    let bad = Panel { scalars: Some(&d[..3]), ..left };
    let e = render_side_by_side(&s, bad, right).unwrap_err().to_string();
    assert!(e.contains("panels[0].scalars"), "{e}");
}

#[test]
fn rope_and_points_render() {
    let rope = rope_run(5);
    let png = render_png(&small(), rope.last(), &rope.topology, None).unwrap();
    let img = image::load_from_memory(&png).unwrap().to_rgb8();
    let dark = img.pixels().filter(|p| p.0.iter().all(|c| *c < 120)).count();
    assert!(dark > 50, "rope pixels: {dark}");
    let png = render_png(&small(), rope.last(), &Topology::Points, None).unwrap();
    assert!(image::load_from_memory(&png).is_ok());
    // A mismatched topology is an error, not a panic.
    let e = render_png(&small(), rope.last(), &Topology::Grid { width: 3, height: 3 }, None).unwrap_err();
    assert!(e.to_string().contains("needs 9 particles"), "{e}");
}

#[test]
fn gif_decodes_with_every_sampled_frame() {
    let a = cloth_run(Integrator::SEMI_IMPLICIT_EULER, 12);
    let b = cloth_run(Integrator::EXPLICIT_EULER, 12);
    let anim = AnimationSettings { fps: 10.0, max_frames: 300 };
    let mut calls = Vec::new();
    let bytes = render_gif(&small(), &anim, &[("a", &a), ("b", &b)], ColorBy::Distance, &mut |d, t| calls.push((d, t)))
        .unwrap();
    let expected = sample_frames(13, a.frame_dt, 10.0, 300).len();
    assert_eq!(expected, 13);
    assert_eq!(calls.last(), Some(&(expected, expected)));
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(&bytes[..]).unwrap();
    assert_eq!((dec.width(), dec.height()), (240, 180));
    let mut n = 0;
    let mut first: Option<Vec<u8>> = None;
    let mut changed = false;
    while let Some(frame) = dec.read_next_frame().unwrap() {
        assert_eq!(frame.delay, 10, "0.1 s per recorded frame, real time");
        match &first {
            None => first = Some(frame.buffer.to_vec()),
            Some(f) => changed |= *f != frame.buffer.to_vec(),
        }
        n += 1;
    }
    assert_eq!(n, expected);
    assert!(changed, "the cloth moves");
    // Distance colouring of one run is refused.
    let e = render_gif(&small(), &anim, &[("a", &a)], ColorBy::Distance, &mut |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("needs two runs"));
}

#[test]
fn obj_sequence_counts() {
    let run = cloth_run(Integrator::SEMI_IMPLICIT_EULER, 6);
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<usize> = (0..run.frames()).collect();
    let paths = write_obj_sequence(dir.path(), &run, "cloth", &frames).unwrap();
    assert_eq!(paths.len(), 7);
    assert!(paths[0].ends_with("frame_0000.obj") && paths[6].ends_with("frame_0006.obj"));
    for (f, p) in paths.iter().enumerate() {
        let text = std::fs::read_to_string(p).unwrap();
        let count = |pre: &str| text.lines().filter(|l| l.starts_with(pre)).count();
        assert_eq!(count("v "), 25);
        assert_eq!(count("vt "), 25);
        assert_eq!(count("vn "), 25);
        assert_eq!(count("f "), 16, "4x4 quads");
        // The vertices are the frame's positions.
        let v: Vec<f64> =
            text.lines().find(|l| l.starts_with("v ")).unwrap()[2..].split(' ').map(|x| x.parse().unwrap()).collect();
        let p0 = run.frame(f)[0];
        assert_eq!(v, vec![p0.x, p0.y, p0.z]);
        // Every face index is in range.
        for l in text.lines().filter(|l| l.starts_with("f ")) {
            for corner in l[2..].split(' ') {
                let i: usize = corner.split('/').next().unwrap().parse().unwrap();
                assert!((1..=25).contains(&i));
            }
        }
    }
    let e = write_obj_sequence(dir.path(), &run, "cloth", &[99]).unwrap_err();
    assert!(e.to_string().contains("frames"));
}

#[test]
fn obj_sequences_replace_older_ones_and_fail_before_writing() {
    let run = cloth_run(Integrator::SEMI_IMPLICIT_EULER, 6);
    let dir = tempfile::tempdir().unwrap();
    let names = || {
        let mut v: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let all: Vec<usize> = (0..run.frames()).collect();
    write_obj_sequence(dir.path(), &run, "cloth", &all).unwrap();
    std::fs::write(dir.path().join("notes.txt"), "mine").unwrap();
    // A shorter sequence into the same folder: the older frames 3..=6 go, other files stay.
    write_obj_sequence(dir.path(), &run, "cloth", &[0, 2, 4]).unwrap();
    assert_eq!(names(), ["frame_0000.obj", "frame_0001.obj", "frame_0002.obj", "notes.txt"]);
    // A directory in the way of frame 3: an error naming it, and nothing written.
    std::fs::create_dir(dir.path().join("frame_0003.obj")).unwrap();
    let before: Vec<String> =
        names().iter().map(|n| std::fs::read_to_string(dir.path().join(n)).unwrap_or_default()).collect();
    let e = write_obj_sequence(dir.path(), &run, "cloth", &all).unwrap_err().to_string();
    assert!(e.contains("frame_0003.obj") && e.contains("a directory"), "{e}");
    let after: Vec<String> =
        names().iter().map(|n| std::fs::read_to_string(dir.path().join(n)).unwrap_or_default()).collect();
    assert_eq!(before, after, "nothing written");
}

fn u32_at(b: &[u8], at: usize) -> usize {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap()) as usize
}

/// Splits a GLB into its JSON and BIN chunks, checking the container.
fn parse_glb(g: &[u8]) -> (serde_json::Value, Vec<u8>) {
    assert_eq!(&g[0..4], b"glTF");
    assert_eq!(u32_at(g, 4), 2, "version");
    assert_eq!(u32_at(g, 8), g.len(), "total length");
    let jlen = u32_at(g, 12);
    assert_eq!(&g[16..20], b"JSON");
    assert_eq!(jlen % 4, 0);
    let json: serde_json::Value = serde_json::from_slice(&g[20..20 + jlen]).unwrap();
    let at = 20 + jlen;
    let blen = u32_at(g, at);
    assert_eq!(&g[at + 4..at + 8], b"BIN\0");
    assert_eq!(blen % 4, 0);
    assert_eq!(at + 8 + blen, g.len());
    (json, g[at + 8..at + 8 + blen].to_vec())
}

#[test]
fn glb_is_consistent() {
    let run = cloth_run(Integrator::SEMI_IMPLICIT_EULER, 8);
    let frames: Vec<usize> = (0..run.frames()).collect();
    let g = glb_bytes(&[("cloth", &run)], &frames, 30.0).unwrap();
    let (doc, bin) = parse_glb(&g);
    // The typed glTF parser accepts it.
    let root = gltf_json::Root::from_slice(&g[20..20 + u32_at(&g, 12)]).unwrap();
    assert_eq!(root.meshes.len(), 1);
    assert!(doc["buffers"][0]["byteLength"].as_u64().unwrap() as usize <= bin.len());
    assert_eq!(doc["buffers"][0]["byteLength"].as_u64().unwrap() as usize, bin.len());
    let views = doc["bufferViews"].as_array().unwrap();
    for v in views {
        let off = v["byteOffset"].as_u64().unwrap() as usize;
        assert_eq!(off % 4, 0);
        assert!(off + v["byteLength"].as_u64().unwrap() as usize <= bin.len());
    }
    let acc = doc["accessors"].as_array().unwrap();
    let count = |i: &serde_json::Value| acc[i.as_u64().unwrap() as usize]["count"].as_u64().unwrap() as usize;
    let floats = |i: &serde_json::Value| -> Vec<f32> {
        let a = &acc[i.as_u64().unwrap() as usize];
        let v = &views[a["bufferView"].as_u64().unwrap() as usize];
        let off = v["byteOffset"].as_u64().unwrap() as usize;
        let len = v["byteLength"].as_u64().unwrap() as usize;
        bin[off..off + len].chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect()
    };
    let prim = &doc["meshes"][0]["primitives"][0];
    assert_eq!(prim["mode"], 4);
    assert_eq!(count(&prim["attributes"]["POSITION"]), 25);
    assert_eq!(count(&prim["attributes"]["NORMAL"]), 25);
    assert_eq!(count(&prim["attributes"]["TEXCOORD_0"]), 25);
    assert_eq!(count(&prim["indices"]), 4 * 4 * 2 * 3);
    let targets = prim["targets"].as_array().unwrap();
    assert_eq!(targets.len(), frames.len() - 1, "one morph target per frame after the first");
    assert_eq!(doc["meshes"][0]["weights"].as_array().unwrap().len(), targets.len());
    assert_eq!(doc["meshes"][0]["extras"]["targetNames"].as_array().unwrap().len(), targets.len());
    // POSITION accessors carry min/max, and base + target k = recorded frame k.
    let base = floats(&prim["attributes"]["POSITION"]);
    for (k, t) in targets.iter().enumerate() {
        assert_eq!(count(&t["POSITION"]), 25);
        let a = &acc[t["POSITION"].as_u64().unwrap() as usize];
        assert!(a["min"].is_array() && a["max"].is_array());
        let d = floats(&t["POSITION"]);
        let want = run.frame(k + 1)[7];
        let got = DVec3::new((base[21] + d[21]) as f64, (base[22] + d[22]) as f64, (base[23] + d[23]) as f64);
        assert!((got - want).length() < 1e-5, "frame {}: {got} vs {want}", k + 1);
    }
    // The animation: frames keyframes, frames × targets weights, one-hot rows.
    let anim = &doc["animations"][0];
    let sampler = &anim["samplers"][0];
    assert_eq!(count(&sampler["input"]), frames.len());
    assert_eq!(count(&sampler["output"]), frames.len() * targets.len());
    assert_eq!(anim["channels"][0]["target"]["path"], "weights");
    let times = floats(&sampler["input"]);
    assert!((times[3] - 0.3).abs() < 1e-6, "simulated seconds: {times:?}");
    let w = floats(&sampler["output"]);
    assert_eq!(w[3 * targets.len() + 2], 1.0);
    assert_eq!(w.iter().sum::<f32>(), targets.len() as f32);
    assert_eq!(doc["materials"][0]["doubleSided"], true);
}

#[test]
fn glb_of_two_runs_and_a_rope() {
    let a = cloth_run(Integrator::SEMI_IMPLICIT_EULER, 4);
    let b = cloth_run(Integrator::EXPLICIT_EULER, 2);
    let g = glb_bytes(&[("ref", &a), ("learnt", &b)], &[0, 2, 4], 30.0).unwrap();
    let (doc, _) = parse_glb(&g);
    assert_eq!(doc["nodes"].as_array().unwrap().len(), 2);
    assert!(doc["nodes"][1]["translation"][0].as_f64().unwrap() > 0.0, "second run beside the first");
    assert_eq!(doc["animations"][0]["channels"].as_array().unwrap().len(), 2);
    let rope = rope_run(3);
    let (doc, _) = parse_glb(&glb_bytes(&[("rope", &rope)], &[0, 1, 2, 3], 30.0).unwrap());
    assert_eq!(doc["meshes"][0]["primitives"][0]["mode"], 1, "LINES");
    assert!(glb_bytes(&[("rope", &rope)], &[0, 9], 30.0).is_err());
}

#[test]
fn viewer_embeds_every_frame() {
    let a = cloth_run(Integrator::SEMI_IMPLICIT_EULER, 5);
    let page = html(&ViewerSettings::default(), &[("a", &a), ("b", &a)]).unwrap();
    let start = page.find("<script id=\"regcloth-data\" type=\"application/json\">").unwrap();
    let rest = &page[start..];
    let json = &rest[rest.find('>').unwrap() + 1..rest.find("</script>").unwrap()];
    let data: serde_json::Value = serde_json::from_str(json).unwrap();
    assert_eq!(data["runs"].as_array().unwrap().len(), 2);
    use base64::Engine;
    let bytes =
        base64::engine::general_purpose::STANDARD.decode(data["runs"][0]["positions"].as_str().unwrap()).unwrap();
    assert_eq!(bytes.len(), 6 * 25 * 3 * 4);
    assert!(page.contains("<canvas id=\"canvas\">") && page.contains("id=\"scrubber\""));
    assert!(!page.contains("src=\"http"), "no external scripts");
}

#[test]
fn cli_render_writes_every_output() {
    let run = cloth_run(Integrator::SEMI_IMPLICIT_EULER, 6);
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("run.csv");
    run.save_csv(&csv).unwrap();
    let out = |name: &str| dir.path().join(name);
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_regcloth"))
        .args(["render", csv.to_str().unwrap(), "--compare", csv.to_str().unwrap(), "--frame-dt", "0.1"])
        .args(["--png", out("a.png").to_str().unwrap(), "--gif", out("a.gif").to_str().unwrap()])
        .args(["--obj", out("obj").to_str().unwrap(), "--glb", out("a.glb").to_str().unwrap()])
        .args(["--html", out("a.html").to_str().unwrap(), "--size", "200x150"])
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let png = image::open(out("a.png")).unwrap();
    assert_eq!((png.width(), png.height()), (200, 150));
    assert!(out("a.gif").exists() && out("a.glb").exists() && out("a.html").exists());
    // Two runs get one folder each, even with the same label.
    assert!(out("obj").join("run").join("frame_0006.obj").exists());
    assert!(out("obj").join("run-2").join("frame_0006.obj").exists());

    // A wrong topology names the flag and the count.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_regcloth"))
        .args(["render", csv.to_str().unwrap(), "--topology", "grid:4x4", "--png", out("b.png").to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("topology") && err.contains("16 particles"), "{err}");
    assert!(!out("b.png").exists());
}

#[test]
fn cli_simulate_exports() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("s.png");
    let glb = dir.path().join("s.glb");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_regcloth"))
        .args(["simulate", "paper-cloth-5", "--frames", "3", "--color-by", "stretch", "--camera", "-20,10"])
        .args(["--png", png.to_str().unwrap(), "--glb", glb.to_str().unwrap(), "--size", "160x120"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(image::open(&png).unwrap().width(), 160);
    let (doc, _) = parse_glb(&std::fs::read(&glb).unwrap());
    assert_eq!(doc["meshes"][0]["primitives"][0]["targets"].as_array().unwrap().len(), 3);
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_regcloth"))
        .args(["simulate", "paper-cloth-5", "--frames", "3", "--color-by", "distance", "--png"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("needs two runs"));
}
