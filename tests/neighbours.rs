//! The grid's neighbour lists equal brute force, on random particle sets that include
//! particles on cell borders and at the box's corners.

use fountain::sim::Grid;
use glam::Vec3A;
use proptest::prelude::*;

fn brute_force(points: &[Vec3A], h: f32) -> Vec<Vec<usize>> {
    (0..points.len())
        .map(|i| {
            (0..points.len())
                .filter(|&j| j != i && (points[i] - points[j]).length_squared() < h * h)
                .collect()
        })
        .collect()
}

/// Neighbour sets from the grid, mapped back to input indices.
fn from_grid(points: &[Vec3A], min: Vec3A, max: Vec3A, h: f32) -> Vec<Vec<usize>> {
    let mut grid = Grid::new(min, max, h);
    let perm = grid.sort(points).to_vec();
    let sorted: Vec<Vec3A> = perm.iter().map(|&p| points[p as usize]).collect();
    grid.build_neighbours(&sorted);
    let mut out = vec![Vec::new(); points.len()];
    for (k, &orig) in perm.iter().enumerate() {
        let mut n: Vec<usize> = grid
            .neighbours(k)
            .iter()
            .map(|&j| perm[j as usize] as usize)
            .collect();
        n.sort();
        out[orig as usize] = n;
    }
    out
}

/// A coordinate that is often exactly on a cell border, a wall, or random.
fn coord(lo: f32, hi: f32, h: f32) -> impl Strategy<Value = f32> {
    let cells = ((hi - lo) / h).ceil() as u32;
    prop_oneof![
        (lo..=hi),
        (0..=cells).prop_map(move |c| (lo + c as f32 * h).min(hi)),
        Just(lo),
        Just(hi),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn grid_neighbours_equal_brute_force(
        h in prop_oneof![Just(0.2f32), 0.05f32..1.0],
        extent in (0.1f32..3.0, 0.1f32..3.0, 0.1f32..3.0),
        seed in proptest::collection::vec((0u8..4, 0.0f32..1.0, 0.0f32..1.0, 0.0f32..1.0), 0..300),
    ) {
        let min = Vec3A::new(-0.5, 0.0, 1.0);
        let max = min + Vec3A::new(extent.0, extent.1, extent.2);
        // Map unit samples into the box, snapping some to cell borders and corners.
        let points: Vec<Vec3A> = seed.iter().map(|&(kind, a, b, c)| {
            let u = Vec3A::new(a, b, c);
            let p = min + u * (max - min);
            match kind {
                0 => p,
                1 => (min + ((p - min) / h).round() * h).min(max),
                2 => Vec3A::select(u.cmplt(Vec3A::splat(0.5)), min, max),
                _ => Vec3A::new(p.x, min.y, max.z),
            }
        }).collect();
        prop_assert_eq!(from_grid(&points, min, max, h), brute_force(&points, h));
    }

    #[test]
    fn border_coordinates_are_found(
        xs in proptest::collection::vec((coord(0.0, 1.0, 0.2), coord(0.0, 1.0, 0.2), coord(0.0, 0.6, 0.2)), 1..200),
    ) {
        let points: Vec<Vec3A> = xs.iter().map(|&(x, y, z)| Vec3A::new(x, y, z)).collect();
        let (min, max) = (Vec3A::ZERO, Vec3A::new(1.0, 1.0, 0.6));
        prop_assert_eq!(from_grid(&points, min, max, 0.2), brute_force(&points, 0.2));
    }
}

#[test]
fn a_box_smaller_than_the_kernel_lists_every_pair_once() {
    let (min, max) = (Vec3A::ZERO, Vec3A::splat(0.05));
    let points: Vec<Vec3A> = (0..50).map(|i| Vec3A::splat(i as f32 * 0.001)).collect();
    let lists = from_grid(&points, min, max, 0.2);
    for (i, l) in lists.iter().enumerate() {
        assert_eq!(l.len(), 49, "particle {i}");
    }
}

#[test]
fn every_implementation_lists_the_same_neighbours_in_the_same_order() {
    use fountain::sim::simd::Path;
    let points: Vec<Vec3A> = (0..3000u32)
        .map(|i| {
            let u = |k: u32| fountain::sim::fountain::unit_random(5, k as u64, i) * 2.0;
            Vec3A::new(u(0), u(1), u(2) * 0.5)
        })
        .collect();
    let lists = |path: Path| {
        let mut grid = Grid::new(Vec3A::ZERO, Vec3A::new(2.0, 2.0, 1.0), 0.2);
        let perm = grid.sort(&points).to_vec();
        let sorted: Vec<Vec3A> = perm.iter().map(|&p| points[p as usize]).collect();
        grid.build_neighbours_with(&sorted, path);
        (0..points.len())
            .map(|k| grid.neighbours(k).to_vec())
            .collect::<Vec<_>>()
    };
    let portable = lists(Path::Portable);
    for path in Path::available() {
        assert!(lists(path) == portable, "{path:?} lists other neighbours");
    }
}

/// Regression: binning with an f32 reciprocal put two particles 0.9999999 h apart into
/// cells 7 and 9, so neither listed the other (found by the property test above).
#[test]
fn a_pair_just_inside_h_is_found_across_a_rounded_cell_border() {
    let h = 0.265_860_83f32;
    let min = Vec3A::new(-0.5, 0.0, 1.0);
    let max = min + Vec3A::new(0.1, 0.1, 2.656_104_3);
    let points = [
        Vec3A::new(-0.5, 0.0, 3.126_886_6),
        Vec3A::new(-0.5, 0.0, 3.392_747_4),
    ];
    assert!((points[0] - points[1]).length_squared() < h * h);
    assert_eq!(from_grid(&points, min, max, h), vec![vec![1], vec![0]]);
}
