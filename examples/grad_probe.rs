//! The kernel gradient's zeroth-order error `|V Σ_j ∇W_ij|` and the speed, against depth,
//! in the settled resting column (docs/PHYSICS.md, "What is left": the churn).
//! `cargo run --release --example grad_probe -- ITERATIONS`.

use fountain::sim::{Kernels, World};

fn main() -> anyhow::Result<()> {
    let iterations: u32 = match std::env::args().nth(1) {
        Some(s) => s
            .parse()
            .map_err(|_| anyhow::anyhow!("ITERATIONS: a whole number, got `{s}`"))?,
        None => 4,
    };
    let mut scene = fountain::physics::column_scene();
    scene.solver.iterations = iterations;
    let mut w = World::new(scene)?;
    for _ in 0..240 {
        w.step();
    }
    let k = Kernels::new(w.params().fluid.h());
    let s = w.params().fluid.spacing;
    let vol = s * s * s;
    let pos = &w.particles().pos;
    let vel = &w.particles().vel;
    // Bins of 0.25 m from the floor to the 2 m surface: (Σ|V Σ∇W|, Σ speed, particles).
    let mut sum = [(0.0f64, 0.0f64, 0usize); 8];
    for i in 0..pos.len() {
        let x = pos[i];
        let mut g = glam::Vec3A::ZERO;
        for &j in w.neighbours(i) {
            g += vol * k.spiky_grad(x - pos[j as usize]);
        }
        let b = ((x.z / 0.25) as usize).min(7);
        sum[b].0 += g.length() as f64;
        sum[b].1 += vel[i].length() as f64;
        sum[b].2 += 1;
    }
    for (b, (g, v, n)) in sum.iter().enumerate() {
        if *n > 0 {
            println!(
                "z {:.2}-{:.2}: n {:4} mean |V Σ∇W| {:.3} 1/m, mean speed {:.3} m/s",
                b as f32 * 0.25,
                (b + 1) as f32 * 0.25,
                n,
                g / *n as f64,
                v / *n as f64
            );
        }
    }
    Ok(())
}
