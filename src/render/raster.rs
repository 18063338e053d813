//! The rasteriser: particles as shaded sphere impostors in a z-buffer, the basin as lines.

use glam::Vec3;
use image::RgbImage;
use rayon::prelude::*;

use super::camera::{Aabb, Camera, NEAR, View};
use super::colour::{ColorBy, colour_map, unpack_rgb};
use crate::frame::Particle;
use crate::sim::params::InvalidParam;

/// The background, a neutral dark grey.
pub const BACKGROUND: [u8; 3] = [30, 32, 36];

/// The colour of the basin's edges.
pub const BASIN_LINE: [u8; 3] = [168, 172, 178];

/// Default particle radius, m: 0.75 × the seed scenes' spacing of 0.1. A radius of at
/// least spacing/√2 is what closes the gaps of a square lattice of discs, so a block of
/// water renders solid rather than as a net of dots.
pub const DEFAULT_PARTICLE_RADIUS: f32 = 0.075;

/// Largest image side, pixels.
pub const MAX_SIDE: u32 = 8192;

/// Rows per band: the unit of parallel work.
const BAND: usize = 16;

/// An image size, pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    /// Width, 1..=[`MAX_SIDE`] (default: `1280`).
    pub width: u32,
    /// Height, 1..=[`MAX_SIDE`] (default: `720`).
    pub height: u32,
}

impl Default for Size {
    fn default() -> Self {
        Self {
            width: 1280,
            height: 720,
        }
    }
}

/// A size that is not `WIDTHxHEIGHT` with both sides in 1..=[`MAX_SIDE`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("invalid size `{0}`: expected WIDTHxHEIGHT in pixels, e.g. 1280x720, each side 1 to 8192")]
pub struct InvalidSize(pub String);

impl std::str::FromStr for Size {
    type Err = InvalidSize;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || InvalidSize(s.into());
        let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
        let side = |t: &str| match t.parse::<u32>() {
            Ok(v) if (1..=MAX_SIDE).contains(&v) && !t.starts_with('+') => Ok(v),
            _ => Err(bad()),
        };
        Ok(Size {
            width: side(w)?,
            height: side(h)?,
        })
    }
}

impl std::fmt::Display for Size {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

/// How the particles are drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Look {
    /// Shaded sphere impostors, one per particle (the default).
    #[default]
    Particles,
    /// A water surface, by screen-space fluid rendering (van der Laan et al. 2009, the
    /// paper's reference \[9\], as the web view does it): the spheres' depth, smoothed by
    /// a bilateral filter, normals from the smoothed depth, Fresnel reflection of a sky
    /// gradient and Beer–Lambert absorption through the splatted thickness.
    Surface,
}

impl std::str::FromStr for Look {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "particles" => Ok(Look::Particles),
            "surface" => Ok(Look::Surface),
            _ => Err(format!("unknown look `{s}`: expected particles or surface")),
        }
    }
}

/// Everything a picture depends on besides the particles.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Image size.
    pub size: Size,
    /// Where the camera looks from.
    pub camera: Camera,
    /// The basin: the camera orbits its centre and its edges are drawn.
    pub basin: Aabb,
    /// Draw the basin's twelve edges (default: `true`). They are depth-tested against the
    /// particles, so water in front of an edge hides it and an edge in front of the water
    /// shows.
    pub draw_basin: bool,
    /// What the colour shows (default: the rainbow by id).
    pub color_by: ColorBy,
    /// The values mapped to the two ends of the colour map. `None` (the default): the
    /// smallest and largest value in each frame, so an animation may shift its colours;
    /// give a range to keep them steady.
    pub color_range: Option<(f32, f32)>,
    /// Particle radius, m (default: [`DEFAULT_PARTICLE_RADIUS`]), greater than 0.
    pub particle_radius: f32,
    /// Particles or a water surface (default: particles).
    pub look: Look,
}

