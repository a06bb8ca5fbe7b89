//! The browser viewer renders in a real headless Chromium: the canvas shows a picture and the
//! frame scrubber (`#frame=N`) changes it.
//!
//! Needs Debian's `chromium` (`.ci/browser.sh` installs it). Without it the test prints
//! "SKIPPED: chromium not installed" and passes.

use image::RgbImage;
use regcloth::export::viewer::{write_html, ViewerSettings};
use regcloth::stepper::Integrator;
use regcloth::{scene, Simulation, Trajectory};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::Command;

fn find_chromium() -> Option<PathBuf> {
    let fixed = ["/usr/bin/chromium", "/usr/bin/chromium-browser"];
    if let Some(p) = fixed.iter().map(PathBuf::from).find(|p| p.exists()) {
        return Some(p);
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).flat_map(|d| ["chromium", "chromium-browser"].map(|n| d.join(n))).find(|p| p.exists())
}

fn run(integrator: Integrator, frames: usize) -> Trajectory {
    let spec = scene::load("paper-cloth-5").unwrap();
    let mut sim = Simulation::new(spec.build().unwrap(), integrator.stepper(), spec.dt).unwrap();
    sim.record(frames, spec.substeps, |_| {}).unwrap()
}

/// A headless chromium command for `url`, with a fresh profile.
fn chromium_cmd(chromium: &Path, profile: &Path) -> Command {
    let mut cmd = Command::new(chromium);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
        "--disable-background-networking",
        "--no-first-run",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        "--window-size=800,600",
        "--virtual-time-budget=5000",
    ])
    .arg(format!("--user-data-dir={}", profile.display()));
    cmd
}

/// The DOM of `page#frame=N` after its scripts ran.
fn dump_dom(chromium: &Path, page: &Path, frame: usize) -> String {
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}#frame={frame}", page.display());
    let out = chromium_cmd(chromium, profile.path()).arg("--dump-dom").arg(&url).output().expect("chromium runs");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Screenshots `page#frame=N` at 800 × 600.
fn screenshot(chromium: &Path, page: &Path, frame: usize, dir: &Path) -> RgbImage {
    let shot = dir.join(format!("shot-{frame}.png"));
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}#frame={frame}", page.display());
    let out = chromium_cmd(chromium, profile.path())
        .arg(format!("--screenshot={}", shot.display()))
        .arg(&url)
        .output()
        .expect("chromium runs");
    assert!(
        shot.exists(),
        "chromium wrote no screenshot for {url}: status {:?}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    image::open(&shot).unwrap().to_rgb8()
}

/// The canvas area of the page: below the 44 px control bar, above the help line.
fn canvas_area(img: &RgbImage) -> Vec<[u8; 3]> {
    let (w, h) = img.dimensions();
    (60..h - 40).flat_map(|y| (0..w).map(move |x| (x, y))).map(|(x, y)| img.get_pixel(x, y).0).collect()
}

#[test]
fn viewer_renders_in_headless_chromium() {
    let Some(chromium) = find_chromium() else {
        println!("SKIPPED: chromium not installed (run .ci/browser.sh to install Debian's chromium)");
        return;
    };
    let a = run(Integrator::SEMI_IMPLICIT_EULER, 30);
    let b = run(Integrator::EXPLICIT_EULER, 30);
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("viewer.html");
    write_html(&page, &ViewerSettings::default(), &[("semi-implicit", &a), ("explicit", &b)]).unwrap();
    let last = a.frames() - 1;
    // The script ran to the end: the page reports the frame asked for in the URL, and the
    // scrubber moved there.
    let dom = dump_dom(&chromium, &page, last);
    assert!(dom.contains(&format!("data-frame=\"{last}\"")), "the viewer did not show frame {last}:\n{dom:.2000}");
    assert!(dom.contains("<div id=\"error\"></div>"), "the viewer reported an error (no WebGL?)");
    let first = screenshot(&chromium, &page, 0, dir.path());
    let end = screenshot(&chromium, &page, last, dir.path());
    assert_eq!(first.dimensions(), (800, 600));

    let bg = [238u8, 240, 245]; // clearColor(0.93, 0.94, 0.96)
    let near_bg = |c: &[u8; 3]| c.iter().zip(bg).all(|(x, y)| (i32::from(*x) - i32::from(y)).abs() <= 3);
    for (name, img) in [("frame 0", &first), ("last frame", &end)] {
        let area = canvas_area(img);
        let cloth = area.iter().filter(|c| !near_bg(c)).count();
        assert!(cloth * 50 > area.len(), "{name}: the canvas is blank ({cloth} of {} pixels drawn)", area.len());
    }
    // The deformed, difference-coloured last frame is shaded: many distinct colours.
    let colours = canvas_area(&end).into_iter().collect::<HashSet<_>>().len();
    assert!(colours > 200, "last frame has only {colours} distinct colours");
    // Moving the scrubber changes the picture.
    let (fa, fb) = (canvas_area(&first), canvas_area(&end));
    let differ = fa.iter().zip(&fb).filter(|(x, y)| x != y).count();
    assert!(differ * 50 > fa.len(), "frame 0 and frame {last} look the same ({differ} pixels differ)");
}
