//! A score in the scene drives the pump: deterministically, and in
//! `config/musical_fountain.toml` a higher note throws the jet higher. Also measures how
//! soon the jet responds to a note (printed; run with `--nocapture` to see it).

use std::path::Path;

use fountain::config::{Scene, SceneError, load_scene, parse_scene};
use fountain::music::{Conductor, Note};
use fountain::sim::World;

/// Steps `world` with its conductor; calls `each` after every step.
fn play(scene: Scene, steps: u64, mut each: impl FnMut(&World, &Conductor)) -> World {
    let mut conductor =
        Conductor::from_scene(&scene.music, &scene.sim).expect("the scene has a score");
    let mut world = World::new(scene.sim).unwrap();
    for _ in 0..steps {
        let t = world.time();
        world.set_pump(conductor.advance(t)).unwrap();
        world.step();
        each(&world, &conductor);
    }
    world
}

/// The jet's height: the highest particle above the faucet but a few of spray (the
/// project's one jet measure, `physics::jet_height`), m.
fn jet_top(world: &World) -> f32 {
    fountain::physics::jet_height(world) as f32
}

#[test]
fn the_musical_fountain_plays_a_rising_and_falling_scale() {
    let scene = load_scene("config/musical_fountain.toml").unwrap();
    let pitches: Vec<f32> = scene.music.notes.iter().map(|n| n.pitch).collect();
    let top = pitches.iter().position(|&p| p == 72.0).unwrap();
    assert!(top >= 4 && top + 5 < pitches.len(), "{pitches:?}");
    assert!(
        pitches[..=top].windows(2).all(|w| w[1] > w[0]),
        "rises: {pitches:?}"
    );
    let falling: Vec<_> = pitches[top..].iter().filter(|p| **p >= 0.0).collect();
    assert!(
        falling.windows(2).all(|w| w[1] < w[0]),
        "falls: {pitches:?}"
    );
}

#[test]
fn a_higher_note_throws_the_jet_higher_in_the_musical_fountain() {
    let scene = load_scene("config/musical_fountain.toml").unwrap();
    let rising: Vec<Note> = scene
        .music
        .notes
        .iter()
        .copied()
        .take_while(|n| n.pitch < 72.0)
        .chain(scene.music.notes.iter().copied().find(|n| n.pitch == 72.0))
        .collect();
    let end = rising.last().unwrap().time + 1.0;
    let steps = (end / scene.sim.time.dt as f64).round() as u64;
    // the jet's top in the second half of each note: the water it throws takes v/g ≈ 1 s
    // to climb, so the first half still shows the note before
    let mut tops = vec![0.0f32; rising.len()];
    play(scene, steps, |w, _| {
        let t = w.time();
        for (i, n) in rising.iter().enumerate() {
            if t > n.time + 0.5 && t <= n.time + 1.0 {
                tops[i] = tops[i].max(jet_top(w));
            }
        }
    });
    let table: Vec<String> = rising
        .iter()
        .zip(&tops)
        .map(|(n, h)| format!("{}: {h:.2} m", n.pitch))
        .collect();
    println!("jet top per note: {}", table.join(", "));
    let (low, high) = (tops[0], *tops.last().unwrap());
    assert!(
        high > low + 1.5,
        "C5 reached {high} m, C4 {low} m: {table:?}"
    );
    for w in tops.windows(2) {
        assert!(
            w[1] > w[0] - 0.25,
            "a higher note gave a lower jet: {table:?}"
        );
    }
}

/// Positions as bits, and the pump speed of every step.
fn record(threads: usize, steps: u64) -> (Vec<[u32; 3]>, Vec<u32>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let scene = load_scene("config/musical_fountain.toml").unwrap();
    let mut speeds = Vec::new();
    let world = pool.install(|| {
        play(scene, steps, |w, c| {
            assert_eq!(
                w.diagnostics().pump_speed,
                c.speed(),
                "the step used the score"
            );
            speeds.push(c.speed().to_bits());
        })
    });
    let pos = world
        .positions_by_id()
        .iter()
        .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
        .collect();
    (pos, speeds)
}