impl RenderOptions {
    /// Default options for a basin.
    pub fn new(basin: Aabb) -> Self {
        Self {
            size: Size::default(),
            camera: Camera::default(),
            basin,
            draw_basin: true,
            color_by: ColorBy::Id,
            color_range: None,
            particle_radius: DEFAULT_PARTICLE_RADIUS,
            look: Look::Particles,
        }
    }

    /// Checks every value against its allowed range.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        self.camera.validate()?;
        let bad = |key: &str, value: String, allowed: &str| InvalidParam {
            key: key.into(),
            value,
            allowed: allowed.into(),
        };
        let Size { width, height } = self.size;
        if !(1..=MAX_SIDE).contains(&width) || !(1..=MAX_SIDE).contains(&height) {
            return Err(bad("size", self.size.to_string(), "each side 1 to 8192"));
        }
        if !(self.particle_radius > 0.0 && self.particle_radius.is_finite()) {
            return Err(bad(
                "radius",
                self.particle_radius.to_string(),
                "a finite number of metres greater than 0",
            ));
        }
        if let Some((lo, hi)) = self.color_range
            && !(lo.is_finite() && hi.is_finite() && lo < hi)
        {
            return Err(bad(
                "color-range",
                format!("{lo},{hi}"),
                "two finite numbers, the first smaller",
            ));
        }
        let (min, max) = (self.basin.min, self.basin.max);
        if !(0..3).all(|k| min[k].is_finite() && max[k].is_finite() && min[k] < max[k]) {
            return Err(bad(
                "basin",
                format!("{min:?}..{max:?}"),
                "finite corners, min < max on every axis",
            ));
        }
        Ok(())
    }
}

/// A particle projected onto the image.
#[derive(Clone, Copy, Debug, Default)]
struct Splat {
    x: f32,
    y: f32,
    /// Radius on the image, pixels; 0 when the particle is not drawn.
    r: f32,
    /// Depth of the sphere's centre, m.
    z: f32,
    colour: [f32; 3],
}

impl Splat {
    /// Calls `f(k, dx, dy, d2)` for every pixel of the band of `rows` rows from `y0` (of
    /// width `w`) that the splat covers, row by row: `k` is the pixel's index in the band,
    /// `(dx, dy)` its offset from the centre in radii, and `d2 = dx² + dy² ≤ 1`.
    #[inline(always)]
    fn for_each_covered(
        &self,
        y0: usize,
        rows: usize,
        w: usize,
        mut f: impl FnMut(usize, f32, f32, f32),
    ) {
        let top = ((self.y - self.r).floor().max(y0 as f32) as usize).max(y0);
        let bottom = ((self.y + self.r).ceil() as usize).min(y0 + rows);
        let left = (self.x - self.r).floor().max(0.0) as usize;
        let right = ((self.x + self.r).ceil() as usize).min(w);
        let inv_r = 1.0 / self.r;
        for y in top..bottom {
            let dy = (y as f32 + 0.5 - self.y) * inv_r;
            for x in left..right {
                let dx = (x as f32 + 0.5 - self.x) * inv_r;
                let d2 = dx * dx + dy * dy;
                if d2 <= 1.0 {
                    f((y - y0) * w + x, dx, dy, d2);
                }
            }
        }
    }
}

/// Renders frames of particles. Keeps its scratch buffers from one frame to the next.
///
/// The output is a pure function of the options and the particles: the image is cut into
/// bands of rows, each band draws every particle that touches it in id order with a strict
/// depth test (so of two equally near particles the lower id wins), and no band reads
/// another's pixels. The thread count never changes a pixel.
pub struct Renderer {
    options: RenderOptions,
    view: View,
    splats: Vec<Splat>,
    bins: Vec<Vec<u32>>,
    depth: Vec<f32>,
    /// The surface look's thickness and scratch buffers (empty for particles).
    thickness: Vec<f32>,
    scratch: Vec<f32>,
}

