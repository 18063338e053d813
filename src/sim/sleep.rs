//! Sleeping water (docs/SOLVER.md, "Sleeping water"): a body of water at rest stops
//! being predicted, listed and solved.
//!
//! A particle is *calm* in a step when it is slower than `sleep.speed` and compressed by
//! at most `sleep.error`. A body of water (the particles connected through the last
//! substep's neighbour lists) whose every particle has been calm for `sleep.after`
//! seconds falls asleep as a whole, an *island*, as rigid-body engines put islands of
//! touching bodies to sleep: its velocities are zero, and its positions and densities
//! are held. It wakes as a whole when an awake particle comes within the kernel's reach
//! of any of its particles, or when the pump changes and it holds water in the faucet.
//!
//! Whole bodies, not single particles: a resting column sloshes at a few mm/s for many
//! seconds, and particles put to sleep one by one inside it, with awake neighbours that
//! pushed off them, kept it sloshing for as long as the run lasted (measured:
//! docs/SOLVER.md). An island has no awake neighbour, so while it sleeps nothing acts
//! on it and it acts on nothing; in the one step in which a particle touches it, it is
//! matter the particle pushes off with its own multiplier, as off the walls.
//!
//! Every decision is made in the particles' (cell) order, or by setting flags that are
//! only ever set: the result is the same at any thread count.

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use super::World;
use super::grid::BLOCK;
use super::params::SleepParams;
use super::solver::gather;

/// The island of an awake particle.
const AWAKE: u32 = u32::MAX;

/// The sleep state of every particle, in the solver's (cell) order unless said otherwise.
#[derive(Debug)]
pub(super) struct Sleep {
    /// Steps each awake particle has been calm, up to `after`.
    calm: Vec<u32>,
    /// The island each particle sleeps in (named by the id of one of its particles), or
    /// [`AWAKE`].
    island: Vec<u32>,
    /// Reorder buffer for `calm` and `island`.
    next: Vec<u32>,
    /// Reorder buffer for the held densities.
    held_next: Vec<f32>,
    /// Union-find parents of the sets of ready particles, by (cell-order) index.
    parent: Vec<u32>,
    /// Whether each ready particle has a neighbour that is not ready; then, per
    /// union-find root, whether its set has one.
    restless: Vec<bool>,
    /// Islands to wake, by label (a particle id).
    wake: Vec<AtomicBool>,
    /// Particles asleep.
    asleep: u32,
    /// Calm steps before a body sleeps.
    after: u32,
    /// `sleep.speed²`, m²/s².
    speed2: f32,
    /// The density above which a particle is not calm, kg/m³.
    max_density: f32,
}

/// Which particles sleep: a view of [`Sleep`] the solver's passes test.
#[derive(Clone, Copy, Debug)]
pub(super) struct Asleep<'a> {
    island: &'a [u32],
}

impl Asleep<'_> {
    /// Whether the particle at (cell-order) index `i` is asleep.
    #[inline(always)]
    pub(super) fn at(&self, i: usize) -> bool {
        self.island[i] != AWAKE
    }
}

/// Whether particle `i` is asleep, where the scene lets water sleep.
#[inline(always)]
pub(super) fn asleep(view: Option<Asleep<'_>>, i: usize) -> bool {
    view.is_some_and(|a| a.at(i))
}

impl Sleep {
    /// Every particle awake, for a scene with `n` particles, steps of `dt` and rest
    /// density `rho0`.
    pub(super) fn new(p: &SleepParams, n: usize, dt: f32, rho0: f32) -> Self {
        Self {
            calm: vec![0; n],
            island: vec![AWAKE; n],
            next: vec![0; n],
            held_next: vec![0.0; n],
            parent: vec![0; n],
            restless: vec![false; n],
            wake: (0..n).map(|_| AtomicBool::new(false)).collect(),
            asleep: 0,
            after: p.steps(dt),
            speed2: p.speed * p.speed,
            max_density: rho0 * (1.0 + 0.01 * p.error),
        }
    }

