//! `fountain plot`: the density per frame as a PNG.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["diagnostics", "mcap"])))]
pub struct PlotArgs {
    /// A diagnostics CSV, as `fountain simulate --diagnostics` writes it.
    #[arg(long, value_name = "FILE.csv")]
    pub diagnostics: Option<PathBuf>,
    /// The /fountain/density messages of a recording instead (they carry the rest
    /// density; an MCAP file or a bag directory).
    #[arg(long, value_name = "FILE.mcap|DIR")]
    pub mcap: Option<PathBuf>,
    /// Rest density the CSV's densities are measured against, kg/m^3 (the CSV does not
    /// hold it; every seed scene uses 1000).
    #[arg(long, default_value_t = 1000.0, value_name = "KG_M3")]
    pub rest_density: f32,
    /// Image size, pixels (at least 320x240).
    #[arg(long, default_value = "1200x900", value_name = "WxH")]
    pub size: fountain::render::Size,
    /// Title (default: the input's file name).
    #[arg(long)]
    pub title: Option<String>,
    /// The PNG to write.
    #[arg(long, short, value_name = "OUT.png")]
    pub output: PathBuf,
}

pub(super) fn plot(args: PlotArgs) -> Result<()> {
    use fountain::plot::{PlotOptions, plot_to_png, read_csv, read_mcap};
    let (series, input) = match (&args.mcap, &args.diagnostics) {
        (Some(path), _) => (read_mcap(path)?, path),
        (None, Some(path)) => (read_csv(path, args.rest_density)?, path),
        (None, None) => anyhow::bail!("give --diagnostics FILE.csv (or --mcap FILE.mcap)"),
    };
    let title = args.title.clone().unwrap_or_else(|| {
        input
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "density".into())
    });
    let opts = PlotOptions {
        size: args.size,
        title,
    };
    plot_to_png(&series, &opts, &args.output)?;
    Ok(())
}
