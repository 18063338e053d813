//! Reads the fountain's frames from shared memory in another process: blocks on the
//! `frame_ready` event through a WaitSet, then takes the newest `particles` sample.
//!
//! ```text
//! cargo run --release --example iox2_reader -- [PREFIX] [FRAMES]
//! ```
//! `PREFIX` is the node's `iox2.prefix` (default `fountain`); `FRAMES` stops after that
//! many frames (default: run until Ctrl-C). Prints one line per frame: step, particle
//! count, frames lost since the previous one (a slow reader loses the oldest frames; the
//! gap in `step` counts them) and the jet height (highest particle z).

use std::process::ExitCode;
use std::time::Duration;

use fountain::frame::Particle;
use fountain::transport::iox2::{FrameHeader, ServiceNames};
use iceoryx2::prelude::*;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("iox2_reader: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let prefix = args.next().unwrap_or_else(|| "fountain".into());
    let frames: Option<u64> = match args.next() {
        Some(s) => Some(s.parse().map_err(|e| format!("FRAMES {s:?}: {e}"))?),
        None => None,
    };
    let names = ServiceNames::new(&prefix);
    let node = NodeBuilder::new().create::<ipc::Service>()?;
    // The node may not be up yet: retry opening for a few seconds.
    let open = || -> Result<_, Box<dyn std::error::Error>> {
        node.service_builder(&ServiceName::new(&names.particles)?)
            .publish_subscribe::<[Particle]>()
            .user_header::<FrameHeader>()
            .open()
            .map_err(|e| format!("open {}: {e:?}", names.particles).into())
    };
    let mut service = open();
    for _ in 0..100 {
        if service.is_ok() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
        service = open();
    }
    let subscriber = service?.subscriber_builder().create()?;
    let listener = node
        .service_builder(&ServiceName::new(&names.frame_ready)?)
        .event()
        .open()
        .map_err(|e| format!("open {}: {e:?}", names.frame_ready))?
        .listener_builder()
        .create()?;
    let waitset = WaitSetBuilder::new().create::<ipc::Service>()?;
    let _guard = waitset.attach_notification(&listener)?;
    let mut last_step: Option<u64> = None;
    let mut seen = 0u64;
    let mut lost_total = 0u64;
    let mut failure: Option<String> = None;
    waitset.wait_and_process(|_| {
        // Drain the wake-ups, then every queued frame: print the newest.
        let _ = listener.try_wait(|_| {});
        loop {
            let sample = match subscriber.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    failure = Some(format!("receive: {e:?}"));
                    return CallbackProgression::Stop;
                }
            };
            let h = *sample.user_header();
            let lost = last_step.map_or(0, |l| h.step.saturating_sub(l + 1));
            lost_total += lost;
            last_step = Some(h.step);
            let height = sample
                .payload()
                .iter()
                .map(|p| p.z)
                .fold(f32::NEG_INFINITY, f32::max);
            println!(
                "step {} particles {} lost {} (total {}) jet height {:.3} m",
                h.step,
                sample.payload().len(),
                lost,
                lost_total,
                height
            );
            seen += 1;
            if frames.is_some_and(|n| seen >= n) {
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    })?;
    match failure {
        Some(f) => Err(f.into()),
        None => Ok(()),
    }
}
