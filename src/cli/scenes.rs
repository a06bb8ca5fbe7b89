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
        crate::cli::out_text(&text)?;
        if !text.ends_with('\n') {
            out!();
        }
        return Ok(());
    }
    out!("{:<16} {:>9} {:>8}  description", "name", "particles", "springs");
    for spec in scene::builtin::all() {
        let sys = spec.build()?;
        out!("{:<16} {:>9} {:>8}  {}", spec.name, sys.len(), sys.springs.len(), spec.description);
    }
    out!(
        "{:<16} {:>9} {:>8}  general cloth, e.g. cloth-256x256 (structural + shear + bend, Warp's parameters)",
        "cloth-WxH",
        "W*H",
        ""
    );
    out!("\nAny command that takes a SCENE also accepts a TOML scene file; `regcloth scenes --dump NAME > my.toml` gives a template.");
    Ok(())
}
