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
    Density, FrameHeader, InputHeader, InputPublisher, Iox2Sink, LAYOUT_VERSION, Note, PumpCommand,
    ServiceNames, note_service, pump_service,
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
    let c = config(&p).iox2;
    let mut pump = InputPublisher::create(&pump_service(&peer, &names.pump, &c).unwrap()).unwrap();
    let mut note = InputPublisher::create(&note_service(&peer, &names.note, &c).unwrap()).unwrap();
    let density = density_subscriber(&peer, &names);
    let cmd = |mode, speed| PumpCommand {
        mode,
        speed,
        jitter: 0.0,
        reserved: 0,
    };
    pump.send(cmd(1, 2.5)).unwrap();
    assert!(node.turn());
    let d = *density.receive().unwrap().unwrap().payload();
    assert_eq!((d.pump_speed, d.rejected_inputs), (2.5, 0));

    // Invalid: a NaN speed, an unknown mode, a pitch above 127. Refused and counted;
    // the pump holds.
    pump.send(cmd(1, f32::NAN)).unwrap();
    pump.send(cmd(9, 1.0)).unwrap();
    note.send(Note {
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
    pump.send(cmd(1, 3.75)).unwrap();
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

fn cmd(mode: u32, speed: f32) -> PumpCommand {
    PumpCommand {
        mode,
        speed,
        jitter: 0.0,
        reserved: 0,
    }
}

/// What the node counted for `source`: (accepted, rejected, dropped).
fn counts(node: &Node<MockClock>, source: &str) -> (u64, u64, u64) {
    let st = node.status();
    let rejected = st
        .rejected_by_reason
        .iter()
        .filter(|(k, _)| k.starts_with(&format!("{source}: ")))
        .map(|(_, n)| *n as u64)
        .sum();
    let dropped = st
        .inputs
        .dropped_by_reason
        .get(&format!("{source}: queue overflow"));
    (
        st.inputs.accepted.get(source).copied().unwrap_or(0),
        rejected,
        dropped.copied().unwrap_or(0),
    )
}

#[test]
fn a_flood_is_accounted_for_exactly_accepted_rejected_and_dropped() {
    // Before issue 17's counters, the samples beyond the node's 16-sample queue were
    // lost without a trace: only accepted + rejected could be seen, far below what was
    // sent. Now each publisher's sequence numbers give the gaps, and the three add up.
    let p = prefix("flood");
    let names = ServiceNames::new(&p);
    let mut node = node_with_sink(&p);
    let peer = iox2_node();
    let c = config(&p).iox2;
    let pump_factory = pump_service(&peer, &names.pump, &c).unwrap();
    let note_factory = note_service(&peer, &names.note, &c).unwrap();
    let mut sent_pump = 0;
    let mut sent_note = 0;
    // Two pump publishers one after the other (the first goes away with nothing
    // unread), and one note publisher, each sending 100 samples between two polls.
    for round in 0..2 {
        let mut pump = InputPublisher::create(&pump_factory).unwrap();
        let mut note = InputPublisher::create(&note_factory).unwrap();
        for burst in 0..5 {
            for i in 0..100 {
                // Every third one invalid (a NaN speed, a pitch above 127).
                let bad = i % 3 == 0;
                pump.send(cmd(1, if bad { f32::NAN } else { 1.0 + i as f32 * 0.01 }))
                    .unwrap();
                note.send(Note {
                    pitch: if bad { 300.0 } else { 60.0 },
                    loudness: 1.0,
                    ..Default::default()
                })
                .unwrap();
            }
            sent_pump += 100;
            sent_note += 100;
            assert!(node.turn(), "round {round}, burst {burst}");
        }
        assert!(node.turn());
    }
    for (source, sent) in [(&names.pump, sent_pump), (&names.note, sent_note)] {
        let (accepted, rejected, dropped) = counts(&node, source);
        println!(
            "{source}: {sent} sent, {accepted} accepted, {rejected} rejected, {dropped} dropped"
        );
        assert_eq!(accepted + rejected + dropped, sent, "{source}");
        // Each poll reads at most the 16 queued: 16 a burst of 100.
        assert_eq!(accepted + rejected, 10 * 16, "{source}");
        assert_eq!(dropped, sent - 160, "{source}");
    }
    let st = node.status();
    assert_eq!(st.inputs.dropped, (sent_pump - 160) + (sent_note - 160));
    // /diagnostics carries them.
    let d = fountain::msgs::build::diagnostics_message(
        node.frame(),
        st,
        0.0,
        fountain::msgs::Header::default(),
    );
    let loop_status = d
        .status
        .iter()
        .find(|s| s.name == "fountain: loop")
        .unwrap();
    let value = |k: &str| {
        let kv = loop_status.values.iter().find(|kv| kv.key == k);
        kv.map(|kv| kv.value.clone())
            .unwrap_or_else(|| panic!("no {k} in {:?}", loop_status.values))
    };
    assert_eq!(value("dropped_inputs"), st.inputs.dropped.to_string());
    assert_eq!(
        value(&format!("dropped {}: queue overflow", names.pump)),
        (sent_pump - 160).to_string()
    );
    assert_eq!(
        value(&format!("accepted {}", names.note)),
        counts(&node, &names.note).0.to_string()
    );
}

#[test]
fn samples_out_of_sequence_or_of_another_layout_version_are_refused() {
    let p = prefix("sequence");
    let names = ServiceNames::new(&p);
    let mut node = node_with_sink(&p);
    let peer = iox2_node();
    let factory = pump_service(&peer, &names.pump, &config(&p).iox2).unwrap();
    let publisher = factory.publisher_builder().create().unwrap();
    let send = |header: InputHeader, speed: f32| {
        let mut s = publisher.loan_uninit().unwrap();
        *s.user_header_mut() = header;
        s.write_payload(cmd(1, speed)).send().unwrap();
    };
    send(InputHeader::new(5), 2.0); // 0..=4 lost
    send(InputHeader::new(5), 2.5); // a repeat
    send(InputHeader::new(3), 2.5); // goes back
    send(
        InputHeader {
            layout_version: 1,
            ..InputHeader::new(6)
        },
        2.5,
    );
    send(InputHeader::new(u64::MAX), 3.0); // a lie: counted as lost, never a panic
    assert!(node.turn());
    let st = node.status();
    let reasons: Vec<_> = st.rejected_by_reason.keys().cloned().collect();
    assert_eq!(
        st.rejected_by_reason
            .get(&format!("{}: out of sequence", names.pump)),
        Some(&2),
        "{reasons:?}"
    );
    assert_eq!(
        st.rejected_by_reason
            .get(&format!("{}: layout version", names.pump)),
        Some(&1),
        "{reasons:?}"
    );
    assert_eq!(st.inputs.accepted.get(&names.pump), Some(&2));
    assert_eq!(st.inputs.dropped, 5 + (u64::MAX - 6));
    assert_eq!(node.world().pump().speed, 3.0);
}

#[test]
fn a_peer_with_the_old_input_layout_is_refused_with_the_reason() {
    // Layout 1 had no user header on pump and note: iceoryx2 refuses to match the two.
    let p = prefix("old_layout");
    let names = ServiceNames::new(&p);
    let _node = node_with_sink(&p);
    let peer = iox2_node();
    let old = peer
        .service_builder(&ServiceName::new(&names.pump).unwrap())
        .publish_subscribe::<PumpCommand>()
        .open();
    assert!(old.is_err(), "an old-layout peer opened the pump service");
    // An old peer that made the service first: the node says why it cannot start.
    let p = prefix("old_layout_first");
    let names = ServiceNames::new(&p);
    let _old = peer
        .service_builder(&ServiceName::new(&names.note).unwrap())
        .publish_subscribe::<Note>()
        .open_or_create()
        .unwrap();
    let e = Iox2Sink::create(&config(&p), &small_world()).unwrap_err();
    let e = e.to_string();
    assert!(
        e.contains("FountainInputHeader") && e.contains(&names.note),
        "{e}"
    );
}
