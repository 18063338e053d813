//! The dam break point by point: the front's deviation from Martin & Moyce (1952) and
//! from Koshizuka & Oka (1996) at every experimental `T`, for solver settings given as
//! `key=value` arguments (`spacing`, `iterations`, `substeps`, and the walls' friction
//! `viscosity`), of `config/dam_break.toml` or another scene (`scene=FILE`, before the
//! others). docs/PHYSICS.md, "What is left".
//! `cargo run --release --example dam -- spacing=0.05 iterations=16`.

use fountain::physics::{Resolution, dam_break};
use fountain::validation::{KOSHIZUKA_OKA_1996, MARTIN_MOYCE_N2_2, mean_relative};

#[path = "common/args.rs"]
mod args;

fn main() -> anyhow::Result<()> {
    let mut scene = fountain::config::load_scene("config/dam_break.toml")?.sim;
    let mut r = Resolution::default();
    args::apply(&mut scene, |scene, k, f| {
        match k {
            "spacing" => r.spacing = f,
            "iterations" => r.iterations = f as u32,
            "substeps" => r.substeps = f as u32,
            "viscosity" => scene.basin.viscosity = f,
            _ => anyhow::bail!("unknown key `{k}`"),
        }
        Ok(())
    })?;
    let run = dam_break(r.apply(&scene), 60)?;
    println!(
        "{} iterations, {} substeps, spacing {}: mean {:+.2} %, largest {:.2} % over {} points",
        r.iterations,
        r.substeps,
        r.spacing,
        100.0 * run.mean_deviation,
        100.0 * run.max_deviation,
        run.points
    );
    for (name, experiment) in [
        ("Martin & Moyce (1952)", &MARTIN_MOYCE_N2_2[..]),
        ("Koshizuka & Oka (1996)", &KOSHIZUKA_OKA_1996[..]),
    ] {
        let devs = run.deviations(experiment);
        println!(
            "against {name}: mean {:+.2} % over {} points",
            100.0 * mean_relative(&devs),
            devs.len()
        );
        for d in devs {
            println!(
                "  T {:.2}: Z {:.2} against {:.2} ({:+.1} %)",
                d.t,
                d.z,
                d.z_exp,
                100.0 * d.relative()
            );
        }
    }
    Ok(())
}
