//! Contact with rigid colliders: no penetration after any step, Coulomb friction against its
//! closed forms, moving colliders, every stepper, the same bits on any thread count, and
//! errors naming the field.

use glam::DVec3;
use regcloth::contact::ColliderGeometry;
use regcloth::experiments::bench::thread_pool;
use regcloth::learning::{LinearSpring, TrainingFrame};
use regcloth::scene::{self, SceneSpec};
use regcloth::stepper::{Assembly, Integrator, Stepper};
use regcloth::{Error, Simulation};
use std::path::Path;

/// Signed distance to a collider's surface at time `t`, computed here from the geometry alone
/// (closed forms; a mesh collider in these tests is a box's surface).
fn distance(g: &ColliderGeometry, velocity: DVec3, t: f64, x: DVec3) -> f64 {
    let shift = velocity * t;
    let box_sdf = |c: DVec3, h: DVec3, rot: DVec3| {
        let q = glam::DQuat::from_scaled_axis(rot).inverse() * (x - c);
        let d = q.abs() - h;
        d.max(DVec3::ZERO).length() + d.max_element().min(0.0)
    };
    match g {
        ColliderGeometry::Plane { point, normal } => normal.dot(x - (*point + shift)),
        ColliderGeometry::Sphere { center, radius } => (x - (*center + shift)).length() - radius,
        ColliderGeometry::Capsule { a, b, radius } => {
            let (a, b) = (*a + shift, *b + shift);
            let s = ((x - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
            (x - (a + (b - a) * s)).length() - radius
        }
        ColliderGeometry::Box { center, half_extents, rotation } => box_sdf(*center + shift, *half_extents, *rotation),
        ColliderGeometry::Mesh { vertices, .. } => {
            let (lo, hi) =
                vertices.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(l, h), v| (l.min(*v), h.max(*v)));
            box_sdf((lo + hi) * 0.5 + shift, (hi - lo) * 0.5, DVec3::ZERO)
        }
    }
}

/// Runs `steps` steps of `spec` with `stepper`, asserting after each that no free particle is
/// closer to a collider than `thickness − 1e-6`; returns the simulation.
fn run_checked(spec: &SceneSpec, stepper: Box<dyn Stepper>, steps: usize) -> Simulation {
    let mut sim = Simulation::new(spec.build().unwrap(), stepper, spec.dt).unwrap();
    sim.set_contact(spec.contact_stage().unwrap().unwrap()).unwrap();
    let stage = sim.contact().unwrap().clone();
    let thickness = stage.settings().thickness;
    for step in 0..steps {
        sim.step().unwrap_or_else(|e| panic!("{}: step {step}: {e}", spec.name));
        let t = sim.time();
        for (c, collider) in stage.colliders().iter().enumerate() {
            assert_eq!(collider.angular_velocity, DVec3::ZERO, "the check has no rotation");
            for (p, x) in sim.system.particles.position.iter().enumerate() {
                if sim.system.particles.is_pinned(p) {
                    continue;
                }
                let d = distance(&collider.geometry, collider.velocity, t, *x);
                assert!(d >= thickness - 1e-6, "{}: step {step}: particle {p} at {d} m from collider {c}", spec.name);
            }
        }
    }
    sim
}

#[test]
fn drape_sphere_and_drape_box_never_penetrate() {
    for name in ["drape-sphere", "drape-box"] {
        let spec = scene::load(name).unwrap();
        let sim = run_checked(&spec, Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.frames * spec.substeps);
        // The cloth came to lie on the collider: many contacts in the last step.
        assert!(
            sim.contact().unwrap().last_step().collider_contacts > 200,
            "{name}: {:?}",
            sim.contact().unwrap().last_step()
        );
    }
}

const CUBE: &str = "v -0.3 -0.6 -0.3\nv 0.3 -0.6 -0.3\nv 0.3 -0.3 -0.3\nv -0.3 -0.3 -0.3\n\
    v -0.3 -0.6 0.3\nv 0.3 -0.6 0.3\nv 0.3 -0.3 0.3\nv -0.3 -0.3 0.3\n\
    f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

fn mesh_scene(dir: &Path, extra: &str) -> String {
    std::fs::write(dir.join("table.obj"), CUBE).unwrap();
    let text = format!(
        "name = \"mesh-drape\"\ndt = 0.0010416666666666667\nsubsteps = 16\nframes = 60\ngravity = [0.0, -9.8, 0.0]\n\
         [cloth]\nwidth = 24\nheight = 24\nspacing = 0.03\nmass = 0.01\nstiffness = 500.0\ndamping = 0.1\n\
         springs = [\"structural\", \"shear\", \"bend\"]\npins = \"none\"\nplane = \"xz\"\n\
         [contact]\nthickness = 0.01\nfriction = 0.3\n{extra}"
    );
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_owned()
}

#[test]
fn a_cloth_on_a_mesh_collider_never_penetrates() {
    let dir = tempfile::tempdir().unwrap();
    // The cloth spans x, z in [0, 0.69]; the mesh box's top face at y = -0.3 under its middle.
    let path = mesh_scene(
        dir.path(),
        "[[colliders]]\nshape = \"mesh\"\npath = \"table.obj\"\nvelocity = [0.345, 0.0, 0.345]\n",
    );
    let mut spec = scene::load(&path).unwrap();
    spec.colliders[0].velocity = None; // the mesh at the cloth's centre, static
    let spec = {
        let mut s = spec;
        let moved: String = CUBE
            .lines()
            .map(|l| match l.strip_prefix("v ") {
                Some(v) => {
                    let c: Vec<f64> = v.split(' ').map(|w| w.parse().unwrap()).collect();
                    format!("v {} {} {}\n", c[0] + 0.345, c[1], c[2] + 0.345)
                }
                None => format!("{l}\n"),
            })
            .collect();
        std::fs::write(dir.path().join("table.obj"), moved).unwrap();
        s.frames = 60;
        s
    };
    let sim = run_checked(&spec, Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.frames * spec.substeps);
    assert!(sim.contact().unwrap().last_step().collider_contacts > 50);
}

/// A 3 × 3 cloth lying on a plane through the origin inclined by θ about z, at `thickness`
/// from it, with stiff springs.
fn incline_scene(theta: f64, mu: f64) -> SceneSpec {
    let (t, n) = (DVec3::new(theta.cos(), theta.sin(), 0.0), DVec3::new(-theta.sin(), theta.cos(), 0.0));
    let mut particles = String::new();
    let mut springs = String::new();
    for r in 0..3 {
        for c in 0..3 {
            let x = t * (0.05 * c as f64) + DVec3::Z * (0.05 * r as f64) + n * 0.01;
            particles += &format!("[[particles]]\nposition = [{:?}, {:?}, {:?}]\nmass = 0.01\n", x.x, x.y, x.z);
            let p = r * 3 + c;
            if c < 2 {
                springs += &format!("[[springs]]\ni = {p}\nj = {}\nstiffness = 200.0\ndamping = 0.1\n", p + 1);
            }
            if r < 2 {
                springs += &format!("[[springs]]\ni = {p}\nj = {}\nstiffness = 200.0\ndamping = 0.1\n", p + 3);
            }
        }
    }
    let text = format!(
        "name = \"incline\"\ndt = 0.001\ngravity = [0.0, -9.81, 0.0]\n[contact]\nthickness = 0.01\nfriction = {mu}\n\
         [[colliders]]\nshape = \"plane\"\npoint = [0.0, 0.0, 0.0]\nnormal = [{:?}, {:?}, 0.0]\n{particles}{springs}",
        n.x, n.y
    );
    SceneSpec::from_toml(&text, Path::new("incline.toml")).unwrap()
}

#[test]
fn friction_on_an_inclined_plane_sticks_or_slides_with_g_sin_minus_mu_cos() {
    let (theta, g, steps) = (0.4_f64, 9.81, 1000);
    let slope = DVec3::new(theta.cos(), theta.sin(), 0.0);
    for (mu, sticks) in [(theta.tan() * 1.2, true), (0.2, false), (0.0, false)] {
        let spec = incline_scene(theta, mu);
        let start = spec.build().unwrap().particles.position.clone();
        let sim = run_checked(&spec, Integrator::SEMI_IMPLICIT_EULER.stepper(), steps);
        let ps = &sim.system.particles;
        let mean_v: f64 = ps.velocity.iter().map(|v| v.dot(slope)).sum::<f64>() / ps.len() as f64;
        let moved = ps.position.iter().zip(&start).map(|(x, x0)| (*x - *x0).length()).fold(0.0, f64::max);
        if sticks {
            assert!(moved < 1e-9, "mu = {mu}: moved {moved} m");
        } else {
            // Down the slope (−slope) with a = g (sin θ − μ cos θ): v = −a t.
            let expected = -g * (theta.sin() - mu * theta.cos()) * (steps as f64 * spec.dt);
            assert!(((mean_v - expected) / expected).abs() < 0.01, "mu = {mu}: v = {mean_v}, expected {expected}");
        }
    }
}

#[test]
fn a_particle_thrown_at_a_frictionless_plane_keeps_its_tangential_velocity() {
    let text = "name = \"throw\"\ndt = 0.001\n[contact]\nthickness = 0.01\nfriction = 0.0\n\
        [[colliders]]\nshape = \"plane\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\n\
        [[particles]]\nposition = [0.0, 0.1, 0.0]\nvelocity = [2.0, -3.0, 0.5]\nmass = 0.1\n";
    let spec = SceneSpec::from_toml(text, Path::new("throw.toml")).unwrap();
    let sim = run_checked(&spec, Integrator::SEMI_IMPLICIT_EULER.stepper(), 200);
    let v = sim.system.particles.velocity[0];
    assert_eq!((v.x, v.z), (2.0, 0.5));
    assert_eq!(v.y, 0.0, "the normal velocity into the plane is removed");
    assert!((sim.system.particles.position[0].y - 0.01).abs() < 1e-12);
}

fn exact_model(dt: f64) -> LinearSpring {
    LinearSpring::analytic(100.0, 1.0, TrainingFrame { dt, mass: 1.0, rest_length: 1.0 })
}

/// A sphere moving at 2 m/s along +z through the paper's hanging 5 × 5 cloth: it pushes the
/// cloth and no particle is ever inside it, with every stepper.
#[test]
fn a_moving_sphere_pushes_a_hanging_cloth_with_every_stepper() {
    let mut spec = scene::load("paper-cloth-5").unwrap();
    spec.contact = Some(regcloth::scene::ContactSpec { thickness: 0.05, friction: 0.3, ..Default::default() });
    spec.colliders = vec![regcloth::scene::ColliderSpec {
        center: Some([2.0, -2.5, -1.5]),
        radius: Some(0.8),
        velocity: Some([0.0, 0.0, 2.0]),
        ..regcloth::scene::ColliderSpec::new(regcloth::scene::ShapeName::Sphere)
    }];
    let steppers: Vec<(&str, Box<dyn Stepper>)> = vec![
        ("semi-implicit", Integrator::SEMI_IMPLICIT_EULER.stepper()),
        ("explicit", Integrator::EXPLICIT_EULER.stepper()),
        ("implicit", Integrator::IMPLICIT_EULER.stepper()),
        ("averaged", Assembly::AVERAGED.stepper(exact_model(spec.dt))),
        ("superposed", Assembly::SUPERPOSED.stepper(exact_model(spec.dt))),
    ];
    for (name, stepper) in steppers {
        let sim = run_checked(&spec, stepper, 150);
        let pushed = sim.system.particles.position.iter().map(|x| x.z).fold(f64::NEG_INFINITY, f64::max);
        assert!(pushed > 0.5, "{name}: the cloth was not pushed (max z = {pushed})");
    }
}

#[test]
fn every_contact_scene_gives_the_same_bits_on_1_2_and_4_threads() {
    for name in ["drape-sphere", "drape-box", "flag", "fold"] {
        let spec = scene::load(name).unwrap();
        let run = |threads: usize| {
            thread_pool(threads).unwrap().install(|| {
                let mut sim =
                    Simulation::new(spec.build().unwrap(), Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt).unwrap();
                sim.set_contact(spec.contact_stage().unwrap().unwrap()).unwrap();
                sim.run((40 * spec.substeps) as u64).unwrap();
                let bits = |v: &[DVec3]| v.iter().map(|x| x.to_array().map(f64::to_bits)).collect::<Vec<_>>();
                (bits(&sim.system.particles.position), bits(&sim.system.particles.velocity))
            })
        };
        let one = run(1);
        assert_eq!(one, run(2), "{name}: 1 and 2 threads differ");
        assert_eq!(one, run(4), "{name}: 1 and 4 threads differ");
    }
}

fn collider_error(collider: &str) -> Error {
    let text = format!(
        "name = \"bad\"\ndt = 0.001\n[rope]\nnodes = 3\nspacing = 0.1\nmass = 0.1\nstiffness = 10.0\ndamping = 0.0\n\
         [[colliders]]\nshape = \"plane\"\npoint = [0.0, -1.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\n[[colliders]]\n{collider}"
    );
    SceneSpec::from_toml(&text, Path::new("bad.toml")).unwrap().build().expect_err("a bad collider")
}

#[test]
fn bad_colliders_are_errors_naming_the_field() {
    let cases = [
        ("shape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = -0.5", "colliders[1].radius = -0.5: must be positive"),
        ("shape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = nan", "colliders[1].radius = NaN"),
        ("shape = \"sphere\"\ncenter = [0.0, nan, 0.0]\nradius = 1.0", "colliders[1].center"),
        ("shape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]", "colliders[1].radius = missing"),
        ("shape = \"plane\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 0.0]", "colliders[1].normal"),
        ("shape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nhalf_extents = [1.0, 0.0, 1.0]", "colliders[1].half_extents"),
        ("shape = \"capsule\"\na = [0.0, 0.0, 0.0]\nb = [1.0, 0.0, 0.0]\nradius = 0.0", "colliders[1].radius = 0"),
        ("shape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\nnormal = [0.0, 1.0, 0.0]", "colliders[1].normal"),
        ("shape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\nfriction = -1.0", "colliders[1].friction = -1"),
        ("shape = \"mesh\"\npath = \"/nonexistent/table.obj\"", "colliders[1].path = /nonexistent/table.obj"),
    ];
    for (collider, expected) in cases {
        let msg = collider_error(collider).to_string();
        assert!(msg.contains(expected), "{collider:?}: {msg:?} lacks {expected:?}");
    }
}

#[test]
fn bad_meshes_are_errors_naming_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let open: String = CUBE.lines().take(13).map(|l| format!("{l}\n")).collect();
    let non_manifold = format!("{CUBE}f 1 2 3\n");
    for (obj, why) in [
        ("", "no faces"),
        ("v 0 0 0\n", "no faces"),
        (open.as_str(), "not closed"),
        (non_manifold.as_str(), "non-manifold"),
    ] {
        let path = mesh_scene(dir.path(), "[[colliders]]\nshape = \"mesh\"\npath = \"table.obj\"\n");
        std::fs::write(dir.path().join("table.obj"), obj).unwrap();
        let msg = scene::load(&path).unwrap().build().unwrap_err().to_string();
        assert!(msg.contains("colliders[0].path = table.obj") && msg.contains(why), "{msg}");
    }
    let msg = SceneSpec::from_toml("name = \"x\"\ndt = 0.001\n[contact]\nthickness = -0.01\n[rope]\nnodes = 2\nspacing = 0.1\nmass = 0.1\nstiffness = 1.0\ndamping = 0.0\n", Path::new("x.toml"))
        .unwrap()
        .build()
        .unwrap_err()
        .to_string();
    assert!(msg.contains("contact.thickness = -0.01"), "{msg}");
}