#[test]
fn a_score_in_the_scene_gives_the_same_speeds_and_bit_identical_positions() {
    // 70 steps, 1.17 s: the ramp from the idle speed, C4, and the change to D4 at 1 s
    let (pos, speeds) = record(1, 70);
    let distinct: std::collections::BTreeSet<_> = speeds.iter().collect();
    assert!(distinct.len() >= 5, "the pump must have followed the score");
    let (pos2, speeds2) = record(1, 70);
    assert_eq!(speeds, speeds2);
    assert!(pos == pos2, "two runs differ");
    let (pos3, speeds3) = record(2, 70);
    assert_eq!(speeds, speeds3);
    assert!(pos == pos3, "two threads differ from one");
}

#[test]
fn the_jet_responds_to_a_note_within_a_step_and_its_top_follows() {
    // C4 for 1 s, then C5 (the change), against C4 held: the first step where the
    // particles differ is when the jet responds; when the top of the jet differs, the
    // new water has overtaken the old.
    let mut base = load_scene("config/musical_fountain.toml").unwrap();
    let dt = base.sim.time.dt as f64;
    let change_at = 1.0;
    base.music.notes = vec![Note {
        time: 0.0,
        pitch: 60.0,
        loudness: 1.0,
        duration: 0.0,
    }];
    let mut changed = base.clone();
    changed.music.notes.push(Note {
        time: change_at,
        pitch: 72.0,
        loudness: 1.0,
        duration: 0.0,
    });
    let steps = 150;
    let trace = |scene: Scene| {
        let mut out = Vec::new();
        play(scene, steps, |w, c| {
            out.push((w.time(), c.speed(), w.positions_by_id(), jet_top(w)))
        });
        out
    };
    let (a, b) = (trace(base), trace(changed));
    // the step that starts at or after the note: its index k has time k·dt
    let note_step = (change_at / dt - 1e-9).ceil() as usize;
    let first = |f: &dyn Fn(usize) -> bool| (0..steps as usize).find(|&k| f(k));
    let pump = first(&|k| a[k].1 != b[k].1).expect("the pump changed");
    let target = 12.0;
    let full = first(&|k| b[k].1 == target).expect("the pump reached C5's speed");
    let moved = first(&|k| a[k].2 != b[k].2).expect("the particles responded");
    let top = first(&|k| (b[k].3 - a[k].3) > 0.05).expect("the jet top rose");
    let ms = |k: usize| (k as f64 - note_step as f64 + 1.0) * dt * 1e3;
    println!(
        "note at step {note_step} (t = {:.4} s): pump moves in step {pump}, reaches {target} m/s \
         after step {full} ({:.0} ms); particles differ after step {moved} ({:.1} ms); jet top \
         +5 cm after step {top} ({:.0} ms)",
        note_step as f64 * dt,
        ms(full),
        ms(moved),
        ms(top),
    );
    assert_eq!(pump, note_step, "the pump moves in the note's first step");
    assert_eq!(
        moved, note_step,
        "that step already moves the water in the faucet"
    );
    // 7 → 12 m/s at 30 m/s² is 1/6 s: 10 steps
    assert_eq!(full, note_step + 9);
    assert!(
        top > moved && (top - note_step) as f64 * dt < 1.0,
        "top after {top}"
    );
}

fn vlq(mut v: u32) -> Vec<u8> {
    let mut out = vec![(v & 0x7f) as u8];
    v >>= 7;
    while v > 0 {
        out.insert(0, (v & 0x7f) as u8 | 0x80);
        v >>= 7;
    }
    out
}

