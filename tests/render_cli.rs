//! `fountain render` and `fountain plot` as a user runs them: the files they write, and
//! clear errors (never a panic) for bad flags, inputs and outputs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fountain(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fountain"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("run fountain")
}

fn ok(args: &[&str]) -> Output {
    let out = fountain(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A fresh folder per test, so tests running in parallel never share files.
fn dir(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fountain-pictures-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn png(path: &Path) -> image::RgbImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8()
}

const SMALL: [&str; 5] = [
    "render",
    "--scene",
    "config/small.toml",
    "--size",
    "160x120",
];

#[test]
fn render_writes_one_png_of_the_requested_size_and_frame_k_is_step_k() {
    let d = dir("png");
    let (last, frame) = (d.join("last.png"), d.join("frame.png"));
    ok(&[&SMALL[..], &["--steps", "4", "-q", "-o", s(&last)]].concat());
    ok(&[
        &SMALL[..],
        &[
            "--steps",
            "9",
            "--frame",
            "3",
            "--threads",
            "1",
            "-q",
            "-o",
            s(&frame),
        ],
    ]
    .concat());
    let img = png(&last);
    assert_eq!(img.dimensions(), (160, 120));
    assert!(img.pixels().any(|p| p.0 != fountain::render::BACKGROUND));
    // The last frame of 4 steps is the frame of step 3, at any thread count.
    assert_eq!(img, png(&frame));
}

#[test]
fn every_k_writes_numbered_pngs_named_after_their_steps() {
    let d = dir("numbered");
    let out = d.join("frames");
    ok(&[
        &SMALL[..],
        &[
            "--steps",
            "7",
            "--every",
            "3",
            "--color-by",
            "height",
            "-q",
            "-o",
            s(&out),
        ],
    ]
    .concat());
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["frame_000000.png", "frame_000003.png", "frame_000006.png"]
    );
    let frames: Vec<_> = names.iter().map(|n| png(&out.join(n))).collect();
    for f in &frames {
        assert_eq!(f.dimensions(), (160, 120));
    }
    // The block falls: the pictures change.
    assert_ne!(frames[0], frames[2]);
}

#[test]
fn every_k_to_a_gif_gives_one_frame_per_kth_step() {
    let d = dir("gif");
    let out = d.join("anim.gif");
    ok(&[
        &SMALL[..],
        &["--steps", "10", "--every", "2", "-q", "-o", s(&out)],
    ]
    .concat());
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = opts.read_info(std::fs::File::open(&out).unwrap()).unwrap();
    assert_eq!((decoder.width(), decoder.height()), (160, 120));
    let mut frames = 0;
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        assert_eq!((frame.width, frame.height), (160, 120));
        // Two steps of 1/60 s each: about 3 hundredths of a second per frame.
        assert_eq!(frame.delay, 3);
        frames += 1;
    }
    assert_eq!(frames, 5, "steps 0, 2, 4, 6, 8");
}

#[test]
fn camera_flags_change_the_picture_and_negative_angles_parse() {
    let d = dir("camera");
    let (a, b) = (d.join("a.png"), d.join("b.png"));
    ok(&[&SMALL[..], &["--steps", "1", "-q", "-o", s(&a)]].concat());
    ok(&[
        &SMALL[..],
        &[
            "--steps",
            "1",
            "-q",
            "--azimuth",
            "-120",
            "--elevation",
            "-10",
            "--zoom",
            "1.5",
            "-o",
            s(&b),
        ],
    ]
    .concat());
    assert_ne!(png(&a), png(&b));
}

fn fails_with(args: &[&str], needle: &str) {
    let out = fountain(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} should fail");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
}

