//! The `fountain` binary: parses the command line and dispatches to [`cli`]; the exit
//! code is set here, in one place.

mod cli;

use clap::Parser;

use cli::Cli;

fn main() -> std::process::ExitCode {
    // rcl's rule: `--ros-args` starts ROS arguments, a `--` ends them; clap sees the rest.
    let (mut plain, ros) = fountain::ros_args::split_command_line(std::env::args_os());
    // `ros2 run fountain fountain --ros-args ...` (nothing but ROS arguments) is the node.
    if plain.len() == 1 && ros.is_some() {
        plain.push("run".into());
    }
    let cli = Cli::parse_from(plain);
    // The one place the exit code is set; errors are printed once each (a cause whose
    // text its context already quotes is not repeated).
    match cli::execute(cli, ros) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {}", error_text(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// An error and its causes, each cause on its own line unless the text before already
/// contains it (thiserror messages quote their source).
fn error_text(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    let causes: Vec<String> = e
        .chain()
        .skip(1)
        .map(|c| c.to_string())
        .filter(|c| !c.is_empty())
        .collect();
    let mut shown = text.clone();
    let mut extra = Vec::new();
    for c in causes {
        if !shown.contains(&c) {
            shown.push_str(&c);
            extra.push(c);
        }
    }
    if !extra.is_empty() {
        text.push_str("\n\nCaused by:");
        for c in extra {
            text.push_str("\n    ");
            text.push_str(&c);
        }
    }
    text
}
