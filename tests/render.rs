//! The renderer draws particles where a pinhole camera puts them, in the colours asked for,
//! the same at any thread count.
//!
//! The expected projections are computed here from the camera's documented conventions
//! (`fountain::render::Camera`): the eye orbits the basin centre at the distance where the
//! basin's bounding sphere fills the shorter image side through a 40° field of view, at
//! azimuth 0 from the −y side, z up; zoom scales the focal length.

use fountain::frame::Particle;
use fountain::render::{
    Aabb, BACKGROUND, BASIN_LINE, Camera, ColorBy, RenderOptions, Renderer, Size,
};
use glam::Vec3;
use image::RgbImage;

const W: u32 = 400;
const H: u32 = 300;
const RADIUS: f32 = 0.075;
const SPACING: f32 = 0.1;

fn basin() -> Aabb {
    Aabb {
        min: [0.0; 3],
        max: [4.0, 4.0, 4.0],
    }
}

/// Particles on a lattice of `SPACING` filling the box `min..max`, like a scene's block.
fn block(min: [f32; 3], max: [f32; 3], rgb: u32) -> Vec<Particle> {
    let n = |k: usize| ((max[k] - min[k]) / SPACING).round() as usize;
    let mut out = Vec::new();
    for i in 0..n(0) {
        for j in 0..n(1) {
            for k in 0..n(2) {
                out.push(Particle {
                    x: min[0] + SPACING * (i as f32 + 0.5),
                    y: min[1] + SPACING * (j as f32 + 0.5),
                    z: min[2] + SPACING * (k as f32 + 0.5),
                    density: 1000.0,
                    rgb,
                    ..Particle::default()
                });
            }
        }
    }
    out
}

fn options(camera: Camera) -> RenderOptions {
    let mut o = RenderOptions::new(basin());
    o.size = Size {
        width: W,
        height: H,
    };
    o.camera = camera;
    o.draw_basin = false;
    o.particle_radius = RADIUS;
    o
}

/// The test's own pinhole camera.
struct Pinhole {
    eye: Vec3,
    right: Vec3,
    up: Vec3,
    forward: Vec3,
    focal: f32,
}

impl Pinhole {
    fn new(cam: Camera, basin: Aabb, w: u32, h: u32) -> Self {
        let c = (Vec3::from(basin.min) + Vec3::from(basin.max)) / 2.0;
        let radius = (Vec3::from(basin.max) - Vec3::from(basin.min)).length() / 2.0;
        let half = 20f32.to_radians();
        let (az, el) = (cam.azimuth_deg.to_radians(), cam.elevation_deg.to_radians());
        let eye = c + radius / half.sin()
            * Vec3::new(az.sin() * el.cos(), -az.cos() * el.cos(), el.sin());
        let forward = (c - eye).normalize();
        let right = Vec3::new(az.cos(), az.sin(), 0.0);
        let up = right.cross(forward);
        Self {
            eye,
            right,
            up,
            forward,
            focal: cam.zoom * (w.min(h) as f32 / 2.0) / half.tan(),
        }
    }

    fn project(&self, p: Vec3) -> (f32, f32, f32) {
        let d = p - self.eye;
        let z = d.dot(self.forward);
        (
            W as f32 / 2.0 + self.focal * d.dot(self.right) / z,
            H as f32 / 2.0 - self.focal * d.dot(self.up) / z,
            z,
        )
    }
}

