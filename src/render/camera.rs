//! The camera: an orbit around the basin centre, set by azimuth, elevation and zoom.

use glam::Vec3;

use crate::sim::params::InvalidParam;

/// Vertical (or, for a portrait image, horizontal) field of view at zoom 1, degrees.
pub const FIELD_OF_VIEW_DEG: f32 = 40.0;

/// Points nearer to the eye than this (m, along the view direction) are not drawn.
pub const NEAR: f32 = 0.01;

/// An axis-aligned box, m (the basin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// The lowest corner.
    pub min: [f32; 3],
    /// The highest corner.
    pub max: [f32; 3],
}

impl Aabb {
    /// The centre.
    pub fn centre(&self) -> Vec3 {
        (Vec3::from(self.min) + Vec3::from(self.max)) * 0.5
    }

    /// Half the diagonal: the radius of the sphere through the corners.
    pub fn radius(&self) -> f32 {
        (Vec3::from(self.max) - Vec3::from(self.min)).length() * 0.5
    }

    /// The eight corners; corner `i` takes `max` on axis `k` where bit `k` of `i` is set.
    pub fn corners(&self) -> [Vec3; 8] {
        std::array::from_fn(|i| {
            Vec3::new(
                if i & 1 != 0 { self.max[0] } else { self.min[0] },
                if i & 2 != 0 { self.max[1] } else { self.min[1] },
                if i & 4 != 0 { self.max[2] } else { self.min[2] },
            )
        })
    }

    /// The twelve edges, as pairs of indices into [`corners`](Self::corners).
    pub fn edges() -> [(usize, usize); 12] {
        let mut edges = [(0, 0); 12];
        let mut n = 0;
        for i in 0..8usize {
            for bit in [1, 2, 4] {
                if i & bit == 0 {
                    edges[n] = (i, i | bit);
                    n += 1;
                }
            }
        }
        edges
    }
}

/// Where the camera looks from. z is up; the camera orbits the centre of the basin.
///
/// At azimuth 0 the camera stands on the −y side looking towards +y (x to the right, z up:
/// "from the front"); a positive azimuth turns it anticlockwise seen from above, so at 90°
/// it stands on the +x side looking towards −x. A positive elevation raises it above the
/// centre, looking down. The eye is at the distance at which the basin's bounding sphere
/// just fills the shorter side of the image at zoom 1; zoom narrows the field of view
/// (a telephoto zoom), so zoom 2 doubles every offset from the image centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Degrees anticlockwise about z from the front view (default: `30`). Any finite value.
    pub azimuth_deg: f32,
    /// Degrees above the horizontal (default: `20`), from −90 (from below) to 90 (from above).
    pub elevation_deg: f32,
    /// Magnification (default: `1`), greater than 0 and at most 100.
    pub zoom: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            azimuth_deg: 30.0,
            elevation_deg: 20.0,
            zoom: 1.0,
        }
    }
}

impl Camera {
    /// Checks every value against its allowed range.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        let bad = |key: &str, value: f32, allowed: &str| InvalidParam {
            key: key.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        };
        if !self.azimuth_deg.is_finite() {
            return Err(bad(
                "azimuth",
                self.azimuth_deg,
                "any finite number of degrees",
            ));
        }
        if !(-90.0..=90.0).contains(&self.elevation_deg) {
            return Err(bad("elevation", self.elevation_deg, "-90 to 90 degrees"));
        }
        if !(self.zoom > 0.0 && self.zoom <= 100.0) {
            return Err(bad("zoom", self.zoom, "greater than 0, at most 100"));
        }
        Ok(())
    }

    /// The view of `basin` from this camera in an image of `width` × `height` pixels.
    pub fn view(&self, basin: &Aabb, width: u32, height: u32) -> View {
        let (az, el) = (
            self.azimuth_deg.to_radians(),
            self.elevation_deg.to_radians(),
        );
        let centre = basin.centre();
        let half_fov = (FIELD_OF_VIEW_DEG.to_radians()) * 0.5;
        let distance = basin.radius().max(1e-3) / half_fov.sin();
        let towards_eye = Vec3::new(az.sin() * el.cos(), -az.cos() * el.cos(), el.sin());
        let eye = centre + distance * towards_eye;
        let forward = -towards_eye;
        // Independent of the elevation, so looking straight down is still well defined.
        let right = Vec3::new(az.cos(), az.sin(), 0.0);
        let up = right.cross(forward);
        let focal = self.zoom * (width.min(height) as f32 * 0.5) / half_fov.tan();
        View {
            eye,
            right,
            up,
            forward,
            focal,
            cx: width as f32 * 0.5,
            cy: height as f32 * 0.5,
        }
    }
}

/// A camera placed in a scene: a pinhole projection onto the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Eye position, m.
    pub eye: Vec3,
    /// Unit vector to the image's right.
    pub right: Vec3,
    /// Unit vector to the image's top.
    pub up: Vec3,
    /// Unit view direction.
    pub forward: Vec3,
    /// Focal length, pixels.
    pub focal: f32,
    /// Image centre, pixels from the left edge.
    pub cx: f32,
    /// Image centre, pixels from the top edge.
    pub cy: f32,
}

impl View {
    /// Projects a point: `(x, y)` in pixels from the top-left corner (pixel `(i, j)` covers
    /// `[i, i+1) × [j, j+1)`) and the depth along the view direction, m. `None` when the
    /// point is nearer than [`NEAR`] or behind the eye.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32, f32)> {
        let d = p - self.eye;
        let z = d.dot(self.forward);
        if z < NEAR {
            return None;
        }
        let s = self.focal / z;
        Some((
            self.cx + s * d.dot(self.right),
            self.cy - s * d.dot(self.up),
            z,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_basin_centre_projects_to_the_image_centre_from_anywhere() {
        let basin = Aabb {
            min: [0.0; 3],
            max: [4.0, 2.0, 3.0],
        };
        for (az, el) in [(0.0, 0.0), (90.0, 30.0), (-135.0, -60.0), (10.0, 90.0)] {
            let cam = Camera {
                azimuth_deg: az,
                elevation_deg: el,
                zoom: 1.5,
            };
            let v = cam.view(&basin, 320, 200);
            let (x, y, z) = v.project(basin.centre()).unwrap();
            assert!(
                (x - 160.0).abs() < 1e-3 && (y - 100.0).abs() < 1e-3,
                "{az} {el}"
            );
            assert!(z > basin.radius());
            assert!(v.right.dot(v.up).abs() < 1e-6 && v.up.dot(v.forward).abs() < 1e-6);
        }
    }

    #[test]
    fn every_edge_joins_corners_one_axis_apart() {
        let edges = Aabb::edges();
        for (a, b) in edges {
            assert_eq!((a ^ b).count_ones(), 1);
        }
        let mut sorted = edges.to_vec();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 12);
    }

    #[test]
    fn out_of_range_values_name_the_key() {
        for (cam, key) in [
            (
                Camera {
                    elevation_deg: 91.0,
                    ..Camera::default()
                },
                "elevation",
            ),
            (
                Camera {
                    zoom: 0.0,
                    ..Camera::default()
                },
                "zoom",
            ),
            (
                Camera {
                    azimuth_deg: f32::NAN,
                    ..Camera::default()
                },
                "azimuth",
            ),
        ] {
            assert_eq!(cam.validate().unwrap_err().key, key);
        }
        assert!(Camera::default().validate().is_ok());
    }
}
