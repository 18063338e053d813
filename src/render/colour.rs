//! What colour a particle gets.

use crate::frame::Particle;

/// What a particle's colour shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ColorBy {
    /// The rainbow by particle id, as in the paper: the particle's own `rgb` (the default).
    #[default]
    Id,
    /// Height `z`, m, through the colour map.
    Height,
    /// Speed `|v|`, m/s, through the colour map.
    Speed,
    /// Density, kg/m³, through the colour map.
    Density,
}

impl ColorBy {
    /// Every mode, by its command-line name.
    pub const ALL: [(&'static str, ColorBy); 4] = [
        ("id", ColorBy::Id),
        ("height", ColorBy::Height),
        ("speed", ColorBy::Speed),
        ("density", ColorBy::Density),
    ];

    /// The value the colour map shows, or `None` for [`ColorBy::Id`].
    pub fn value(self, p: &Particle) -> Option<f32> {
        match self {
            ColorBy::Id => None,
            ColorBy::Height => Some(p.z),
            ColorBy::Speed => Some((p.vx * p.vx + p.vy * p.vy + p.vz * p.vz).sqrt()),
            ColorBy::Density => Some(p.density),
        }
    }
}

impl std::str::FromStr for ColorBy {
    type Err = UnknownColorMode;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .iter()
            .find(|(name, _)| *name == s)
            .map(|&(_, mode)| mode)
            .ok_or_else(|| UnknownColorMode(s.into()))
    }
}

/// A colour mode name that is not one of [`ColorBy::ALL`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("unknown colour mode `{0}`: expected one of id, height, speed, density")]
pub struct UnknownColorMode(pub String);

/// Matplotlib's viridis (CC0), sampled at ten evenly spaced points: dark blue-violet at 0,
/// yellow at 1, its lightness rising all the way, so it reads in grey too.
const VIRIDIS: [[f32; 3]; 10] = [
    [68.0, 1.0, 84.0],
    [72.0, 40.0, 120.0],
    [62.0, 73.0, 137.0],
    [49.0, 104.0, 142.0],
    [38.0, 130.0, 142.0],
    [31.0, 158.0, 137.0],
    [53.0, 183.0, 121.0],
    [110.0, 206.0, 88.0],
    [181.0, 222.0, 43.0],
    [253.0, 231.0, 37.0],
];

/// The colour map at `t` in `[0, 1]` (clamped; NaN maps to 0), as linear 0–255 channels.
pub fn colour_map(t: f32) -> [f32; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f32;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f32;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    std::array::from_fn(|k| a[k] + (b[k] - a[k]) * f)
}

/// Unpacks `0x00RRGGBB` into 0–255 channels.
pub fn unpack_rgb(rgb: u32) -> [f32; 3] {
    [
        ((rgb >> 16) & 0xff) as f32,
        ((rgb >> 8) & 0xff) as f32,
        (rgb & 0xff) as f32,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_map_gets_lighter_from_low_to_high() {
        let luma = |c: [f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        let mut last = -1.0;
        for k in 0..=100 {
            let l = luma(colour_map(k as f32 / 100.0));
            assert!(l > last, "at {k}");
            last = l;
        }
        assert_eq!(colour_map(-1.0), colour_map(0.0));
        assert_eq!(colour_map(2.0), VIRIDIS[9]);
        assert_eq!(colour_map(f32::NAN), VIRIDIS[0]);
    }

    #[test]
    fn modes_parse_by_name_and_unknown_ones_are_refused() {
        assert_eq!("speed".parse::<ColorBy>().unwrap(), ColorBy::Speed);
        let e = "hue".parse::<ColorBy>().unwrap_err();
        assert!(e.to_string().contains("`hue`"));
        assert_eq!(unpack_rgb(0x00ff8001), [255.0, 128.0, 1.0]);
    }
}
