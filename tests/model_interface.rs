//! The one model interface of the learnt steppers: a model loaded from a file at run time
//! (`Box<dyn SpringModel>`) runs every assembly and strategy with the bits of the concrete
//! linear type, on any number of threads, and takes the same vector kernels; the model file's
//! `"model"` tag picks the kind's loader.

mod common;
use common::{assert_same, run};

use regcloth::learning::{self, Fit, GenerateSettings, LinearFit, LinearSpring, OlsSettings, SpringModel};
use regcloth::stepper::{LearntAveraged, LearntSuperposed, Stepper, Strategy};
use regcloth::{Error, System};
use std::path::Path;

/// A noisy fit (intercepts, no exact relation between the rows) of the system's first spring at
/// the scene's step, trained at rest length 0.7 so that the rest-length scaling is exercised.
fn fit_for(sys: &System, dt: f64) -> LinearFit {
    let sp = &sys.springs;
    let settings = GenerateSettings {
        stiffness: vec![sp.stiffness[0]],
        damping: sp.damping[0],
        dt,
        rest_length: 0.7,
        stretches: vec![-0.2, -0.05, 0.1, 0.25],
        steps: 100,
        noise: 1e-6,
        seed: 3,
        ..GenerateSettings::default()
    };
    OlsSettings::default().fit(&learning::generate(&settings).unwrap()[0]).unwrap()
}

/// The model file of `fit`, read back through the generic interface.
fn loaded(path: &Path) -> Box<dyn SpringModel> {
    learning::load(path).unwrap().into_model()
}

/// The learnt steppers of one assembly and strategy, for any model.
#[derive(Debug, Clone, Copy)]
enum Assembly {
    Averaged,
    Superposed,
}

fn stepper<M: SpringModel + 'static>(assembly: Assembly, strategy: Strategy, model: M) -> Box<dyn Stepper> {
    match assembly {
        Assembly::Averaged => Box::new(LearntAveraged::with_strategy(model, strategy)),
        Assembly::Superposed => Box::new(LearntSuperposed::with_strategy(model, strategy)),
    }
}

struct Boxed(Box<dyn Stepper>);

impl Stepper for Boxed {
    fn name(&self) -> &'static str {
        self.0.name()
    }
    fn prepare(&mut self, system: &System, dt: f64) -> regcloth::Result<()> {
        self.0.prepare(system, dt)
    }
    fn step(&mut self, system: &mut System, dt: f64) {
        self.0.step(system, dt);
    }
}

#[test]
fn a_loaded_model_gives_the_bits_of_the_linear_type_on_every_assembly_strategy_and_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    // A grid cloth large enough for several chunks (threads really split it), and a rope.
    for (scene, strategies) in [
        ("warp-cloth-64", &[Strategy::Auto, Strategy::Stencil, Strategy::PerSpring, Strategy::PerParticle][..]),
        ("rope-10", &[Strategy::Auto, Strategy::PerSpring, Strategy::PerParticle][..]),
    ] {
        let (sys, dt) = common::moving_cloth(scene);
        let fit = fit_for(&sys, dt);
        let path = dir.path().join(format!("{scene}.json"));
        fit.save(&path).unwrap();
        let linear: LinearSpring = fit.into();
        for assembly in [Assembly::Averaged, Assembly::Superposed] {
            for &strategy in strategies {
                let what = format!("{scene} {assembly:?} {strategy:?}");
                let reference = run(Boxed(stepper(assembly, strategy, linear)), sys.clone(), dt, 10, 1);
                assert_ne!(common::bits(&reference.particles.position), common::bits(&sys.particles.position));
                for threads in [1, 2, 4] {
                    let got = run(Boxed(stepper(assembly, strategy, loaded(&path))), sys.clone(), dt, 10, threads);
                    assert_same(&got, &reference, &format!("{what}, loaded, {threads} threads"));
                    let got = run(Boxed(stepper(assembly, strategy, linear)), sys.clone(), dt, 10, threads);
                    assert_same(&got, &reference, &format!("{what}, linear, {threads} threads"));
                }
            }
        }
    }
}

#[test]
fn a_linear_model_loaded_from_a_file_reports_its_affine_form() {
    // What makes every kernel run the linear type's vector code (`learnt_kernels::ModelKernel`,
    // whose own test covers the choice).
    let (sys, dt) = common::moving_cloth("rope-10");
    let fit = fit_for(&sys, dt);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.json");
    fit.save(&path).unwrap();
    assert_eq!(loaded(&path).affine(), Some(fit.spring));
}

fn model_error(text: &str) -> String {
    match learning::model_file::from_json(text, "m.json") {
        Err(Error::Model(m)) => m,
        other => panic!("expected a model error, got {other:?}"),
    }
}

fn documented_file() -> String {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/model-format.md")).unwrap();
    let start = text.find("```json\n").unwrap() + "```json\n".len();
    text[start..start + text[start..].find("```").unwrap()].to_string()
}

#[test]
fn an_unknown_model_kind_is_refused_naming_the_field_the_value_and_the_known_kinds() {
    let mut v: serde_json::Value = serde_json::from_str(&documented_file()).unwrap();
    v["model"] = "forest".into();
    for e in [model_error(&v.to_string()), {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("forest.json");
        std::fs::write(&path, v.to_string()).unwrap();
        learning::load(&path).unwrap_err().to_string()
    }] {
        assert!(e.contains("unknown model \"forest\""), "{e}");
        for kind in learning::KINDS {
            assert!(e.contains(&format!("\"{}\"", kind.name)), "{e}");
        }
    }
    assert_eq!(learning::KINDS.iter().map(|k| k.name).collect::<Vec<_>>(), ["linear"]);
    v["model"] = 3.into();
    assert!(model_error(&v.to_string()).contains("unknown model 3"));
}

#[test]
fn a_version_1_file_still_loads() {
    let text = documented_file();
    let fit = LinearFit::from_json(&text, "doc").unwrap();
    let model = learning::model_file::from_json(&text, "doc").unwrap();
    assert_eq!(model.kind(), "linear");
    assert_eq!(model.training(), &fit.training);
    assert_eq!(model.affine(), Some(fit.spring));
    assert_eq!(model.predict(0.1, -0.3), fit.predict(0.1, -0.3));
    // Without the optional `model` tag a file holds a linear model.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v.as_object_mut().unwrap().remove("model");
    let untagged = learning::model_file::from_json(&v.to_string(), "doc").unwrap();
    assert_eq!((untagged.kind(), untagged.affine()), ("linear", Some(fit.spring)));
    // An unknown top-level field is named with every field the file may have.
    v["extra"] = 1.into();
    let e = model_error(&v.to_string());
    assert!(
        e.ends_with(
            "unknown field `extra`, expected one of `format`, `version`, `model`, `training`, `coefficients`, `metrics`"
        ),
        "{e}"
    );
}

#[test]
fn the_model_file_text_is_unchanged_by_a_round_trip_through_the_generic_loader() {
    let (sys, dt) = common::moving_cloth("rope-10");
    let fit = fit_for(&sys, dt);
    let text = fit.to_json().unwrap();
    let back = LinearFit::from_json(&text, "m").unwrap();
    assert_eq!(back, fit);
    assert_eq!(back.to_json().unwrap(), text);
    let keys: Vec<String> =
        serde_json::from_str::<serde_json::Value>(&text).unwrap().as_object().unwrap().keys().cloned().collect();
    assert_eq!(keys.len(), 6);
    assert!(
        text.find("\"format\"") < text.find("\"training\"")
            && text.find("\"training\"") < text.find("\"coefficients\"")
    );
}