impl Renderer {
    /// A renderer for these options, once they are checked.
    pub fn new(options: RenderOptions) -> Result<Self, InvalidParam> {
        options.validate()?;
        let Size { width, height } = options.size;
        let view = options.camera.view(&options.basin, width, height);
        Ok(Self {
            view,
            splats: Vec::new(),
            bins: vec![Vec::new(); (height as usize).div_ceil(BAND)],
            depth: vec![f32::INFINITY; width as usize * height as usize],
            thickness: Vec::new(),
            scratch: Vec::new(),
            options,
        })
    }

    /// The options it was made with.
    pub fn options(&self) -> &RenderOptions {
        &self.options
    }

    /// The camera placed in the scene.
    pub fn view(&self) -> &View {
        &self.view
    }

    /// Draws one frame of particles.
    pub fn render(&mut self, particles: &[Particle]) -> RgbImage {
        let Size { width, height } = self.options.size;
        let mut img = RgbImage::new(width, height);
        self.render_into(particles, &mut img);
        img
    }

    /// Draws one frame of particles into `img`, which must be of the options' size.
    ///
    /// # Panics
    /// If `img` is of another size.
    pub fn render_into(&mut self, particles: &[Particle], img: &mut RgbImage) {
        let Size { width, height } = self.options.size;
        assert_eq!(img.dimensions(), (width, height), "image of the wrong size");
        self.project(particles);
        self.bin();
        let (w, h) = (width as usize, height as usize);
        let light = Vec3::new(-0.45, 0.6, 0.66).normalize();
        let half = (light + Vec3::Z).normalize();
        let (splats, bins) = (&self.splats, &self.bins);
        let world_r = self.options.particle_radius;
        img.as_mut()
            .par_chunks_mut(BAND * w * 3)
            .zip(self.depth.par_chunks_mut(BAND * w))
            .enumerate()
            .for_each(|(band, (pixels, depth))| {
                for (px, d) in pixels.chunks_exact_mut(3).zip(depth.iter_mut()) {
                    px.copy_from_slice(&BACKGROUND);
                    *d = f32::INFINITY;
                }
                let y0 = band * BAND;
                let rows = depth.len() / w;
                for &i in &bins[band] {
                    let s = &splats[i as usize];
                    s.for_each_covered(y0, rows, w, |k, dx, dy, d2| {
                        let nz = (1.0 - d2).sqrt();
                        let z = s.z - world_r * nz;
                        if z >= depth[k] {
                            return;
                        }
                        depth[k] = z;
                        let n = Vec3::new(dx, -dy, nz);
                        let diffuse = n.dot(light).max(0.0);
                        let spec = n.dot(half).max(0.0).powi(24) * 90.0;
                        let shade = 0.3 + 0.7 * diffuse;
                        for c in 0..3 {
                            pixels[3 * k + c] =
                                (s.colour[c] * shade + spec).round().clamp(0.0, 255.0) as u8;
                        }
                    });
                }
            });
        if self.options.look == Look::Surface {
            self.surface(img);
        }
        if self.options.draw_basin {
            self.draw_basin(img);
        }
        debug_assert_eq!(self.depth.len(), w * h);
    }