/// Convex hull (anticlockwise in image coordinates with y down, i.e. clockwise on screen).
fn hull(mut pts: Vec<(f32, f32)>) -> Vec<(f32, f32)> {
    pts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let cross = |o: (f32, f32), a: (f32, f32), b: (f32, f32)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut lower: Vec<(f32, f32)> = Vec::new();
    for &p in &pts {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0.0 {
            lower.pop();
        }
        lower.push(p);
    }
    let mut upper: Vec<(f32, f32)> = Vec::new();
    for &p in pts.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0.0 {
            upper.pop();
        }
        upper.push(p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

/// Signed distance-like measure to a convex polygon: the largest distance beyond any edge
/// line (exact inside, never more than the true distance outside).
fn outside(poly: &[(f32, f32)], p: (f32, f32)) -> f32 {
    let mut worst = f32::NEG_INFINITY;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let (ex, ey) = (b.0 - a.0, b.1 - a.1);
        let len = (ex * ex + ey * ey).sqrt();
        // Outward normal of a hull built anticlockwise in (x, y).
        let (nx, ny) = (ey / len, -ex / len);
        worst = worst.max((p.0 - a.0) * nx + (p.1 - a.1) * ny);
    }
    worst
}

fn drawn(img: &RgbImage) -> Vec<(f32, f32)> {
    img.enumerate_pixels()
        .filter(|(_, _, p)| p.0 != BACKGROUND)
        .map(|(x, y, _)| (x as f32 + 0.5, y as f32 + 0.5))
        .collect()
}

/// Checks that the drawn pixels are exactly the projected block: nothing outside the hull
/// of the projected particle centres grown by a particle's projected radius, everything
/// inside it.
fn assert_block_projects(cam: Camera, min: [f32; 3], max: [f32; 3]) -> (f32, f32) {
    let particles = block(min, max, 0x3366ff);
    let img = Renderer::new(options(cam)).unwrap().render(&particles);
    assert_eq!(img.dimensions(), (W, H));
    let pin = Pinhole::new(cam, basin(), W, H);
    let lo = Vec3::from(min) + SPACING / 2.0;
    let hi = Vec3::from(max) - SPACING / 2.0;
    let corners: Vec<(f32, f32, f32)> = (0..8)
        .map(|i| {
            pin.project(Vec3::new(
                if i & 1 != 0 { hi.x } else { lo.x },
                if i & 2 != 0 { hi.y } else { lo.y },
                if i & 4 != 0 { hi.z } else { lo.z },
            ))
        })
        .collect();
    let poly = hull(corners.iter().map(|c| (c.0, c.1)).collect());
    let nearest = corners.iter().map(|c| c.2).fold(f32::INFINITY, f32::min);
    let r_px = pin.focal * RADIUS / (nearest - RADIUS);
    let pixels = drawn(&img);
    assert!(!pixels.is_empty(), "{cam:?}: nothing drawn");
    for &p in &pixels {
        let d = outside(&poly, p);
        assert!(
            d <= r_px + 1.0,
            "{cam:?}: pixel {p:?} is {d} px outside the block"
        );
    }
    let mut inside = 0;
    for y in 0..H {
        for x in 0..W {
            let p = (x as f32 + 0.5, y as f32 + 0.5);
            if outside(&poly, p) <= -1.0 {
                inside += 1;
                assert_ne!(
                    img.get_pixel(x, y).0,
                    BACKGROUND,
                    "{cam:?}: hole at {p:?} inside the block"
                );
            }
        }
    }
    assert!(
        inside > 500,
        "{cam:?}: the block should be large on screen ({inside} px)"
    );
    let n = pixels.len() as f32;
    pixels
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n))
}

/// An off-centre block: 1 m on a side, right of the basin centre by 0.8 m and behind it by
/// 0.6 m, at the centre's height.
const MIN: [f32; 3] = [2.3, 2.1, 1.5];
const MAX: [f32; 3] = [3.3, 3.1, 2.5];

