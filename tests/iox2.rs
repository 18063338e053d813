//! The iceoryx2 adapter in one process: the node loop (mock clock, not paced) publishes
//! frames a Rust subscriber receives intact, and commands from a Rust writer go through
//! the node's validation (valid ones applied, invalid ones counted); the note publisher
//! of `fountain notes --transport iox2` drives the pump. Each test has its own prefix;
//! no other process is started.

use std::time::Duration;

use fountain::config::NodeConfig;
use fountain::config::node::PacingConfig;
use fountain::frame::Particle;
use fountain::music::{self, NoteSink};
use fountain::node::{MockClock, Node, NodeOptions};
use fountain::sim::World;
use fountain::transport::iox2::{
    Density, FrameHeader, Iox2Sink, LAYOUT_VERSION, Note, PumpCommand, ServiceNames,
};
use fountain::transport::iox2_notes::Iox2NoteSink;
use iceoryx2::prelude::*;

fn small_world() -> World {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/small.toml");
    World::new(fountain::config::load_scene(path).unwrap().sim).unwrap()
}

fn config(prefix: &str) -> NodeConfig {
    let mut config = NodeConfig::default();
    config.iox2.prefix = prefix.into();
    config
}

fn node_with_sink(prefix: &str) -> Node<MockClock> {
    let world = small_world();
    let sink = Iox2Sink::create(&config(prefix), &world).unwrap();
    let options = NodeOptions {
        pacing: PacingConfig {
            real_time: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut node = Node::new(world, MockClock::default(), options);
    node.add_sink(Box::new(sink));
    node
}

/// Unique per process and test: nextest runs each test in its own process, and other
/// runs (or the Python peers) may be using iceoryx2 at the same time.
fn prefix(test: &str) -> String {
    format!("fountain_rs_{}_{test}", std::process::id())
}

fn iox2_node() -> iceoryx2::node::Node<ipc::Service> {
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap()
}

fn density_subscriber(
    node: &iceoryx2::node::Node<ipc::Service>,
    names: &ServiceNames,
) -> iceoryx2::port::subscriber::Subscriber<ipc::Service, Density, ()> {
    node.service_builder(&ServiceName::new(&names.density).unwrap())
        .publish_subscribe::<Density>()
        .open()
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap()
}

#[test]
fn a_reader_receives_every_frame_as_the_node_has_it() {
    let p = prefix("frames");
    let names = ServiceNames::new(&p);
    let mut node = node_with_sink(&p);
    let reader = iox2_node();
    let sub = reader
        .service_builder(&ServiceName::new(&names.particles).unwrap())
        .publish_subscribe::<[Particle]>()
        .user_header::<FrameHeader>()
        .open()
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let density = density_subscriber(&reader, &names);
    let mut reference = small_world();
    let mut expected = vec![Particle::default(); reference.len()];
    // `step` is the index of the step just taken: 0 for the first.
    for step in 0..3u64 {
        assert!(node.turn());
        let s = sub.receive().unwrap().expect("a frame per step");
        let h = *s.user_header();
        assert_eq!(h.step, step);
        assert_eq!(h.layout_version, LAYOUT_VERSION);
        assert_eq!(h.particle_count as usize, node.world().len());
        assert_eq!(h.sim_time_ns, node.frame().sim_time_ns());
        assert_eq!(h.pump_speed, node.frame().diagnostics.pump_speed);
        assert_eq!(s.payload().len(), node.world().len());
        // The same as the node's own frame, and as an independent world stepped alike
        // (no inputs: the frames are a pure function of scene and seed).
        assert_eq!(s.payload(), &node.frame().particles[..]);
        reference.step();
        fountain::frame::write_particles(&reference, &mut expected);
        assert!(
            s.payload()
                .iter()
                .zip(&expected)
                .all(|(a, b)| a.x.to_bits() == b.x.to_bits()
                    && a.y.to_bits() == b.y.to_bits()
                    && a.z.to_bits() == b.z.to_bits()),
            "step {step}: positions differ from an independent run"
        );
        drop(s);
        assert!(sub.receive().unwrap().is_none(), "one frame per step");
        let d = *density
            .receive()
            .unwrap()
            .expect("a density per step")
            .payload();
        let f = &node.frame().diagnostics;
        assert_eq!(d.step, step);
        assert_eq!(d.particle_count as usize, node.world().len());
        assert_eq!(d.mean_density, f.mean_density);
        assert_eq!(d.max_error, f.max_error);
        assert_eq!(d.solver_iterations, f.iterations);
        assert_eq!(d.rejected_inputs, 0);
    }
}

#[test]
fn pump_commands_are_validated_by_the_node() {
    let p = prefix("commands");
    let names = ServiceNames::new(&p);
    let mut node = node_with_sink(&p);
    let peer = iox2_node();
    let pump = peer
        .service_builder(&ServiceName::new(&names.pump).unwrap())
        .publish_subscribe::<PumpCommand>()
        .open()
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let note = peer
        .service_builder(&ServiceName::new(&names.note).unwrap())
        .publish_subscribe::<Note>()
        .open()
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let density = density_subscriber(&peer, &names);
    let cmd = |mode, speed| PumpCommand {
        mode,
        speed,
        jitter: 0.0,
        reserved: 0,
    };
    pump.send_copy(cmd(1, 2.5)).unwrap();
    assert!(node.turn());
    let d = *density.receive().unwrap().unwrap().payload();
    assert_eq!((d.pump_speed, d.rejected_inputs), (2.5, 0));

    // Invalid: a NaN speed, an unknown mode, a pitch above 127. Refused and counted;
    // the pump holds.
    pump.send_copy(cmd(1, f32::NAN)).unwrap();
    pump.send_copy(cmd(9, 1.0)).unwrap();
    note.send_copy(Note {
        pitch: 300.0,
        loudness: 1.0,
        ..Default::default()
    })
    .unwrap();
    assert!(node.turn());
    assert_eq!(node.status().rejected_inputs, 3);
    let d = *density.receive().unwrap().unwrap().payload();
    assert_eq!((d.pump_speed, d.rejected_inputs), (2.5, 3));
    assert_eq!(node.world().pump().speed, 2.5);

    // A valid one after them still applies.
    pump.send_copy(cmd(1, 3.75)).unwrap();
    assert!(node.turn());
    let d = *density.receive().unwrap().unwrap().payload();
    assert_eq!((d.pump_speed, d.rejected_inputs), (3.75, 3));
}

#[test]
fn the_note_publisher_drives_the_pump() {
    let p = prefix("notes");
    let names = ServiceNames::new(&p);
    let mut node = node_with_sink(&p);
    let reader = iox2_node();
    let density = density_subscriber(&reader, &names);
    // The node's note subscriber exists already: no waiting.
    let mut notes = Iox2NoteSink::create(&config(&p), Duration::from_secs(5)).unwrap();
    let mapping = node.music().mapping();
    for pitch in [60.0, 72.0] {
        let n = music::Note {
            time: 0.0,
            pitch,
            loudness: 1.0,
            duration: 0.0,
        };
        notes.send(&n).unwrap();
        let want = mapping.pitch_speed(pitch);
        // The slew limit ramps the pump to the note's speed in a few steps.
        let mut got = Vec::new();
        for _ in 0..60 {
            assert!(node.turn());
            got.push(density.receive().unwrap().unwrap().payload().pump_speed);
            if *got.last().unwrap() == want {
                break;
            }
        }
        assert_eq!(got.last(), Some(&want), "pitch {pitch}: pump went {got:?}");
        assert!(
            got.windows(2).all(|w| w[0] <= w[1]),
            "a rising note ramps up: {got:?}"
        );
    }
    // A note that fails validation is refused before it is sent.
    let bad = music::Note {
        time: 0.0,
        pitch: f32::NAN,
        loudness: 1.0,
        duration: 0.0,
    };
    assert!(matches!(
        notes.send(&bad),
        Err(music::SinkError::Rejected(2, _))
    ));
    assert_eq!(notes.sent(), 2);
    assert!(node.turn());
    assert_eq!(node.status().rejected_inputs, 0);
}

#[test]
fn a_note_publisher_started_first_finds_the_node() {
    // `fountain notes` may come up before the node: it creates the note service with
    // the node's settings, and the node opens it.
    let p = prefix("notes_first");
    let config = config(&p);
    let mut notes = Iox2NoteSink::create(&config, Duration::from_millis(50)).unwrap();
    let mut node = node_with_sink(&p);
    let n = music::Note {
        time: 0.0,
        pitch: 84.0,
        loudness: 1.0,
        duration: 0.0,
    };
    notes.send(&n).unwrap();
    let want = node.music().mapping().pitch_speed(84.0);
    for _ in 0..60 {
        assert!(node.turn());
    }
    assert_eq!(node.world().pump().speed, want);
}

#[test]
fn notes_with_a_bad_prefix_or_transport_fail_clearly() {
    let dir = std::env::temp_dir().join(format!("fountain_iox2_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let score = dir.join("one.toml");
    std::fs::write(&score, "[[notes]]\ntime = 0.0\npitch = 60\n").unwrap();
    // Both fail before anything is published or waited for.
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_fountain"))
            .arg("notes")
            .arg("score")
            .arg(&score)
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(!err.contains("panicked"), "{err}");
        err
    };
    let err = run(&["--transport", "iox2", "--iox2-prefix", "no spaces here"]);
    assert!(
        err.contains("prefix") && err.contains("no spaces here"),
        "{err}"
    );
    let err = run(&["--transport", "pigeon"]);
    assert!(err.contains("pigeon") && err.contains("iox2"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
