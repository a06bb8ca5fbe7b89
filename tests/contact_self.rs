//! Self-collision on `fold`: after every frame no two particles that share no spring are
//! closer than 0.9 × thickness.

use regcloth::stepper::Integrator;
use regcloth::{scene, Simulation};
use std::collections::HashSet;

#[test]
fn fold_keeps_particles_that_share_no_spring_apart_after_every_frame() {
    let spec = scene::load("fold").unwrap();
    let thickness = spec.contact.as_ref().unwrap().thickness;
    assert!(spec.contact.as_ref().unwrap().self_collision);
    let mut sim = Simulation::new(spec.build().unwrap(), Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt).unwrap();
    sim.set_contact(spec.contact_stage().unwrap().unwrap()).unwrap();
    let sp = &sim.system.springs;
    let joined: HashSet<(u32, u32)> = (0..sp.len()).map(|s| (sp.i[s].min(sp.j[s]), sp.i[s].max(sp.j[s]))).collect();
    let (n, limit2) = (sim.system.len(), (0.9 * thickness).powi(2));
    let mut self_contacts = 0;
    let mut lowest = f64::INFINITY;
    for frame in 1..=spec.frames {
        sim.run(spec.substeps as u64).unwrap();
        self_contacts += sim.contact().unwrap().window().contacts
            - sim.contact().unwrap().window().collider_contacts.min(sim.contact().unwrap().window().contacts);
        let x = &sim.system.particles.position;
        lowest = lowest.min(x.iter().map(|p| p.y).fold(f64::INFINITY, f64::min));
        for p in 0..n {
            for q in p + 1..n {
                if x[p].distance_squared(x[q]) < limit2 && !joined.contains(&(p as u32, q as u32)) {
                    panic!("frame {frame}: particles {p} and {q} at {} m (thickness {thickness})", x[p].distance(x[q]));
                }
            }
        }
    }
    // The cloth did fall, and folded onto itself: self contacts were resolved.
    assert!(self_contacts > 0, "no self contact");
    let top = scene::load("fold").unwrap().build().unwrap().particles.position[0].y;
    assert!(lowest < top - 0.5, "the cloth did not fall");
}