    pub(super) fn view(&self) -> Asleep<'_> {
        Asleep {
            island: &self.island,
        }
    }

    /// Particles asleep.
    pub(super) fn count(&self) -> u32 {
        self.asleep
    }

    /// Bytes the sleep state holds.
    pub(super) fn buffer_bytes(&self) -> usize {
        let u = |v: &Vec<u32>| 4 * v.capacity();
        u(&self.calm)
            + u(&self.island)
            + u(&self.next)
            + u(&self.parent)
            + 4 * self.held_next.capacity()
            + self.restless.capacity()
            + self.wake.capacity()
    }

    /// Reorders the state to `perm` (`new[k] = old[perm[k]]`) with the particles, and
    /// the held `density` with it (the solver measures it again for the awake).
    pub(super) fn reorder(&mut self, perm: &[u32], density: &mut Vec<f32>) {
        for v in [&mut self.calm, &mut self.island] {
            gather(perm, v, &mut self.next);
            std::mem::swap(v, &mut self.next);
        }
        gather(perm, density, &mut self.held_next);
        std::mem::swap(density, &mut self.held_next);
    }

    /// Wakes every island `wake` names, and clears the names.
    fn wake_marked(&mut self) {
        let wake = &self.wake;
        self.asleep = self
            .island
            .par_iter_mut()
            .zip(self.calm.par_iter_mut())
            .with_min_len(BLOCK)
            .map(|(island, calm)| {
                if *island != AWAKE && wake[*island as usize].load(Ordering::Relaxed) {
                    (*island, *calm) = (AWAKE, 0);
                }
                u32::from(*island != AWAKE)
            })
            .sum();
        self.wake
            .par_iter()
            .with_min_len(4096)
            .for_each(|w| w.store(false, Ordering::Relaxed));
    }
}

/// The root of `i`'s set, halving the path on the way.
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let up = parent[parent[i as usize] as usize];
        parent[i as usize] = up;
        i = up;
    }
    i
}