/// Format 0, 96 ticks a beat at the default 120 bpm: C4 for a beat, E4 for a beat.
fn two_notes() -> Vec<u8> {
    let mut body = Vec::new();
    for (delta, ev) in [
        (0, [0x90, 60, 100]),
        (96, [0x80, 60, 0]),
        (0, [0x90, 64, 127]),
        (96, [0x80, 64, 0]),
    ] {
        body.extend(vlq(delta));
        body.extend(ev);
    }
    body.extend([0x00, 0xff, 0x2f, 0x00]);
    let mut f = b"MThd".to_vec();
    f.extend([0, 0, 0, 6, 0, 0, 0, 1, 0, 96]);
    f.extend(b"MTrk");
    f.extend((body.len() as u32).to_be_bytes());
    f.extend(body);
    f
}

#[test]
fn a_midi_file_in_a_scene_is_found_beside_the_scene_and_played() {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("music_scene_midi");
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(d.join("tunes")).unwrap();
    std::fs::write(d.join("tunes/two.mid"), two_notes()).unwrap();
    let base = std::fs::read_to_string("config/musical_fountain.toml").unwrap();
    let without_notes = base.split("[[music.notes]]").next().unwrap();
    let scene_path = d.join("dance.toml");
    std::fs::write(
        &scene_path,
        format!("{without_notes}midi = \"tunes/two.mid\"\ntrack = 0\n"),
    )
    .unwrap();
    let scene = load_scene(&scene_path).unwrap();
    assert_eq!(scene.music.midi, None, "replaced by its notes");
    let got: Vec<_> = scene
        .music
        .notes
        .iter()
        .map(|n| (n.time, n.pitch))
        .collect();
    assert_eq!(got, vec![(0.0, 60.0), (0.5, 64.0), (1.0, -1.0)]);
    World::new(scene.sim).unwrap();

    std::fs::write(d.join("tunes/two.mid"), b"not a midi file").unwrap();
    let e = load_scene(&scene_path).unwrap_err();
    assert!(matches!(e, SceneError::Midi { .. }), "{e}");
    let m = e.to_string();
    assert!(m.contains("dance.toml") && m.contains("two.mid"), "{m}");
    std::fs::remove_file(d.join("tunes/two.mid")).unwrap();
    let m = load_scene(&scene_path).unwrap_err().to_string();
    assert!(m.contains("cannot read MIDI file"), "{m}");
}

#[test]
fn a_broken_music_table_names_the_key() {
    let cases = [
        ("[music]\npitch_high = 10.0\n", "music.pitch_high"),
        ("[music]\nslew_rate = -1.0\n", "music.slew_rate"),
        ("[music]\nspeed_high = 300.0\n", "music.speed_high"),
        ("[music]\ntempo = 3\n", "tempo"),
        (
            "[[music.notes]]\ntime = 0.0\npitch = 60\nloudness = 2.0\n",
            "music.notes[0].loudness",
        ),
        ("[[music.notes]]\ntime = 0.0\n", "pitch"),
        (
            "[music]\nmidi = \"a.mid\"\n[[music.notes]]\ntime = 0.0\npitch = 60\n",
            "music.midi",
        ),
    ];
    for (text, key) in cases {
        let e = parse_scene(text, Path::new("broken.toml")).unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("broken.toml") && m.contains(key),
            "{text:?}: {m}"
        );
    }
}

#[test]
fn simulate_plays_the_score_and_prints_the_jet_per_note() {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_fountain"))
        .args([
            "simulate",
            "--scene",
            "config/musical_fountain.toml",
            "--steps",
            "65",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    while child.try_wait().unwrap().is_none() {
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("simulate did not finish in 300 s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let rows: Vec<Vec<&str>> = err
        .lines()
        .filter(|l| l.matches('|').count() == 3 && !l.contains("pitch"))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    assert_eq!(rows.len(), 2, "C4, then D4 from 1 s: {err}");
    assert_eq!(
        (rows[0][0], rows[0][1], rows[0][2]),
        ("0.000", "60.0", "7.00")
    );
    assert_eq!((rows[1][1], rows[1][2]), ("62.0", "7.83"));
}
