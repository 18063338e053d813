//! How often the velocity effects act (`time.effects`), against physics and against each
//! other: the resting column's volume, the 6 and 10 m/s jets' apex against ballistic, the
//! dam break against Martin & Moyce, at `substep` and at `step`, for solver settings given
//! as `key=value` arguments (`iterations`, `substeps`, `target`: `solver.target_error` in
//! %, 0 = off, `over_relaxation`), and a 0.3 m pool's volume (as shallow as the default fountain's).
//! docs/SOLVER.md, "Effects once a step" and "Stopping at a target".
//! `cargo run --release --example effects -- substeps=8`. With `scene=FILE` it
//! runs that scene instead (`frames`, default 600) and compares what it shows at the two
//! rates ([`observe`]).

use fountain::physics::{
    Resolution, column_scene, dam_break, dam_break_scene, jet_apex, jet_frames, jet_scene, observe,
    resting_column, shallow_pool_scene,
};
use fountain::sim::SceneParams;
use fountain::sim::params::EffectRate;

#[path = "common/args.rs"]
mod args;

fn main() -> anyhow::Result<()> {
    let mut r = Resolution::default();
    let mut scene = column_scene();
    let custom = std::env::args().any(|a| a.starts_with("scene="));
    let mut frames = 600;
    args::apply(&mut scene, |_, k, f| {
        match k {
            "target" => r.target_error = (f > 0.0).then_some(f),
            "over_relaxation" => r.over_relaxation = f,
            "iterations" => r.iterations = f as u32,
            "substeps" => r.substeps = f as u32,
            "frames" => frames = f as u64,
            _ => anyhow::bail!("unknown key `{k}`"),
        }
        Ok(())
    })?;
    if custom {
        for rate in [EffectRate::Substep, EffectRate::Step] {
            let mut s = scene.clone();
            s.time.effects = rate;
            let started = std::time::Instant::now();
            let o = observe(s, frames)?;
            println!("{rate:?}: {o:?}, {:.1} s", started.elapsed().as_secs_f64());
        }
        return Ok(());
    }
    for rate in [EffectRate::Substep, EffectRate::Step] {
        let at = |base: SceneParams| {
            let mut s = r.apply(&base);
            s.time.effects = rate;
            s
        };
        let started = std::time::Instant::now();
        let column = resting_column(at(column_scene()), 120)?;
        let pool = resting_column(at(shallow_pool_scene()), 120)?;
        let jet = |v: f32| jet_apex(at(jet_scene(v)), jet_frames(v)).map(|j| j.error());
        let (jet6, jet10) = (jet(6.0)?, jet(10.0)?);
        let dam = dam_break(at(dam_break_scene()), 200)?;
        println!(
            "{rate:?}: {} iterations, {} substeps, target {:?}, ω {}: volume {:+.2} % (0.3 m pool {:+.2} %), jets {:+.2} / {:+.2} %, dam break mean {:+.2} % max {:.2} %, {:.1} s",
            r.iterations,
            r.substeps,
            r.target_error,
            r.over_relaxation,
            100.0 * column.volume_change(),
            100.0 * pool.volume_change(),
            100.0 * jet6,
            100.0 * jet10,
            100.0 * dam.mean_deviation,
            100.0 * dam.max_deviation,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