#[test]
fn bad_render_flags_and_outputs_get_clear_errors() {
    let d = dir("render-errors");
    let o = d.join("x.png");
    let o = s(&o);
    fn with<'a>(extra: &[&'a str]) -> Vec<&'a str> {
        [
            &["render", "--scene", "config/small.toml", "--steps", "3"][..],
            extra,
        ]
        .concat()
    }
    fails_with(&with(&["--size", "12x", "-o", o]), "invalid size `12x`");
    fails_with(&with(&["--size", "0x100", "-o", o]), "invalid size `0x100`");
    fails_with(
        &with(&["--color-by", "hue", "-o", o]),
        "unknown colour mode `hue`",
    );
    fails_with(&with(&["--elevation", "95", "-o", o]), "`elevation` = 95");
    fails_with(&with(&["--zoom", "0", "-o", o]), "`zoom` = 0");
    fails_with(&with(&["--radius", "-1", "-o", o]), "`radius` = -1");
    fails_with(&with(&["--color-range", "5,1", "-o", o]), "expected LO,HI");
    fails_with(
        &with(&["--frame", "3", "-o", o]),
        "--frame 3 is beyond the run: --steps 3 gives frames 0 to 2",
    );
    fails_with(
        &with(&["--every", "2", "-o", o]),
        "is one PNG but several frames were asked for",
    );
    fails_with(&with(&["--every", "0", "-o", o]), "--every");
    fails_with(
        &with(&["--frame", "1", "--every", "2", "-o", o]),
        "cannot be used with",
    );
    fails_with(
        &with(&["-o", "/nonexistent/dir/x.png"]),
        "cannot write /nonexistent/dir/x.png",
    );
    fails_with(
        &with(&["-o", "/nonexistent/dir/x.gif"]),
        "cannot write /nonexistent/dir/x.gif",
    );
    let file = d.join("plain");
    std::fs::write(&file, "x").unwrap();
    fails_with(&with(&["-o", s(&file)]), "exists and is not a folder");
    fails_with(
        &["render", "--scene", "config/small.toml", "-o", o],
        "--steps",
    );
    fails_with(&["render", "--steps", "3", "-o", o], "--scene");
    fails_with(
        &[
            "render",
            "--scene",
            "config/nope.toml",
            "--steps",
            "1",
            "-o",
            o,
        ],
        "cannot read scene file config/nope.toml",
    );
    fails_with(
        &[
            "render",
            "--mcap",
            "run.mcap",
            "--scene",
            "config/small.toml",
            "--steps",
            "1",
            "-o",
            o,
        ],
        "cannot be used with",
    );
}

/// Records `steps` steps of the small scene with `fountain simulate -o`.
fn record(d: &Path, steps: &str) -> PathBuf {
    let mcap = d.join("run.mcap");
    ok(&[
        "simulate",
        "--scene",
        "config/small.toml",
        "--steps",
        steps,
        "-q",
        "-o",
        s(&mcap),
    ]);
    mcap
}

#[test]
fn a_frame_drawn_from_a_recording_is_the_frame_drawn_from_the_scene() {
    let d = dir("render-mcap");
    let mcap = record(&d, "6");
    for (frame, color) in [("3", "id"), ("5", "speed")] {
        let (from_scene, from_mcap) = (d.join(format!("scene{frame}.png")), d.join("mcap.png"));
        ok(&[
            &SMALL[..],
            &["--steps", "6", "--frame", frame, "--color-by", color],
            &["-q", "-o", s(&from_scene)],
        ]
        .concat());
        ok(&[
            "render",
            "--mcap",
            s(&mcap),
            "--size",
            "160x120",
            "--frame",
            frame,
            "--color-by",
            color,
            "-q",
            "-o",
            s(&from_mcap),
        ]);
        let (a, b) = (png(&from_scene), png(&from_mcap));
        assert!(a.pixels().any(|p| p.0 != fountain::render::BACKGROUND));
        assert_eq!(a, b, "frame {frame} by {color}");
    }
    // The last frame by default, and --every K picks steps 0, K, 2K, ... of the recording.
    let (last, frame5) = (d.join("last.png"), d.join("scene5.png"));
    ok(&[
        "render",
        "--mcap",
        s(&mcap),
        "--size",
        "160x120",
        "--color-by",
        "speed",
        "-q",
        "-o",
        s(&last),
    ]);
    assert_eq!(png(&last), png(&frame5));
    let out = d.join("frames");
    ok(&[
        "render",
        "--mcap",
        s(&mcap),
        "--size",
        "64x48",
        "--every",
        "2",
        "-q",
        "-o",
        s(&out),
    ]);
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["frame_000000.png", "frame_000002.png", "frame_000004.png"]
    );
}