impl World {
    /// Which particles sleep (`None` where the scene lets no water sleep).
    pub(super) fn asleep_view(&self) -> Option<Asleep<'_>> {
        self.sleep.as_ref().map(Sleep::view)
    }

    /// Wakes every island that holds water inside the faucet: the pump changed.
    pub(super) fn wake_faucet(&mut self) {
        let (Some(sleep), Some(faucet)) = (self.sleep.as_mut(), self.derived.faucet) else {
            return;
        };
        if sleep.asleep == 0 {
            return;
        }
        for (&island, &x) in sleep.island.iter().zip(&self.particles.pos) {
            if island != AWAKE && faucet.contains(x) {
                sleep.wake[island as usize].store(true, Ordering::Relaxed);
            }
        }
        sleep.wake_marked();
    }

    /// After a step: which islands an awake particle touched (they wake), which
    /// particles were calm, and which bodies of water have been calm long enough to
    /// sleep, from the final velocities and densities and the last substep's lists.
    pub(super) fn update_sleep(&mut self) {
        let Some(sleep) = self.sleep.as_mut() else {
            return;
        };
        let grid = &self.grid;
        let (vel, density, id) = (
            &self.particles.vel,
            &self.scratch.density,
            &self.particles.id,
        );
        // Touched islands wake (a sleeper has no list: the awake particles that list it
        // name its island).
        if sleep.asleep > 0 {
            let (island, wake) = (&sleep.island, &sleep.wake);
            (0..island.len())
                .into_par_iter()
                .with_min_len(BLOCK)
                .filter(|&i| island[i] == AWAKE)
                .for_each(|i| {
                    for &j in grid.neighbours(i) {
                        let isl = island[j as usize];
                        if isl != AWAKE {
                            wake[isl as usize].store(true, Ordering::Relaxed);
                        }
                    }
                });
            sleep.wake_marked();
        }
        // Calm steps of the awake particles.
        let (after, speed2, max_density) = (sleep.after, sleep.speed2, sleep.max_density);
        let ready: usize = sleep
            .calm
            .par_iter_mut()
            .zip(sleep.island.par_iter())
            .enumerate()
            .with_min_len(BLOCK)
            .map(|(i, (c, &island))| {
                if island != AWAKE {
                    return 0;
                }
                let calm = vel[i].length_squared() < speed2 && density[i] <= max_density;
                *c = if calm { (*c + 1).min(after) } else { 0 };
                usize::from(*c >= after)
            })
            .sum();
        if ready == 0 {
            return;
        }
        // The bodies of awake water whose every particle is ready fall asleep. A body
        // is all ready exactly when a set of ready particles joined through their lists
        // has no neighbour that is not ready (on a path from it to one, the last ready
        // particle would have one), so only the ready particles are joined, and the
        // cost follows the water that is nearly at rest. The sets are joined in (cell)
        // order on one thread, each root the smallest index of its set, so the roots are
        // the same at any thread count; an island is named by its root's particle id,
        // which the cell sort does not change.
        let n = sleep.calm.len();
        let (calm, island) = (&sleep.calm, &mut sleep.island);
        let (parent, restless) = (&mut sleep.parent, &mut sleep.restless);
        let is_ready = |i: usize| island[i] == AWAKE && calm[i] >= after;
        for (i, p) in parent.iter_mut().enumerate() {
            *p = i as u32;
        }
        restless.fill(false);
        for i in (0..n).filter(|&i| is_ready(i)) {
            for &j in grid.neighbours(i) {
                let j = j as usize;
                if !is_ready(j) {
                    restless[i] = true;
                } else if j > i {
                    // The lists of awake particles are symmetric: each pair once.
                    let (ri, rj) = (find(parent, i as u32), find(parent, j as u32));
                    if ri != rj {
                        parent[ri.max(rj) as usize] = ri.min(rj);
                    }
                }
            }
        }
        for i in (0..n).filter(|&i| is_ready(i)) {
            let r = find(parent, i as u32) as usize;
            restless[r] |= restless[i];
        }
        let mut fell = 0;
        for i in 0..n {
            if island[i] == AWAKE && calm[i] >= after {
                let r = find(parent, i as u32) as usize;
                if !restless[r] {
                    island[i] = id[r];
                    fell += 1;
                }
            }
        }
        if fell > 0 {
            sleep.asleep += fell;
            self.particles
                .vel
                .par_iter_mut()
                .zip(island.par_iter())
                .with_min_len(BLOCK)
                .for_each(|(v, &isl)| {
                    if isl != AWAKE {
                        *v = glam::Vec3A::ZERO;
                    }
                });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A drop lifted over a sleeping pool falls freely while the pool sleeps on, and the
    /// pool wakes in the step the drop comes within the kernel's reach of it: after a
    /// free fall of between `0.5 m − h` and `0.5 m`.
    #[test]
    fn a_drop_wakes_a_sleeping_pool_when_it_touches_it() {
        let mut scene = crate::physics::shallow_pool_scene();
        scene.sleep.enabled = true;
        let (h, dt, g) = (scene.fluid.h(), scene.time.dt, 9.81f32);
        let mut w = World::new(scene).unwrap();
        for _ in 0..1800 {
            w.step();
            if w.asleep() as usize == w.len() {
                break;
            }
        }
        assert_eq!(w.asleep() as usize, w.len(), "the pool fell asleep");
        let pos = &w.particles.pos;
        let top = (0..pos.len())
            .max_by(|&a, &b| pos[a].z.total_cmp(&pos[b].z))
            .unwrap();
        w.particles.pos[top].z += 0.5;
        let sleep = w.sleep.as_mut().unwrap();
        (sleep.island[top], sleep.calm[top]) = (AWAKE, 0);
        sleep.asleep -= 1;
        let steps = |fall: f32| (2.0 * fall / g).sqrt() / dt;
        let (earliest, latest) = (steps(0.5 - h).floor() as u32, steps(0.5).ceil() as u32 + 1);
        for s in 1..=latest {
            w.step();
            if w.asleep() == 0 {
                assert!(
                    s >= earliest,
                    "woken after {s} steps, before the drop could touch"
                );
                return;
            }
            assert_eq!(
                w.asleep() as usize,
                w.len() - 1,
                "step {s}: the pool sleeps on"
            );
        }
        panic!("the drop fell {latest} steps without waking the pool");
    }
}
