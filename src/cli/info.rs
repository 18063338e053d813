//! `fountain info`: what a recording holds.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The recording: an MCAP file or a rosbag2 bag directory.
    pub file: PathBuf,
    /// Also print the recorded scene text.
    #[arg(long)]
    pub scene: bool,
    /// Rewrite a bag directory's metadata.yaml from what its MCAP file holds (after a
    /// crash; as `ros2 bag reindex`).
    #[arg(long)]
    pub reindex: bool,
}

pub(super) fn info(args: InfoArgs) -> Result<()> {
    use fountain::transport::mcap::Recording;
    let rec = Recording::open(&args.file)?;
    rec.require_fountain_topics(&args.file)?;
    if args.reindex {
        // `ros2 bag reindex` for a bag whose recorder was killed: metadata.yaml again,
        // from what the MCAP file holds.
        if !args.file.is_dir() {
            anyhow::bail!(
                "--reindex rewrites a bag directory's metadata.yaml; {} is a file",
                args.file.display()
            );
        }
        let mcap = fountain::transport::bag::mcap_of(&args.file)?;
        let name = mcap
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let info = rec.bag_info(name);
        info.write(&args.file)?;
        println!(
            "wrote {} ({} topics, {} messages)",
            args.file
                .join(fountain::transport::bag::METADATA_FILE)
                .display(),
            info.topics.len(),
            info.topics.iter().map(|t| t.count).sum::<u64>()
        );
    }
    let topics = rec.topics();
    let (t0, t1) = topics
        .values()
        .fold((u64::MAX, 0), |(a, b), t| (a.min(t.2), b.max(t.3)));
    println!("file:      {}", args.file.display());
    println!("size:      {} bytes", rec.file_len);
    println!(
        "state:     {}",
        if let Some(d) = &rec.damage {
            format!("damaged: {d}; read up to it")
        } else if rec.unfinished {
            "unfinished (no summary: read by scanning; the last chunk may be lost)".into()
        } else {
            "complete".into()
        }
    );
    if args.file.is_dir() && !args.reindex {
        let holds = rec.messages.len() as u64;
        match fountain::transport::bag::stated_message_count(&args.file) {
            Some(n) if n == holds => println!("bag:       metadata.yaml lists {n} messages"),
            Some(n) => println!(
                "bag:       metadata.yaml lists {n} messages, the file holds {holds}: stale (a killed recorder?); `fountain info --reindex {}` rewrites it",
                args.file.display()
            ),
            None => println!("bag:       no readable metadata.yaml"),
        }
    }
    let md = |k: &str| rec.metadata.get(k).map(String::as_str).unwrap_or("?");
    println!("scene:     {}", md("scene_path"));
    println!("seed:      {}", md("seed"));
    println!(
        "sums:      {} (the neighbour sums it ran on)",
        md("simd_path")
    );
    println!("version:   fountain {}", md("fountain_version"));
    println!("time base: {}", md("time_base"));
    println!("messages:  {}", rec.messages.len());
    let codecs: Vec<&str> = rec
        .chunk_compression
        .iter()
        .map(|c| if c.is_empty() { "none" } else { c })
        .collect();
    println!("chunks:    {} compression", codecs.join(", "));
    if let Some(sm) = rec.summary {
        println!(
            "summary:   {} messages, {} chunks, {} channels",
            sm.messages, sm.chunks, sm.channels
        );
    }
    if t1 >= t0 {
        println!("duration:  {:.3} s", (t1 - t0) as f64 * 1e-9);
    }
    println!("topics:");
    for (topic, (ty, n, _, _)) in &topics {
        println!("  {topic:<24} {n:>8} msgs  {ty}");
    }
    if args.scene {
        println!("--- scene ---\n{}", md("scene"));
    }
    Ok(())
}