#[test]
fn a_block_seen_from_the_front_is_a_filled_square_where_it_projects() {
    let cam = Camera {
        azimuth_deg: 0.0,
        elevation_deg: 0.0,
        zoom: 2.0,
    };
    let (cx, cy) = assert_block_projects(cam, MIN, MAX);
    // From the front, +x is to the right and the block sits at the centre's height.
    assert!(cx > W as f32 / 2.0 + 30.0, "{cx}");
    assert!((cy - H as f32 / 2.0).abs() < 3.0, "{cy}");

    // Seen head-on and centred, the block is an axis-aligned square whose side is the
    // front face's projection: check the bounding box directly too.
    let centred = block([1.5, 1.5, 1.5], [2.5, 2.5, 2.5], 0xffffff);
    let img = Renderer::new(options(cam)).unwrap().render(&centred);
    let pixels = drawn(&img);
    let (x0, x1) = pixels
        .iter()
        .fold((f32::MAX, f32::MIN), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    let (y0, y1) = pixels
        .iter()
        .fold((f32::MAX, f32::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    let pin = Pinhole::new(cam, basin(), W, H);
    // The nearest particles' centres are 0.05 behind the front face; their discs reach
    // RADIUS further out.
    let z = pin.project(Vec3::new(2.0, 1.55, 2.0)).2;
    let half = pin.focal * (0.45 + RADIUS) / z;
    for (lo, hi, c) in [(x0, x1, W as f32 / 2.0), (y0, y1, H as f32 / 2.0)] {
        assert!((lo - (c - half)).abs() <= 1.5, "{lo} vs {}", c - half);
        assert!((hi - (c + half)).abs() <= 1.5, "{hi} vs {}", c + half);
    }
    let filled = pixels.len() as f32 / ((x1 - x0 + 1.0) * (y1 - y0 + 1.0));
    assert!(filled > 0.93, "a filled square, not {filled}");
}

#[test]
fn turning_the_camera_moves_the_block_where_the_projection_says() {
    let at = |azimuth_deg, elevation_deg, zoom| Camera {
        azimuth_deg,
        elevation_deg,
        zoom,
    };
    let (front, _) = assert_block_projects(at(0.0, 0.0, 2.0), MIN, MAX);
    // At 90° the camera stands on the +x side: the block's +y offset is to the right now,
    // smaller than its +x offset was from the front.
    let (side, _) = assert_block_projects(at(90.0, 0.0, 2.0), MIN, MAX);
    // From behind, the block is on the left.
    let (back, _) = assert_block_projects(at(180.0, 0.0, 2.0), MIN, MAX);
    assert!(
        side > W as f32 / 2.0 + 10.0 && side < front,
        "{side} {front}"
    );
    assert!(back < W as f32 / 2.0 - 30.0, "{back}");
    // Raised and turned the other way; and from straight above.
    assert_block_projects(at(-60.0, 35.0, 1.5), MIN, MAX);
    assert_block_projects(at(20.0, 90.0, 1.5), MIN, MAX);
    // From below, looking up: the block is behind the centre (+y), towards the horizon,
    // so it appears below the image centre.
    let (_, cy) = assert_block_projects(at(0.0, -30.0, 2.0), MIN, MAX);
    assert!(cy > H as f32 / 2.0 + 10.0, "{cy}");
}

#[test]
fn zoom_scales_offsets_from_the_image_centre() {
    let cam = |zoom| Camera {
        azimuth_deg: 0.0,
        elevation_deg: 0.0,
        zoom,
    };
    let (c1, _) = assert_block_projects(cam(1.0), MIN, MAX);
    let (c2, _) = assert_block_projects(cam(2.0), MIN, MAX);
    let (o1, o2) = (c1 - W as f32 / 2.0, c2 - W as f32 / 2.0);
    assert!((o2 / o1 - 2.0).abs() < 0.1, "{o1} {o2}");
}

fn luma(p: &image::Rgb<u8>) -> f32 {
    0.2126 * p[0] as f32 + 0.7152 * p[1] as f32 + 0.0722 * p[2] as f32
}

/// Mean colour of the drawn pixels in rows `y0..y1` (or columns, with `by_column`).
fn mean_luma(img: &RgbImage, range: std::ops::Range<u32>, by_column: bool) -> f32 {
    let (mut sum, mut n) = (0.0, 0.0);
    for (x, y, p) in img.enumerate_pixels() {
        let k = if by_column { x } else { y };
        if range.contains(&k) && p.0 != BACKGROUND {
            sum += luma(p);
            n += 1.0;
        }
    }
    assert!(n > 50.0, "too few pixels in {range:?}");
    sum / n
}

fn extent(img: &RgbImage, by_column: bool) -> (u32, u32) {
    let ks = img
        .enumerate_pixels()
        .filter(|(_, _, p)| p.0 != BACKGROUND)
        .map(|(x, y, _)| if by_column { x } else { y });
    ks.fold((u32::MAX, 0), |a, k| (a.0.min(k), a.1.max(k)))
}

#[test]
fn colour_modes_show_what_they_say() {
    let front = Camera {
        azimuth_deg: 0.0,
        elevation_deg: 0.0,
        zoom: 2.0,
    };
    let mut particles = block([1.5, 1.5, 1.5], [2.5, 2.5, 2.5], 0xff0000);
    for p in &mut particles {
        // Speed and density grow to the right (+x); height grows up by itself.
        p.vx = 3.0 * (p.x - 1.5);
        p.density = 900.0 + 200.0 * (p.x - 1.5);
    }
    let render = |mode| {
        let mut o = options(front);
        o.color_by = mode;
        Renderer::new(o).unwrap().render(&particles)
    };

    // By id: the particle's own rgb, shaded, with a white highlight (equal on every channel).
    let by_id = render(ColorBy::Id);
    for p in by_id.pixels().filter(|p| p.0 != BACKGROUND) {
        assert!(p[1] == p[2] && p[0] > p[1], "{p:?} is not shaded red");
    }

    // The same shading in one colour: a fixed range that puts every height at the top of
    // the map. Light comes from the upper left, so even one colour is lighter at the top
    // and on the left; the modes must beat that by far.
    let mut o = options(front);
    o.color_by = ColorBy::Height;
    o.color_range = Some((-10.0, 0.0));
    let uniform = Renderer::new(o).unwrap().render(&particles);
    let (y0, y1) = extent(&uniform, false);
    let (x0, x1) = extent(&uniform, true);
    let (fy, fx) = ((y1 - y0) / 5, (x1 - x0) / 5);
    let top_minus_bottom = |img: &RgbImage| {
        mean_luma(img, y0..y0 + fy, false) - mean_luma(img, y1 - fy..y1 + 1, false)
    };
    let right_minus_left =
        |img: &RgbImage| mean_luma(img, x1 - fx..x1 + 1, true) - mean_luma(img, x0..x0 + fx, true);
    let shading_v = top_minus_bottom(&uniform);
    let shading_h = right_minus_left(&uniform);
    assert!(
        uniform
            .pixels()
            .filter(|p| p.0 != BACKGROUND)
            .all(|p| p[0] > p[2]),
        "the map's yellow end"
    );

    // By height: the top of the block is lighter (the map's high end) than the bottom.
    let by_height = render(ColorBy::Height);
    let v = top_minus_bottom(&by_height);
    assert!(
        v > shading_v + 60.0,
        "height: {v} vs shading alone {shading_v}"
    );
    let h = right_minus_left(&by_height);
    assert!(
        (h - shading_h).abs() < 15.0,
        "height does not vary along x: {h} vs {shading_h}"
    );

    // By speed and by density: the right is lighter than the left.
    for mode in [ColorBy::Speed, ColorBy::Density] {
        let img = render(mode);
        let h = right_minus_left(&img);
        assert!(
            h > shading_h + 60.0,
            "{mode:?}: {h} vs shading alone {shading_h}"
        );
        let v = top_minus_bottom(&img);
        assert!(
            (v - shading_v).abs() < 15.0,
            "{mode:?} does not vary along z: {v} vs {shading_v}"
        );
    }
}

#[test]
fn the_nearer_particle_hides_the_farther_whatever_their_order() {
    let cam = Camera {
        azimuth_deg: 0.0,
        elevation_deg: 0.0,
        zoom: 1.0,
    };
    let far = Particle {
        x: 2.0,
        y: 2.5,
        z: 2.0,
        rgb: 0xff0000,
        ..Particle::default()
    };
    let near = Particle {
        y: 1.5,
        rgb: 0x0000ff,
        ..far
    };
    let mut o = options(cam);
    o.particle_radius = 0.2;
    let mut r = Renderer::new(o).unwrap();
    for order in [[far, near], [near, far]] {
        let img = r.render(&order);
        let p = img.get_pixel(W / 2, H / 2);
        assert!(p[2] > p[0], "{p:?}: the blue one is in front");
    }
}

#[test]
fn the_basin_edges_are_drawn_where_its_corners_project() {
    let cam = Camera {
        azimuth_deg: 35.0,
        elevation_deg: 25.0,
        zoom: 1.0,
    };
    let mut o = options(cam);
    o.draw_basin = true;
    let img = Renderer::new(o).unwrap().render(&[]);
    let pin = Pinhole::new(cam, basin(), W, H);
    let corners: Vec<(f32, f32)> = basin()
        .corners()
        .iter()
        .map(|&c| {
            let (x, y, _) = pin.project(c);
            (x, y)
        })
        .collect();
    let pixels = drawn(&img);
    assert!(pixels.len() > 500, "{}", pixels.len());
    let seg_dist = |p: (f32, f32), a: (f32, f32), b: (f32, f32)| {
        let (ex, ey) = (b.0 - a.0, b.1 - a.1);
        let t = (((p.0 - a.0) * ex + (p.1 - a.1) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
        ((p.0 - a.0 - t * ex).powi(2) + (p.1 - a.1 - t * ey).powi(2)).sqrt()
    };
    for &p in &pixels {
        let (x, y) = (p.0 as u32, p.1 as u32);
        assert_eq!(img.get_pixel(x, y).0, BASIN_LINE);
        let d = Aabb::edges()
            .iter()
            .map(|&(a, b)| seg_dist(p, corners[a], corners[b]))
            .fold(f32::INFINITY, f32::min);
        assert!(d < 1.0, "line pixel {p:?} is {d} px from every edge");
    }
    for c in corners {
        let near = pixels
            .iter()
            .any(|p| (p.0 - c.0).abs() <= 1.5 && (p.1 - c.1).abs() <= 1.5);
        assert!(near, "no line at corner {c:?}");
    }
}

#[test]
fn the_picture_is_the_same_at_any_thread_count() {
    let cam = Camera::default();
    let mut particles = block([0.5, 0.5, 0.0], [3.5, 3.5, 0.6], 0x00ff00);
    particles.extend(block([1.0, 1.0, 2.0], [2.0, 2.0, 3.0], 0xff00ff));
    for (i, p) in particles.iter_mut().enumerate() {
        p.vz = (i % 7) as f32;
    }
    let mut o = options(cam);
    o.draw_basin = true;
    o.color_by = ColorBy::Speed;
    let render = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| Renderer::new(o.clone()).unwrap().render(&particles))
    };
    let one = render(1);
    assert_eq!(one, render(2));
    assert_eq!(one, render(3));
    assert_eq!(one, render(1));
}

#[test]
fn bad_options_are_refused_with_the_key() {
    let mut o = options(Camera::default());
    o.particle_radius = 0.0;
    assert_eq!(Renderer::new(o.clone()).err().unwrap().key, "radius");
    o.particle_radius = 0.1;
    o.color_range = Some((2.0, 1.0));
    assert_eq!(Renderer::new(o.clone()).err().unwrap().key, "color-range");
    o.color_range = None;
    o.camera.zoom = -1.0;
    assert_eq!(Renderer::new(o.clone()).err().unwrap().key, "zoom");
    o.camera.zoom = 1.0;
    o.basin.max = [0.0, 1.0, 1.0];
    assert_eq!(Renderer::new(o).err().unwrap().key, "basin");
}

#[test]
fn the_surface_look_draws_water_the_same_at_any_thread_count() {
    let particles = block([0.5, 0.5, 0.0], [3.5, 3.5, 0.6], 0xff0000);
    let mut o = options(Camera::default());
    o.look = fountain::render::Look::Surface;
    let render = |o: &RenderOptions, threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| Renderer::new(o.clone()).unwrap().render(&particles))
    };
    let one = render(&o, 1);
    assert_eq!(one, render(&o, 2));
    assert_eq!(one, render(&o, 3));
    // Water, not the red beads: where the pool is, blue and green outweigh red.
    let covered: Vec<_> = one.pixels().filter(|p| p.0 != BACKGROUND).collect();
    assert!(
        covered.len() > (W * H / 20) as usize,
        "{} pixels",
        covered.len()
    );
    let blue = covered
        .iter()
        .filter(|p| p[2] > p[0] && p[1] > p[0])
        .count();
    assert!(
        blue * 10 > covered.len() * 9,
        "{blue} of {} blue",
        covered.len()
    );
    o.look = fountain::render::Look::Particles;
    let beads = render(&o, 1);
    assert!(beads.pixels().filter(|p| p[0] > p[2]).count() > covered.len() / 2);
    assert!("water".parse::<fountain::render::Look>().is_err());
}