    /// The surface look, over the particles just drawn (their sphere depths in
    /// `self.depth`): thickness splats, two bilateral passes over the depth (rows, then
    /// columns), then each covered pixel shaded as water. Every pass is a function of the
    /// previous pass's buffer alone, so the thread count changes no pixel.
    fn surface(&mut self, img: &mut RgbImage) {
        let Size { width, height } = self.options.size;
        let (w, h) = (width as usize, height as usize);
        let world_r = self.options.particle_radius;
        // Thickness: every sphere's chord, summed, depth-blind.
        self.thickness.clear();
        self.thickness.resize(w * h, 0.0);
        let (splats, bins) = (&self.splats, &self.bins);
        self.thickness
            .par_chunks_mut(BAND * w)
            .enumerate()
            .for_each(|(band, thick)| {
                let y0 = band * BAND;
                let rows = thick.len() / w;
                for &i in &bins[band] {
                    let s = &splats[i as usize];
                    s.for_each_covered(y0, rows, w, |k, _, _, d2| {
                        thick[k] += 2.0 * world_r * (1.0 - d2).sqrt();
                    });
                }
            });
        // The filter spans about two particles on the image (their mean radius, in id
        // order: a fixed sum).
        let (mut sum, mut n) = (0.0f64, 0u32);
        for s in self.splats.iter().filter(|s| s.r > 0.0) {
            sum += s.r as f64;
            n += 1;
        }
        let radius_px = if n > 0 {
            (2.0 * sum / n as f64) as f32
        } else {
            0.0
        }
        .clamp(1.0, 24.0);
        let fall = 2.0 * world_r;
        self.scratch.clear();
        self.scratch.resize(w * h, f32::INFINITY);
        bilateral(
            &self.depth,
            &mut self.scratch,
            w,
            h,
            (1, 0),
            radius_px,
            fall,
        );
        bilateral(
            &self.scratch,
            &mut self.depth,
            w,
            h,
            (0, 1),
            radius_px,
            fall,
        );
        let (depth, thick, focal) = (&self.depth, &self.thickness, self.view.focal);
        let light = Vec3::new(-0.45, 0.6, 0.66).normalize();
        let bg = BACKGROUND.map(|c| c as f32);
        img.as_mut()
            .par_chunks_mut(w * 3)
            .enumerate()
            .for_each(|(y, row)| {
                for x in 0..w {
                    let k = y * w + x;
                    let z = depth[k];
                    if !z.is_finite() {
                        continue;
                    }
                    // The depth's slope along each axis, the one-sided difference of the
                    // smaller step (an edge is not smoothed into its background).
                    let slope = |a: Option<usize>, b: Option<usize>| {
                        let fa = a.map(|i| depth[i]).filter(|d| d.is_finite()).map(|d| z - d);
                        let fb = b.map(|i| depth[i]).filter(|d| d.is_finite()).map(|d| d - z);
                        match (fa, fb) {
                            (Some(p), Some(q)) => {
                                if p.abs() < q.abs() {
                                    p
                                } else {
                                    q
                                }
                            }
                            (Some(p), None) => p,
                            (None, Some(q)) => q,
                            (None, None) => 0.0,
                        }
                    };
                    let zu = slope((x > 0).then(|| k - 1), (x + 1 < w).then_some(k + 1));
                    let zv = slope((y > 0).then(|| k - w), (y + 1 < h).then_some(k + w));
                    // Camera frame: x right, y up, z towards the eye (image rows go down).
                    let n = Vec3::new(-zu * focal / z, zv * focal / z, 1.0).normalize();
                    let cos_t = n.z.clamp(0.0, 1.0);
                    let fresnel = 0.06 + 0.94 * (1.0 - cos_t).powi(5);
                    let refl = 2.0 * n.z * n - Vec3::Z;
                    let t = (0.5 * refl.y + 0.5).clamp(0.0, 1.0);
                    let sky = [
                        13.0 + (140.0 - 13.0) * t,
                        15.0 + (178.0 - 15.0) * t,
                        20.0 + (230.0 - 20.0) * t,
                    ];
                    // The chords overlap (a sphere of radius 0.75 spacing holds 1.77 cells
                    // of water): thickness in metres of water is about their sum / 1.77.
                    let th = thick[k] / 1.77;
                    let absorb = [5.0f32, 1.6, 0.8].map(|a| (-a * th).exp());
                    let lit = 0.45 + 0.55 * n.dot(light).max(0.0);
                    let water = [40.0 * lit, 150.0 * lit, 215.0 * lit];
                    let half = (light + Vec3::Z).normalize();
                    let spec = n.dot(half).max(0.0).powi(60) * 200.0;
                    for c in 0..3 {
                        let refr = bg[c] * absorb[c] + water[c] * (1.0 - absorb[c]);
                        let v = refr * (1.0 - fresnel) + sky[c] * fresnel + spec;
                        row[3 * x + c] = v.round().clamp(0.0, 255.0) as u8;
                    }
                }
            });
    }

