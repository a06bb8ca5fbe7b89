//! `regcloth scenes`: list the built-in scenes or dump one as TOML.

use regcloth::scene;

/// Arguments of `regcloth scenes`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print this scene (a built-in name or a file) as an editable TOML scene file.
    #[arg(long, value_name = "NAME")]
    dump: Option<String>,
}

/// Runs `regcloth scenes`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(name) = args.dump {
        let spec = scene::load(&name)?;
        spec.build()?;
        let text = spec.to_toml();
        print!("{text}");
        if !text.ends_with('\n') {
            println!();
        }
        return Ok(());
    }
    println!("{:<16} {:>9} {:>8}  description", "name", "particles", "springs");
    for spec in scene::builtin::all() {
        let sys = spec.build()?;
        println!("{:<16} {:>9} {:>8}  {}", spec.name, sys.len(), sys.springs.len(), spec.description);
    }
    println!(
        "{:<16} {:>9} {:>8}  general cloth, e.g. cloth-256x256 (structural + shear + bend, Warp's parameters)",
        "cloth-WxH", "W*H", ""
    );
    println!("\nAny command that takes a SCENE also accepts a TOML scene file; `regcloth scenes --dump NAME > my.toml` gives a template.");
    Ok(())
}