/// Not MCAP, cut before its first message, or asked for a frame it lacks: an error. Cut
/// mid-file (a killed recorder): the frames up to the last complete chunk, and a warning.
#[test]
fn broken_recordings_get_clear_errors_and_a_truncated_one_draws_what_it_holds() {
    let d = dir("render-mcap-errors");
    let mcap = record(&d, "4");
    let bytes = std::fs::read(&mcap).unwrap();
    let o = d.join("x.png");
    let o = s(&o);
    let write = |name: &str, data: &[u8]| {
        let p = d.join(name);
        std::fs::write(&p, data).unwrap();
        p
    };
    let render = |p: &Path| {
        vec!["render", "--mcap", s(p), "--size", "64x48", "-q", "-o", o]
            .into_iter()
            .map(String::from)
            .collect::<Vec<_>>()
    };
    let fails = |args: Vec<String>, needle: &str| {
        fails_with(&args.iter().map(String::as_str).collect::<Vec<_>>(), needle)
    };
    fails(
        render(Path::new("/nonexistent/run.mcap")),
        "cannot read /nonexistent/run.mcap",
    );
    let toml = write("scene.mcap", b"[time]\ndt = 0.01\n");
    fails(render(&toml), "is not an MCAP file");
    let head = write("head.mcap", &bytes[..40.min(bytes.len())]);
    fails(render(&head), "head.mcap");
    // --frame beyond the recording names its last frame.
    let mut args = render(&mcap);
    args.extend(["--frame".into(), "9".into()]);
    fails(args, "--frame 9 is not in");
    let mut args = render(&mcap);
    args.extend(["--frame".into(), "9".into()]);
    fails(args, "its 4 point cloud(s) hold steps 0 to 3");
    assert!(!Path::new(o).exists());
    // Cut mid-file: the reader stops at the torn chunk. With 4 MB chunks the small
    // scene's 4 clouds share one chunk, so cut chunks of one message each instead.
    let small_chunks = d.join("chunks.mcap");
    ok(&[
        "simulate",
        "--scene",
        "config/small.toml",
        "--steps",
        "4",
        "-q",
        "--chunk-size",
        "1000",
        "-o",
        s(&small_chunks),
    ]);
    let whole = std::fs::read(&small_chunks).unwrap();
    let torn = write("torn.mcap", &whole[..whole.len() * 3 / 5]);
    let out = fountain(&render(&torn).iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("was not finished"), "{err}");
    assert!(
        png(Path::new(o))
            .pixels()
            .any(|p| p.0 != fountain::render::BACKGROUND)
    );
    std::fs::remove_file(o).unwrap();
}

#[test]
fn a_recording_without_point_clouds_or_density_names_what_it_has() {
    // A recording of a node stopped before its first step: channels, no messages.
    use fountain::transport::mcap::{Recorder, RecorderOptions, RecordingInfo};
    let d = dir("mcap-topics");
    let path = d.join("other.mcap");
    let info = RecordingInfo {
        scene_text: std::fs::read_to_string("config/small.toml").unwrap(),
        scene_path: "config/small.toml".into(),
        seed: 7,
        simd_path: fountain::sim::simd::Path::detect().name().into(),
    };
    let mut rec = Recorder::create(&path, &info, RecorderOptions::default()).unwrap();
    rec.finish_file().unwrap();
    drop(rec);
    let o = d.join("x.png");
    fails_with(
        &["render", "--mcap", s(&path), "-o", s(&o)],
        "has no /fountain/points messages (topics: none)",
    );
    fails_with(
        &["plot", "--mcap", s(&path), "-o", s(&o)],
        "has no /fountain/density messages (topics: none)",
    );
    assert!(!o.exists());
}

/// Writes a real diagnostics CSV with `fountain simulate`.
fn diagnostics(d: &Path, steps: &str) -> PathBuf {
    let csv = d.join("d.csv");
    ok(&[
        "simulate",
        "--scene",
        "config/small.toml",
        "--steps",
        steps,
        "-q",
        "--diagnostics",
        s(&csv),
    ]);
    csv
}