    fn project(&mut self, particles: &[Particle]) {
        let mode = self.options.color_by;
        let range = self.options.color_range.unwrap_or_else(|| {
            // min and max are exact whatever the order, so this is deterministic too.
            particles
                .par_iter()
                .filter_map(|p| mode.value(p).filter(|v| v.is_finite()))
                .fold(
                    || (f32::INFINITY, f32::NEG_INFINITY),
                    |(lo, hi), v| (lo.min(v), hi.max(v)),
                )
                .reduce(
                    || (f32::INFINITY, f32::NEG_INFINITY),
                    |a, b| (a.0.min(b.0), a.1.max(b.1)),
                )
        });
        let (lo, span) = if range.1 > range.0 {
            (range.0, range.1 - range.0)
        } else {
            // One value (or none): the middle of the map.
            (range.0 - 0.5, 1.0)
        };
        let view = self.view;
        let r = self.options.particle_radius;
        let Size { width, height } = self.options.size;
        let (w, h) = (width as f32, height as f32);
        particles
            .par_iter()
            .map(|p| {
                let centre = Vec3::new(p.x, p.y, p.z);
                let Some((x, y, z)) = view.project(centre) else {
                    return Splat::default();
                };
                if z - r < NEAR || !(x.is_finite() && y.is_finite()) {
                    return Splat::default();
                }
                // Every particle covers at least the pixel its centre falls in.
                let rp = (view.focal * r / z).max(std::f32::consts::FRAC_1_SQRT_2);
                if x + rp < 0.0 || y + rp < 0.0 || x - rp > w || y - rp > h {
                    return Splat::default();
                }
                let colour = match mode.value(p) {
                    None => unpack_rgb(p.rgb),
                    Some(v) => colour_map((v - lo) / span),
                };
                Splat {
                    x,
                    y,
                    r: rp,
                    z,
                    colour,
                }
            })
            .collect_into_vec(&mut self.splats);
    }

    fn bin(&mut self) {
        for b in &mut self.bins {
            b.clear();
        }
        let h = self.options.size.height as f32;
        for (i, s) in self.splats.iter().enumerate() {
            if s.r == 0.0 {
                continue;
            }
            let last = self.bins.len() - 1;
            let top = ((s.y - s.r).clamp(0.0, h - 1.0) as usize / BAND).min(last);
            let bottom = ((s.y + s.r).clamp(0.0, h - 1.0) as usize / BAND).min(last);
            for b in &mut self.bins[top..=bottom] {
                b.push(i as u32);
            }
        }
    }

    /// Draws the basin's edges, one pixel wide, depth-tested against the particles. A
    /// particle against a wall pokes its radius through it, so an edge wins against
    /// anything less than 1.5 radii in front of it: water at the wall does not hide it,
    /// water across the basin does.
    fn draw_basin(&self, img: &mut RgbImage) {
        let (w, h) = img.dimensions();
        let corners = self.options.basin.corners();
        let bias = 1.5 * self.options.particle_radius;
        for (a, b) in Aabb::edges() {
            let Some((a, b)) = clip_near(&self.view, corners[a], corners[b]) else {
                continue;
            };
            let (pa, pb) = match (self.view.project(a), self.view.project(b)) {
                (Some(pa), Some(pb)) => (pa, pb),
                _ => continue,
            };
            let length = ((pb.0 - pa.0).powi(2) + (pb.1 - pa.1).powi(2)).sqrt();
            let n = (length * 2.0).ceil().clamp(1.0, 1e5) as u32;
            for k in 0..=n {
                let t = k as f32 / n as f32;
                let Some((x, y, z)) = self.view.project(a + (b - a) * t) else {
                    continue;
                };
                if x < 0.0 || y < 0.0 || x >= w as f32 || y >= h as f32 {
                    continue;
                }
                let (xi, yi) = (x as u32, y as u32);
                if z - bias < self.depth[(yi * w + xi) as usize] {
                    img.put_pixel(xi, yi, image::Rgb(BASIN_LINE));
                }
            }
        }
    }
}

