//! Kernel contracts (after SPlisHSPlasH's kernel tests): normalisation, sign, support,
//! symmetry, and the gradient against a finite difference.

use fountain::sim::Kernels;
use glam::Vec3A;

/// The spiky kernel itself, `15/(π h⁶) (h − r)³`, whose gradient the solver uses.
fn spiky(h: f32, r: f32) -> f32 {
    if r < h {
        15.0 / (std::f32::consts::PI * h.powi(6)) * (h - r).powi(3)
    } else {
        0.0
    }
}

fn lattice(spacing: f32, reach: i32) -> impl Iterator<Item = Vec3A> {
    (-reach..=reach).flat_map(move |x| {
        (-reach..=reach).flat_map(move |y| {
            (-reach..=reach).map(move |z| Vec3A::new(x as f32, y as f32, z as f32) * spacing)
        })
    })
}

#[test]
fn poly6_sums_to_one_over_a_fine_lattice() {
    // Σ_j V W(x_j) ≈ 1 when the lattice resolves the kernel.
    for h in [0.2f32, 1.0, 3.0] {
        let k = Kernels::new(h);
        let s = h / 12.0;
        let sum: f64 = lattice(s, 13)
            .map(|p| (k.poly6(p.length_squared()) * s.powi(3)) as f64)
            .sum();
        assert!((sum - 1.0).abs() < 0.01, "h = {h}: Σ V W = {sum}");
    }
}

#[test]
fn poly6_density_on_the_scene_lattice_is_near_rest() {
    // Spacing 0.1, h = 0.2, unit mass: the paper's units. The raw sum over-counts by
    // about 1 % (the solver corrects the mass for it); it must not be far off.
    let k = Kernels::new(0.2);
    let rho: f32 = lattice(0.1, 2).map(|p| k.poly6(p.length_squared())).sum();
    assert!((rho / 1000.0 - 1.0).abs() < 0.03, "ρ = {rho}");
}

#[test]
fn poly6_is_nonnegative_and_zero_at_and_past_h() {
    let k = Kernels::new(0.2);
    for i in 0..=300 {
        let r = i as f32 * 0.001;
        let w = k.poly6(r * r);
        assert!(w >= 0.0, "W({r}) = {w}");
        if r >= 0.2 {
            assert_eq!(w, 0.0, "W({r}) must vanish outside the support");
        }
    }
    assert!(k.poly6(0.0) > k.poly6(0.01), "poly6 peaks at 0");
}

#[test]
fn spiky_gradient_is_antisymmetric_and_vanishes_at_zero_and_h() {
    let k = Kernels::new(0.2);
    assert_eq!(k.spiky_grad(Vec3A::ZERO), Vec3A::ZERO);
    assert_eq!(k.spiky_grad(Vec3A::new(0.2, 0.0, 0.0)), Vec3A::ZERO);
    assert_eq!(k.spiky_grad(Vec3A::new(0.0, 0.3, 0.0)), Vec3A::ZERO);
    let near_h = k.spiky_grad(Vec3A::new(0.0, 0.0, 0.1999)).length();
    assert!(near_h < 1e-2 * k.spiky_grad(Vec3A::new(0.0, 0.0, 0.1)).length());
    for r in [
        Vec3A::new(0.05, -0.02, 0.01),
        Vec3A::new(-0.1, 0.1, 0.03),
        Vec3A::new(0.0, 0.0, 0.15),
    ] {
        let g = k.spiky_grad(r);
        assert_eq!(g, -k.spiky_grad(-r), "∇W(−r) = −∇W(r)");
        assert!(g.dot(r) < 0.0, "the gradient points towards the centre");
    }
}

#[test]
fn spiky_gradient_matches_a_finite_difference_of_spiky() {
    let h = 0.2;
    let k = Kernels::new(h);
    for r in [0.03f32, 0.08, 0.12, 0.17] {
        let e = 1e-3;
        let fd = (spiky(h, r + e) - spiky(h, r - e)) / (2.0 * e);
        let g = k.spiky_grad(Vec3A::new(r, 0.0, 0.0)).x;
        assert!(
            (g - fd).abs() < 1e-3 * fd.abs().max(1.0),
            "r = {r}: {g} vs {fd}"
        );
    }
}

#[test]
fn gradients_cancel_over_a_symmetric_neighbourhood() {
    let k = Kernels::new(0.2);
    let sum: Vec3A = lattice(0.1, 2).map(|p| k.spiky_grad(p)).sum();
    assert!(sum.length() < 1e-2, "Σ ∇W = {sum}");
}