#[test]
fn plot_draws_a_png_from_the_csv_that_simulate_writes() {
    let d = dir("plot");
    let csv = diagnostics(&d, "12");
    let out = d.join("density.png");
    ok(&[
        "plot",
        "--diagnostics",
        s(&csv),
        "--size",
        "800x600",
        "-o",
        s(&out),
    ]);
    let img = png(&out);
    assert_eq!(img.dimensions(), (800, 600));
    // Lines in the plot's colours, on white.
    let mean = img.pixels().filter(|p| p.0 == [31, 119, 180]).count();
    assert!(mean > 100, "{mean}");
    assert!(img.pixels().filter(|p| p.0 == [255, 255, 255]).count() > 800 * 600 / 2);
    // Another rest density moves the dashed line, so the picture changes.
    let other = d.join("other.png");
    ok(&[
        "plot",
        "--diagnostics",
        s(&csv),
        "--size",
        "800x600",
        "--rest-density",
        "900",
        "-o",
        s(&other),
    ]);
    assert_ne!(img, png(&other));
}

#[test]
fn plot_draws_a_png_from_the_density_messages_of_a_recording() {
    let d = dir("plot-mcap");
    let mcap = record(&d, "12");
    let csv = diagnostics(&d, "12");
    let (from_mcap, from_csv) = (d.join("mcap.png"), d.join("csv.png"));
    let plot = |input: &str, file: &Path, out: &Path| {
        ok(&[
            "plot",
            input,
            s(file),
            "--size",
            "800x600",
            "--title",
            "t",
            "-o",
            s(out),
        ])
    };
    plot("--mcap", &mcap, &from_mcap);
    plot("--diagnostics", &csv, &from_csv);
    let img = png(&from_mcap);
    assert_eq!(img.dimensions(), (800, 600));
    let mean = img.pixels().filter(|p| p.0 == [31, 119, 180]).count();
    assert!(mean > 100, "{mean}");
    // The same run: the same curves as from its CSV (which holds the same densities,
    // iterations and steps; the rest density is 1000 in both).
    assert_eq!(img, png(&from_csv));
}

#[test]
fn broken_plot_inputs_get_clear_errors_and_no_output() {
    let d = dir("plot-errors");
    let good = std::fs::read_to_string(diagnostics(&d, "3")).unwrap();
    let out = d.join("out.png");
    let o = s(&out);
    fails_with(
        &["plot", "--diagnostics", "/nonexistent/d.csv", "-o", o],
        "cannot read /nonexistent/d.csv",
    );
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let header = write("header.csv", &good.replacen("mean_density", "mean_rho", 1));
    fails_with(
        &["plot", "--diagnostics", s(&header), "-o", o],
        "header.csv, line 1: not a fountain diagnostics CSV",
    );
    let mut lines: Vec<&str> = good.lines().collect();
    lines[2] = "1,0.03,2600,garbage,1,1,1,4,1,1,5,1,-1,0.3,4,0,0,0";
    let garbage = write("garbage.csv", &(lines.join("\n") + "\n"));
    fails_with(
        &["plot", "--diagnostics", s(&garbage), "-o", o],
        "garbage.csv, line 3: column `mean_density`: `garbage` is not a number",
    );
    let short = write("short.csv", &format!("{}3,0.05\n", good));
    fails_with(
        &["plot", "--diagnostics", s(&short), "-o", o],
        "short.csv, line 5: expected 18 columns",
    );
    let empty = write("empty.csv", "");
    fails_with(&["plot", "--diagnostics", s(&empty), "-o", o], "line 1");
    fails_with(
        &["plot", "--mcap", "run.mcap", "-o", o],
        "cannot read run.mcap",
    );
    fails_with(
        &["plot", "--mcap", s(&header), "-o", o],
        "header.csv is not an MCAP file",
    );
    fails_with(&["plot", "-o", o], "--diagnostics");
    fails_with(
        &[
            "plot",
            "--diagnostics",
            s(&header),
            "--mcap",
            "run.mcap",
            "-o",
            o,
        ],
        "cannot be used with",
    );
    assert!(!out.exists(), "no output from a failed plot");
    let csv = write("good.csv", &good);
    fails_with(
        &[
            "plot",
            "--diagnostics",
            s(&csv),
            "-o",
            "/nonexistent/dir/p.png",
        ],
        "cannot write /nonexistent/dir/p.png",
    );
    fails_with(
        &[
            "plot",
            "--diagnostics",
            s(&csv),
            "--size",
            "100x100",
            "-o",
            o,
        ],
        "at least 320x240",
    );
}