/// One pass of a bilateral filter along `step` (`(1, 0)` rows, `(0, 1)` columns): a
/// Gaussian in pixels (σ = `radius_px`/2) times a Gaussian in the depth difference
/// (scale `fall`, m); background pixels (infinite depth) neither take nor give.
fn bilateral(
    src: &[f32],
    dst: &mut [f32],
    w: usize,
    h: usize,
    step: (usize, usize),
    radius_px: f32,
    fall: f32,
) {
    let reach = radius_px.ceil() as isize;
    let sigma2 = 2.0 * (0.5 * radius_px).max(0.5).powi(2);
    let weights: Vec<f32> = (-reach..=reach)
        .map(|i| (-((i * i) as f32) / sigma2).exp())
        .collect();
    dst.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate() {
            let d0 = src[y * w + x];
            if !d0.is_finite() {
                *out = d0;
                continue;
            }
            let (mut sum, mut wsum) = (0.0f32, 0.0f32);
            for (j, i) in (-reach..=reach).enumerate() {
                let (xx, yy) = (
                    x as isize + i * step.0 as isize,
                    y as isize + i * step.1 as isize,
                );
                if xx < 0 || yy < 0 || xx >= w as isize || yy >= h as isize {
                    continue;
                }
                let d = src[yy as usize * w + xx as usize];
                if !d.is_finite() {
                    continue;
                }
                let dd = (d - d0) / fall;
                let wt = weights[j] * (-dd * dd).exp();
                sum += d * wt;
                wsum += wt;
            }
            *out = if wsum > 0.0 { sum / wsum } else { d0 };
        }
    });
}

/// Cuts the part of segment `a`–`b` that lies nearer than [`NEAR`]; `None` if all of it does.
fn clip_near(view: &View, a: Vec3, b: Vec3) -> Option<(Vec3, Vec3)> {
    let near = 2.0 * NEAR;
    let (za, zb) = (
        (a - view.eye).dot(view.forward),
        (b - view.eye).dot(view.forward),
    );
    match (za >= near, zb >= near) {
        (true, true) => Some((a, b)),
        (false, false) => None,
        (true, false) => Some((a, a + (b - a) * ((za - near) / (za - zb)))),
        (false, true) => Some((b + (a - b) * ((zb - near) / (zb - za)), b)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_bad_ones_are_refused() {
        assert_eq!(
            "640x480".parse::<Size>().unwrap(),
            Size {
                width: 640,
                height: 480
            }
        );
        for bad in [
            "", "640", "640x", "x480", "0x10", "10x0", "9000x10", "a x b", "-1x5", "+5x5",
        ] {
            let e = bad.parse::<Size>().unwrap_err();
            assert!(e.to_string().contains("WIDTHxHEIGHT"), "{bad}");
        }
    }

    #[test]
    fn an_empty_frame_without_the_basin_is_all_background() {
        let mut opts = RenderOptions::new(Aabb {
            min: [0.0; 3],
            max: [1.0; 3],
        });
        opts.size = Size {
            width: 37,
            height: 23,
        };
        opts.draw_basin = false;
        let img = Renderer::new(opts).unwrap().render(&[]);
        assert!(img.pixels().all(|p| p.0 == BACKGROUND));
    }
}
