//! The default fountain's jittered jet over several seeds, for one setting: the jet height
//! (mean over the run's second half), filled volume and mean compression of every seed,
//! and their mean and spread. One seed's jet scatters by about 3 % from one setting to
//! another, so settings are compared over seeds (docs/BENCHMARKS.md, "Real time"), and
//! each against the law on the same faucet without jitter (`law=1`: the steady apex of
//! the pump's lowest and highest speed against `height + v²/2g`).
//! `cargo run --release --example seeds -- full=1 substeps=4`. Keys: `full` (1: the full
//! solve, `SceneParams::full_solve`), `substeps`, `max_cfl`, `frames` (default 600),
//! `seeds` (how many, from 1; default 6), `law`; `scene=FILE` replaces config/fountain.toml.

use fountain::physics::{jet_apex, jet_frames, observe};

#[path = "common/args.rs"]
mod args;

fn main() -> anyhow::Result<()> {
    let mut scene = fountain::config::load_scene("config/fountain.toml")?.sim;
    let (mut full, mut frames, mut seeds, mut law) = (false, 600, 6, false);
    args::apply(&mut scene, |s, k, f| {
        match k {
            "full" => full = f != 0.0,
            "substeps" => s.time.substeps = f as u32,
            "max_cfl" => s.time.max_cfl = f,
            "frames" => frames = f as u64,
            "seeds" => seeds = f as u64,
            "law" => law = f != 0.0,
            _ => anyhow::bail!("unknown key `{k}`"),
        }
        Ok(())
    })?;
    if full {
        scene = scene.full_solve();
    }
    let what = format!(
        "{}, {} substeps, max_cfl {}",
        if full { "full solve" } else { "as shipped" },
        scene.time.substeps,
        scene.time.max_cfl
    );
    if law {
        let (low, high) = (
            scene.fountain.speed,
            scene.fountain.speed + scene.fountain.jitter,
        );
        for speed in [low, high] {
            let mut s = scene.clone();
            s.fountain.speed = speed;
            s.fountain.jitter = 0.0;
            let j = jet_apex(s, jet_frames(speed))?;
            println!(
                "{what}: {speed} m/s without jitter: apex {:.3} m, ballistic {:.3} m ({:+.2} %)",
                j.apex,
                j.ballistic,
                100.0 * j.error()
            );
        }
        return Ok(());
    }
    let mut jets = Vec::new();
    for seed in 1..=seeds {
        let mut s = scene.clone();
        s.seed = seed;
        let started = std::time::Instant::now();
        let o = observe(s, frames)?;
        let jet = o
            .jet
            .ok_or_else(|| anyhow::anyhow!("the scene has no faucet"))?;
        println!(
            "{what}, seed {seed}: jet {jet:.4} m, volume {:.4} m³, mean compression {:.5} %, {:.1} s",
            o.volume,
            o.mean_error,
            started.elapsed().as_secs_f64()
        );
        jets.push(jet);
    }
    let n = jets.len() as f64;
    let mean = jets.iter().sum::<f64>() / n;
    let sd = (jets.iter().map(|j| (j - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    println!("{what}: jet over {seeds} seeds {mean:.4} m (sd {sd:.3} m)");
    Ok(())
}
