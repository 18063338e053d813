//! The resting column's churn (docs/PHYSICS.md, "What is left"): kinetic energy, median
//! speed and volume over time, for solver settings given as `key=value` arguments
//! (`iterations`, `substeps`, `relaxation`, `over_relaxation`, `xsph`, `scorr` (0/1), `steps`, `width`,
//! `sleep` (0/1), `sleep_speed`, `sleep_after`), or
//! of another scene (`scene=FILE`, before the others; `width` then does not apply).
//! `cargo run --release --example churn -- iterations=16`.

use fountain::sim::World;

#[path = "common/args.rs"]
mod args;

fn main() -> anyhow::Result<()> {
    let mut scene = fountain::physics::column_scene();
    let mut steps = 240u64;
    args::apply(&mut scene, |scene, k, f| {
        match k {
            "iterations" => scene.solver.iterations = f as u32,
            "substeps" => scene.time.substeps = f as u32,
            "relaxation" => scene.solver.relaxation = f,
            "over_relaxation" => scene.solver.over_relaxation = f,
            "xsph" => scene.viscosity.c = f,
            "scorr" => scene.tensile.enabled = f != 0.0,
            "vort" => scene.vorticity.enabled = f != 0.0,
            "steps" => steps = f as u64,
            "sleep" => scene.sleep.enabled = f != 0.0,
            "sleep_speed" => scene.sleep.speed = f,
            "sleep_after" => scene.sleep.after = f,
            "width" => {
                scene.basin.max[0] = f;
                scene.fluid.blocks[0].max[0] = f;
            }
            _ => anyhow::bail!("unknown key `{k}`"),
        }
        Ok(())
    })?;
    let mut w = World::new(scene)?;
    let z0 = 2.0 * mean_z(&w);
    for s in 1..=steps {
        w.step();
        if s % 60 == 0 || s == steps {
            let mut speeds: Vec<f32> = w.particles().vel.iter().map(|v| v.length()).collect();
            let mid = speeds.len() / 2;
            let median = *speeds.select_nth_unstable_by(mid, f32::total_cmp).1;
            let e = fountain::physics::energy(&w);
            let still =
                |v: f32| speeds.iter().filter(|&&x| x < v).count() as f32 / speeds.len() as f32;
            let (s1, s5) = (100.0 * still(0.01), 100.0 * still(0.05));
            // The fastest particle: a body of water sleeps only once it is calm too.
            let fastest = speeds.iter().fold(0.0f32, |a, &b| a.max(b));
            let asleep = 100.0 * w.diagnostics().asleep as f32 / speeds.len() as f32;
            println!(
                "  below 0.01 m/s {s1:.0} %, below 0.05 m/s {s5:.0} %, fastest {fastest:.3} m/s, asleep {asleep:.0} %"
            );
            println!(
                "step {s:4}: KE {:8.2} J, median {:.3} m/s, volume {:+.2} %, err {:.3} %, PE {:.1}",
                e.kinetic,
                median,
                100.0 * (2.0 * mean_z(&w) / z0 - 1.0),
                w.diagnostics().mean_error,
                e.potential
            );
        }
    }
    let nn = |p| fountain::physics::nearest_neighbour_percentile(&w, p) / w.params().fluid.spacing;
    println!(
        "nearest neighbour / spacing: p5 {:.3} p50 {:.3} p95 {:.3}; signed err {:.3} %",
        nn(0.05),
        nn(0.5),
        nn(0.95),
        w.diagnostics().signed_error
    );
    Ok(())
}

fn mean_z(w: &World) -> f64 {
    let p = &w.particles().pos;
    p.iter().map(|x| x.z as f64).sum::<f64>() / p.len() as f64
}
