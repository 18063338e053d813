//! The PBF step (Macklin & Müller 2013, Algorithm 1) as a list of named stages.
//!
//! Every stage is a Jacobi sweep: particle `i` reads the previous arrays and writes only
//! its own slot of a new one, in a fixed neighbour order. So each result is the same
//! whatever the thread count; the few reductions are summed sequentially.

use glam::Vec3A;
use rayon::prelude::*;

use super::fountain::unit_random;
use super::grid::{BLOCK, NeighbourBlock};
use super::params::{
    EffectRate, OVER_RELAXED_CAP, S_CORR_REFERENCE_DT, S_CORR_REFERENCE_H, XSPH_REFERENCE_DT,
};
use super::simd::Sums;
use super::simd::{self, Path};
use super::sleep::{Sleep, asleep};
use super::{StageTimes, StepDiagnostics, World, vorticity};

/// Particles per parallel work item of the passes over the neighbour lists: a quarter
/// of a [`BLOCK`], so that two threads share a pass to within an eighth of a block
/// (whole blocks left one thread idle at the end of a pass). Each item lies in one block.
const TASK: usize = BLOCK / 4;

/// Runs `f(item's first particle, its block, the first particle's index in the block)`
/// for every [`TASK`]-sized item of `out`, in parallel, one item per task.
fn per_task<T: Send>(
    blocks: &[NeighbourBlock],
    out: impl IndexedParallelIterator<Item = T>,
    f: impl Fn(usize, &NeighbourBlock, usize, T) + Sync,
) {
    out.enumerate().with_max_len(1).for_each(|(t, chunk)| {
        let first = t * TASK;
        f(first, &blocks[first / BLOCK], first % BLOCK, chunk);
    });
}

/// Runs `f(i, neighbours of i, &mut out[i])` for every particle, in parallel.
pub(super) fn per_particle<T: Send>(
    blocks: &[NeighbourBlock],
    out: &mut [T],
    f: impl Fn(usize, &[u32], &mut T) + Sync,
) {
    per_task(
        blocks,
        out.par_chunks_mut(TASK),
        |first, block, at, chunk| {
            for (k, o) in chunk.iter_mut().enumerate() {
                f(first + k, block.of(at + k), o);
            }
        },
    );
}

/// [`per_particle`] with two outputs per particle.
pub(super) fn per_particle2<T: Send, U: Send>(
    blocks: &[NeighbourBlock],
    out: &mut [T],
    out2: &mut [U],
    f: impl Fn(usize, &[u32], &mut T, &mut U) + Sync,
) {
    let items = out.par_chunks_mut(TASK).zip(out2.par_chunks_mut(TASK));
    per_task(blocks, items, |first, block, at, (chunk, chunk2)| {
        for (k, (o, o2)) in chunk.iter_mut().zip(chunk2.iter_mut()).enumerate() {
            f(first + k, block.of(at + k), o, o2);
        }
    });
}

/// How a step will be cut into substeps: a pure function of the state before it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct SubstepPlan {
    /// Substeps to run.
    pub substeps: u32,
    /// Speed every particle is clamped to, m/s, when even the cap on substeps cannot
    /// keep the fastest one within the CFL limit.
    pub speed_limit: Option<f32>,
}

impl World {
    /// Advances the scene by one step (`time.dt`, in `time.substeps` substeps, or more
    /// when the CFL limit `time.max_cfl` asks for them) and returns its diagnostics.
    pub fn step(&mut self) -> &StepDiagnostics {
        let start = self.clock.now();
        if !self.is_empty()
            && self
                .sleep
                .as_ref()
                .is_some_and(|s| s.count() as usize == self.len())
        {
            return self.step_asleep(start);
        }
        let mut times = StageTimes::default();
        let mut iterations = 0;
        let plan = self.plan_substeps();
        // Only the substep length changes; every stage reads it from `derived`.
        self.derived.dt = self.params.time.dt / plan.substeps as f32;
        let mut clamped = [0; 2];
        for s in 0..plan.substeps {
            let last = s + 1 == plan.substeps;
            iterations =
                iterations.max(self.substep(last, plan.speed_limit, &mut clamped, &mut times));
        }
        self.time += self.params.time.dt as f64;
        let t = self.clock.now();
        self.update_sleep();
        let volume = self.grid.filled_volume(self.params.fluid.spacing);
        self.last = self.statistics(iterations, times);
        self.last.volume = volume;
        self.last.substeps = plan.substeps;
        [self.last.clamped, self.last.limited] = clamped;
        self.last.speed_limit = plan.speed_limit.unwrap_or(0.0);
        self.last.stages.commit += self.clock.now() - t;
        self.last.step_time = self.clock.now() - start;
        self.step += 1;
        &self.last
    }

    /// A step of a world whose water all sleeps: nothing moves and nothing can touch it
    /// (only a change of the pump wakes it), so only the clock advances; the diagnostics
    /// are the last step's, at this step.
    fn step_asleep(&mut self, start: std::time::Duration) -> &StepDiagnostics {
        self.time += self.params.time.dt as f64;
        self.last.step = self.step;
        self.last.time = self.time;
        self.last.iterations = 0;
        self.last.substeps = 0;
        self.last.neighbour_pairs = 0;
        self.last.stages = StageTimes::default();
        self.last.step_time = self.clock.now() - start;
        self.step += 1;
        &self.last
    }

    /// [`StepDiagnostics::fall_speed`]: what a fall across the basin and the pump's top
    /// speed can give water, and at least a kernel radius a step.
    fn fall_speed(&self) -> f32 {
        let b = &self.params.basin;
        let across = (Vec3A::from(b.max) - Vec3A::from(b.min)).length();
        let pump = self.pump_top_speed().unwrap_or(0.0);
        (2.0 * self.derived.gravity.length() * across + pump * pump)
            .sqrt()
            .max(self.derived.kernels.h / self.params.time.dt)
    }

    /// The fastest the pump can send water out of the faucet, m/s (`None`: no faucet).
    fn pump_top_speed(&self) -> Option<f32> {
        self.derived
            .faucet
            .map(|_| self.pump.speed + self.pump.jitter)
    }

    /// The substeps the next step takes: `max(substeps, ⌈v·dt / (max_cfl·h)⌉)`, capped at
    /// `max_substeps`, with a speed limit beyond the cap. `v` bounds what a particle can
    /// reach during the step: the fastest particle now (the last step's statistics, so
    /// this costs nothing), the pump's top speed, and what gravity adds in `dt`.
    pub(super) fn plan_substeps(&self) -> SubstepPlan {
        let t = &self.params.time;
        let fixed = SubstepPlan {
            substeps: t.substeps,
            speed_limit: None,
        };
        if t.max_cfl <= 0.0 {
            return fixed;
        }
        let mut v = self.last.max_speed;
        if let Some(pump) = self.pump_top_speed() {
            v = v.max(pump);
        }
        v += self.derived.gravity.length() * t.dt;
        let reach = t.max_cfl * self.derived.kernels.h;
        let cap = t.substep_cap();
        let need = v * t.dt / reach;
        if !need.is_finite() || need > cap as f32 {
            return SubstepPlan {
                substeps: cap,
                speed_limit: Some(reach * cap as f32 / t.dt),
            };
        }
        SubstepPlan {
            substeps: (need.ceil() as u32).max(t.substeps),
            speed_limit: None,
        }
    }

    /// One solver substep; returns the constraint iterations it ran.
    fn substep(
        &mut self,
        last: bool,
        speed_limit: Option<f32>,
        clamped: &mut [u32; 2],
        times: &mut StageTimes,
    ) -> u32 {
        let clock = self.clock.clone();
        let mut lap = clock.now();
        let mut mark = |slot: &mut std::time::Duration| {
            let now = clock.now();
            *slot += now - lap;
            lap = now;
        };

        self.predict();
        if let Some(limit) = speed_limit {
            clamped[0] += self.limit_speed(limit);
        }
        mark(&mut times.predict);
        self.find_neighbours();
        mark(&mut times.neighbours);
        let iterations = self.solve_density();
        if self.params.time.max_cfl > 0.0 {
            clamped[1] += self.limit_displacement();
        }
        mark(&mut times.solve);
        self.update_velocities(last);
        mark(&mut times.velocity);
        // The effects act every substep over it, or in the last one over the whole step.
        let effect_dt = match self.params.time.effects {
            EffectRate::Substep => Some(self.derived.dt),
            EffectRate::Step if last => Some(self.params.time.dt),
            EffectRate::Step => None,
        };
        let (vorticity, viscosity) = (self.params.vorticity.enabled, self.params.viscosity.enabled);
        match (effect_dt, vorticity, viscosity) {
            (Some(dt), true, true) => {
                self.apply_vorticity::<true>(dt);
                mark(&mut times.vorticity);
            }
            (Some(dt), true, false) => {
                self.apply_vorticity::<false>(dt);
                mark(&mut times.vorticity);
            }
            (Some(dt), false, true) => {
                self.apply_viscosity(dt);
                mark(&mut times.viscosity);
            }
            _ => {}
        }
        if !viscosity && last {
            self.measure_density();
        }
        self.commit();
        mark(&mut times.commit);
        iterations
    }

    /// Scales every predicted velocity faster than `limit` down to it and re-predicts
    /// that particle's position; returns how many were clamped. Runs only in a step the
    /// CFL cap cannot hold, so a scene within its limits never pays for it.
    fn limit_speed(&mut self, limit: f32) -> u32 {
        let d = self.derived;
        let p = &mut self.particles;
        self.scratch
            .pred
            .par_iter_mut()
            .zip(p.vel.par_iter_mut())
            .zip(p.pos.par_iter())
            .with_min_len(BLOCK)
            .map(|((pred, v), &x)| {
                let speed = v.length();
                // A NaN speed compares as not `Less`/`Equal`, so it is caught too.
                if !matches!(
                    speed.partial_cmp(&limit),
                    Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
                ) {
                    *v = if speed.is_finite() {
                        *v * (limit / speed)
                    } else {
                        Vec3A::ZERO
                    };
                    *pred = d.basin.clamp(x + d.dt * *v);
                    1u32
                } else {
                    0
                }
            })
            .sum()
    }

    /// Cuts any substep displacement `x* − x` longer than one kernel radius back to `h`;
    /// returns how many were cut. PBF's correction linearises the constraint within the
    /// kernel's reach: a longer one (a clump of particles on one point, a start at twice
    /// the rest density) is outside it and would turn stored compression into speeds of
    /// h per substep and more. Both ends are inside the basin, so the cut end is too.
    /// Part of the CFL limit: off (and free) with `time.max_cfl = 0`.
    fn limit_displacement(&mut self) -> u32 {
        let h = self.derived.kernels.h;
        self.scratch
            .pred
            .par_iter_mut()
            .zip(self.particles.pos.par_iter())
            .with_min_len(BLOCK)
            .map(|(pred, &x)| {
                let d = *pred - x;
                let len2 = d.length_squared();
                if len2 > h * h {
                    *pred = x + d * (h / len2.sqrt());
                    1u32
                } else {
                    0
                }
            })
            .sum()
    }

    /// Explicit Euler: gravity (or the pump inside the faucet), `x* = x + dt·v`, and the
    /// walls. A sleeping particle stays where it is, at rest. A stopped pump (no speed,
    /// no jitter) drives nothing: the water over it is pool water. (Held at 0 m/s, it
    /// stood still against gravity inside the pool it was part of, and a pool with its
    /// pump off never came to rest: docs/SOLVER.md, "Sleeping water".)
    fn predict(&mut self) {
        let d = self.derived;
        let (seed, step, pump) = (self.params.seed, self.step, self.pump);
        let faucet = d.faucet.filter(|_| pump.speed + pump.jitter > 0.0);
        let sleeping = self.sleep.as_ref().map(Sleep::view);
        let p = &mut self.particles;
        self.scratch
            .pred
            .par_iter_mut()
            .zip(p.vel.par_iter_mut())
            .zip(p.pos.par_iter().zip(p.id.par_iter()))
            .enumerate()
            .with_min_len(BLOCK)
            .for_each(|(i, ((pred, v), (&x, &id)))| {
                if asleep(sleeping, i) {
                    *pred = x;
                    return;
                }
                let mut vel = *v + d.dt * d.gravity;
                if let Some(f) = faucet
                    && f.contains(x)
                {
                    let speed = pump.speed + pump.jitter * unit_random(seed, step, id);
                    vel = Vec3A::new(0.0, 0.0, speed);
                }
                *v = vel;
                *pred = d.basin.clamp(x + d.dt * vel);
            });
    }

    /// Sorts the particles by cell, reorders every array to match, and lists neighbours
    /// (none for a sleeper: it is not solved).
    fn find_neighbours(&mut self) {
        let perm = self.grid.sort(&self.scratch.pred);
        let p = &mut self.particles;
        let s = &mut self.scratch;
        gather(perm, &p.pos, &mut s.pred_next);
        std::mem::swap(&mut p.pos, &mut s.pred_next);
        gather(perm, &s.pred, &mut s.pred_next);
        std::mem::swap(&mut s.pred, &mut s.pred_next);
        gather(perm, &p.vel, &mut s.vel_next);
        std::mem::swap(&mut p.vel, &mut s.vel_next);
        gather(perm, &p.id, &mut s.id_next);
        std::mem::swap(&mut p.id, &mut s.id_next);
        match &mut self.sleep {
            Some(sleep) => {
                sleep.reorder(perm, &mut s.density);
                let view = sleep.view();
                self.grid
                    .build_neighbours_skipping(&s.pred, self.derived.path, |i| view.at(i));
            }
            None => self.grid.build_neighbours_with(&s.pred, self.derived.path),
        }
    }

    /// The density constraint, iterated; returns how many iterations ran.
    ///
    /// `s_corr` joins the first iteration's correction only: added on every iteration it
    /// would be applied once per iteration, so the answer would depend on what the
    /// solve cost (docs/PHYSICS.md, "A fixed point").
    ///
    /// The first correction takes half a Jacobi step. A Jacobi step over-corrects the
    /// stiffest mode (neighbours pushed in opposite directions) by up to a factor of
    /// `1 − ωμ ≈ −1`; after an odd number of full steps that overshoot survives into the
    /// velocities, and with one iteration it grew without bound (a resting column
    /// boiled to 15 kJ). A half step damps exactly that mode, so every iteration count,
    /// and a solve stopped early by `target_error`, is stable (docs/PHYSICS.md, "One
    /// kernel").
    ///
    /// With `solver.over_relaxation` ω > 1 every second correction takes an ω step and
    /// every other one a half step: alone, an ω step would amplify the modes above `2/ω`,
    /// and the pair `(1 − μ/2)(1 − ωμ)` stays within ±1 over the whole spectrum while it
    /// shrinks the smooth modes, which carry the water's weight, faster than a half and a
    /// full step (docs/SOLVER.md, "Over-relaxed steps"). Only a cap of at least
    /// [`OVER_RELAXED_CAP`] takes them: a solve that a cap of 2 stops after the first pair
    /// leaves deep water compressed with the pair's overshoot, and it churns.
    fn solve_density(&mut self) -> u32 {
        let cap = self.params.solver.iterations;
        let target = self.params.solver.target_error;
        let omega = if cap >= OVER_RELAXED_CAP {
            self.params.solver.over_relaxation
        } else {
            1.0
        };
        let mut done = 0;
        while done < cap {
            let tensile = done == 0 && self.params.tensile.enabled;
            self.compute_lambda();
            done += 1;
            if let Some(target) = target
                && mean_error(&self.scratch.density, self.params.fluid.rest_density) <= target
            {
                break;
            }
            // The first correction of a substep takes half a step, and with
            // over-relaxation so does every one before an ω step (see above).
            let step = if done % 2 == 1 && (done == 1 || omega > 1.0) {
                0.5
            } else {
                omega
            };
            if tensile {
                self.apply_corrections::<true>(step);
            } else {
                self.apply_corrections::<false>(step);
            }
        }
        done
    }

    /// Whether the lanes' correction can run: it has `s_corr` with exponent 4 only.
    fn correction_lanes(&self) -> bool {
        !self.params.tensile.enabled || self.params.tensile.n == 4
    }

    /// The kernel and `s_corr` constants of the position correction.
    ///
    /// `s_corr` keeps the paper's form and `k`, measured from the rest spacing `s` (it
    /// pushes apart pairs closer than the lattice's, and leaves a lattice at rest, or a
    /// falling block, alone: unshifted, it peeled a free surface off at 7 m/s²), and acts
    /// as an artificial pressure, not as a displacement: it is scaled by `(dt/dt_ref)² (h/h_ref)²`
    /// ([`S_CORR_REFERENCE_DT`], [`S_CORR_REFERENCE_H`]), so that its acceleration does
    /// not grow as the substep shrinks, and its strain does not grow as the spacing
    /// shrinks (unscaled, it drove a spacing-0.02 box to 30 ρ0). At the reference
    /// substep and kernel radius it is the paper's term.
    fn correction(&self) -> simd::Correction {
        let d = self.derived;
        let k = d.kernels;
        let te = &self.params.tensile;
        // s_corr = −k (W(r)/W(Δq))ⁿ = −k ((h² − r²)³ / (h² − Δq²)³)ⁿ
        let dq2 = (te.delta_q * k.h).powi(2);
        let scale = (d.dt / S_CORR_REFERENCE_DT).powi(2) * (k.h / S_CORR_REFERENCE_H).powi(2);
        let inv_q_dq = 1.0 / (k.h2 - dq2).powi(3);
        let s2 = self.params.fluid.spacing.powi(2);
        let t_rest = simd::pow_n(((k.h2 - s2).max(0.0)).powi(3) * inv_q_dq, te.n);
        simd::Correction {
            h: k.h,
            h2: k.h2,
            k: te.k * scale,
            inv_q_dq,
            t_rest,
        }
    }

    /// `ρ_i`, `C_i` and `λ_i = −C_i / (Σ_k |∇_k C_i|² + ε)` for every particle, walls
    /// included: they add `ρ0 ψ B(x_i)` to the density and `ψ ∇B(x_i)` to `∇_i C_i`
    /// (see [`Walls`](super::Walls)). The constraint pushes apart only, `C = max(ρ/ρ0 −
    /// 1, 0)`, so a free surface is at its fixed point; `ε` is `solver.relaxation` times
    /// the rest lattice's `Σ|∇C|²`, so it means the same at every spacing.
    fn compute_lambda(&mut self) {
        match self.derived.path {
            #[cfg(target_arch = "x86_64")]
            Path::Avx512(cpu) => self.lambda_pass(cpu),
            #[cfg(target_arch = "x86_64")]
            Path::Avx2(cpu) => self.lambda_pass(cpu),
            _ => self.lambda_pass(simd::Portable),
        }
    }

    /// [`World::compute_lambda`] with the sums of one path.
    fn lambda_pass<S: Sums>(&mut self, sums: S) {
        let d = self.derived;
        let k = d.kernels;
        let rho0 = self.params.fluid.rest_density;
        let eps = self.params.solver.relaxation * d.rest_grad2;
        // The kernels' constants are factored out of the sums (see `LambdaSums`).
        let grad_scale = d.volume * k.spiky_grad_coefficient();
        let walls = d.walls;
        let sleeping = self.sleep.as_ref().map(Sleep::view);
        let s = &mut self.scratch;
        let pred = &s.pred;
        let items = s
            .lambda
            .par_chunks_mut(TASK)
            .zip(s.density.par_chunks_mut(TASK))
            .zip(s.wall_grad.par_chunks_mut(TASK));
        per_task(
            self.grid.blocks(),
            items,
            |first, block, at, ((lambda, density), wall_grad)| {
                for (n, ((lambda, density), wall_grad)) in
                    lambda.iter_mut().zip(density).zip(wall_grad).enumerate()
                {
                    let i = first + n;
                    if asleep(sleeping, i) {
                        // Asleep: matter an awake particle that touches it pushes
                        // off with its own multiplier, as off the walls, in the one
                        // step before its island wakes; its density held.
                        *lambda = 0.0;
                        continue;
                    }
                    let x = pred[i];
                    let sums = sums.lambda(pred, i, block.of(at + n), k.h, k.h2);
                    let mut rho = d.fluid_density(sums.w);
                    let mut grad_i = grad_scale * sums.grad;
                    *wall_grad = Vec3A::ZERO;
                    if walls.near(x) {
                        let wall = walls.sample(x);
                        rho += rho0 * wall.density;
                        grad_i += wall.grad;
                        *wall_grad = wall.grad;
                    }
                    let c = (rho / rho0 - 1.0).max(0.0);
                    let grad2 = grad_scale * grad_scale * sums.grad2 + grad_i.length_squared();
                    *lambda = -c / (grad2 + eps);
                    *density = rho;
                }
            },
        );
    }

    /// `Δp_i = (m/ρ0) Σ_j (λ_i + λ_j + s_corr) ∇W_spiky + λ_i ψ ∇B(x_i)` (the walls push
    /// with the particle's own multiplier: they have no constraint of their own), stopped
    /// at the walls.
    fn apply_corrections<const TENSILE: bool>(&mut self, step: f32) {
        match self.derived.path {
            #[cfg(target_arch = "x86_64")]
            Path::Avx512(cpu) if self.correction_lanes() => {
                self.correction_pass::<TENSILE, _>(cpu, step)
            }
            #[cfg(target_arch = "x86_64")]
            Path::Avx2(cpu) if self.correction_lanes() => {
                self.correction_pass::<TENSILE, _>(cpu, step)
            }
            _ => self.correction_pass::<TENSILE, _>(simd::Portable, step),
        }
    }

    /// [`World::apply_corrections`] with the sums of one path.
    fn correction_pass<const TENSILE: bool, S: Sums>(&mut self, sums: S, step: f32) {
        let d = self.derived;
        let corr = self.correction();
        let n = self.params.tensile.n;
        let scale = step * d.volume * d.kernels.spiky_grad_coefficient();
        let sleeping = self.sleep.as_ref().map(Sleep::view);
        let s = &mut self.scratch;
        let (pred, lambda, wall_grad) = (&s.pred, &s.lambda, &s.wall_grad);
        per_particle(self.grid.blocks(), &mut s.pred_next, |i, nbrs, out| {
            if asleep(sleeping, i) {
                *out = pred[i];
                return;
            }
            let dp = sums.correction::<TENSILE>(pred, lambda, i, nbrs, &corr, n);
            *out = d
                .basin
                .clamp(pred[i] + scale * dp + step * lambda[i] * wall_grad[i]);
        });
        std::mem::swap(&mut s.pred, &mut s.pred_next);
    }

    /// XSPH's `c` with the kernel's constants, for a pull that covers `dt` (a substep, or
    /// the whole step with `time.effects = "step"`): `c · (dt/dt_ref) · V · poly6`.
    /// Applied once a substep unscaled, it damped twice as much per second at twice the
    /// substeps (a viscosity that grew as the substep shrank); scaled by the time it
    /// covers over [`XSPH_REFERENCE_DT`] it damps at a rate per second, and at the
    /// reference substep it is the paper's `c`.
    fn xsph_coefficient(&self, dt: f32) -> f32 {
        let d = self.derived;
        let scale = dt / XSPH_REFERENCE_DT;
        self.params.viscosity.c * scale * d.volume * d.kernels.poly6_coefficient()
    }

    /// `v = (x* − x)/dt`, with the bounce off any wall a particle touches, computed as
    /// `v + (x* − (x + dt·v))/dt` from the predicted velocity `v`: the same in exact
    /// arithmetic, but the velocity is carried, not recovered from positions. Recovered,
    /// it was rounded to what `x*` resolves in f32 (1e-7 m / dt: 3e-5 m/s at 1–2 m from
    /// the origin and 1/240 s, 2e-4 m/s at 9 m), so XSPH's change to slow water was lost.
    ///
    /// In the step's `last` substep, then the walls' friction over the whole step, where
    /// the scene has it ([`WallFriction`](super::WallFriction)): a rate, like the effects
    /// once a step, and a slow one (docs/PHYSICS.md, "Wall friction"), so once a step
    /// costs a substep's share of it and changes nothing the dam break shows.
    fn update_velocities(&mut self, last: bool) {
        let d = self.derived;
        let dt = self.params.time.dt;
        match d.friction {
            Some(friction) if last => self.velocity_pass(|v, x| friction.apply(&d.basin, x, v, dt)),
            _ => self.velocity_pass(|v, _| v),
        }
    }

    /// [`World::update_velocities`] with `then(v, x*)` applied to each new velocity.
    fn velocity_pass(&mut self, then: impl Fn(Vec3A, Vec3A) -> Vec3A + Sync) {
        let d = self.derived;
        let inv_dt = 1.0 / d.dt;
        let p = &mut self.particles;
        p.vel
            .par_iter_mut()
            .zip(self.scratch.pred.par_iter().zip(p.pos.par_iter()))
            .with_min_len(BLOCK)
            .for_each(|(v, (&pred, &x))| {
                let moved = x + d.dt * *v;
                *v = then(d.basin.reflect(pred, *v + (pred - moved) * inv_dt), pred);
            });
    }

    /// Vorticity confinement: `ω_i`, then `v_i += dt ε (N × ω_i)`. With `XSPH`, the first
    /// pass also takes the XSPH sums and the density at the final positions (as
    /// [`World::apply_viscosity`] would, from the same velocities), and the second applies
    /// both effects: `v_i += c Σ_j V (v_j − v_i) W_ij + dt ε (N × ω_i)`.
    fn apply_vorticity<const XSPH: bool>(&mut self, dt: f32) {
        match self.derived.path {
            #[cfg(target_arch = "x86_64")]
            Path::Avx512(cpu) => self.vorticity_pass::<XSPH, _>(cpu, dt),
            #[cfg(target_arch = "x86_64")]
            Path::Avx2(cpu) => self.vorticity_pass::<XSPH, _>(cpu, dt),
            _ => self.vorticity_pass::<XSPH, _>(simd::Portable, dt),
        }
    }

    /// [`World::apply_vorticity`] with the sums of one path.
    fn vorticity_pass<const XSPH: bool, S: Sums>(&mut self, sums: S, dt: f32) {
        let d = self.derived;
        let k = d.kernels;
        let eps = self.params.vorticity.epsilon;
        let scale = d.volume * k.spiky_grad_coefficient();
        let c = self.xsph_coefficient(dt);
        let (rho0, walls) = (self.params.fluid.rest_density, d.walls);
        let sleeping = self.sleep.as_ref().map(Sleep::view);
        let s = &mut self.scratch;
        let blocks = self.grid.blocks();
        let (pred, vel) = (&s.pred, &self.particles.vel);
        let items = s
            .omega
            .par_chunks_mut(TASK)
            .zip(s.omega_len.par_chunks_mut(TASK))
            .zip(
                s.xsph
                    .par_chunks_mut(TASK)
                    .zip(s.density.par_chunks_mut(TASK)),
            );
        per_task(
            blocks,
            items,
            |first, block, at, ((omega, len), (dv, rho))| {
                for n in 0..omega.len() {
                    let (i, nbrs) = (first + n, block.of(at + n));
                    if asleep(sleeping, i) {
                        // Asleep: no curl, no change, its density held.
                        (omega[n], len[n]) = (Vec3A::ZERO, 0.0);
                        if XSPH {
                            dv[n] = Vec3A::ZERO;
                        }
                        continue;
                    }
                    let sums = sums.curl::<XSPH>(pred, vel, i, nbrs, k.h, k.h2);
                    omega[n] = scale * sums.omega;
                    len[n] = omega[n].length();
                    if XSPH {
                        dv[n] = c * sums.dv;
                        rho[n] = d.fluid_density(sums.w) + rho0 * walls.density(pred[i]);
                    }
                }
            },
        );
        let (omega, omega_len, xsph) = (&s.omega, &s.omega_len, &s.xsph);
        per_particle(blocks, &mut s.vel_next, |i, nbrs, v| {
            if asleep(sleeping, i) {
                *v = Vec3A::ZERO;
                return;
            }
            let sum = sums.eta(pred, omega_len, i, nbrs, k.h, k.h2);
            let mut vi = vel[i];
            if XSPH {
                vi += xsph[i];
            }
            *v = vi + dt * vorticity::confinement(eps, scale * sum, omega[i]);
        });
        std::mem::swap(&mut self.particles.vel, &mut s.vel_next);
    }

    /// XSPH viscosity, fused with the density measurement at the final positions:
    /// `v_i += c Σ_j V (v_j − v_i) W_ij` (poly6), `ρ_i = m (W(0) + Σ_j W_ij)` (spiky).
    fn apply_viscosity(&mut self, dt: f32) {
        match self.derived.path {
            #[cfg(target_arch = "x86_64")]
            Path::Avx512(cpu) => self.viscosity_pass(cpu, dt),
            #[cfg(target_arch = "x86_64")]
            Path::Avx2(cpu) => self.viscosity_pass(cpu, dt),
            _ => self.viscosity_pass(simd::Portable, dt),
        }
    }

    /// [`World::apply_viscosity`] with the sums of one path.
    fn viscosity_pass<S: Sums>(&mut self, sums: S, dt: f32) {
        let d = self.derived;
        let k = d.kernels;
        let c = self.xsph_coefficient(dt);
        let (rho0, walls) = (self.params.fluid.rest_density, d.walls);
        let sleeping = self.sleep.as_ref().map(Sleep::view);
        let s = &mut self.scratch;
        let (pred, vel) = (&s.pred, &self.particles.vel);
        per_particle2(
            self.grid.blocks(),
            &mut s.vel_next,
            &mut s.density,
            |i, nbrs, v, rho| {
                if asleep(sleeping, i) {
                    *v = Vec3A::ZERO;
                    return;
                }
                let (dv, w) = sums.xsph(pred, vel, i, nbrs, k.h, k.h2);
                *v = vel[i] + c * dv;
                *rho = d.fluid_density(w) + rho0 * walls.density(pred[i]);
            },
        );
        std::mem::swap(&mut self.particles.vel, &mut s.vel_next);
    }

    /// Densities at the final positions, for the diagnostics and the frame.
    fn measure_density(&mut self) {
        let d = self.derived;
        let s = &mut self.scratch;
        let pred = &s.pred;
        let rho0 = self.params.fluid.rest_density;
        let sleeping = self.sleep.as_ref().map(Sleep::view);
        per_particle(self.grid.blocks(), &mut s.density, |i, nbrs, rho| {
            if asleep(sleeping, i) {
                return;
            }
            *rho = density_at(&d.kernels, d.mass, pred, i, nbrs) + rho0 * d.walls.density(pred[i]);
        });
    }

    /// `x = x*`.
    fn commit(&mut self) {
        std::mem::swap(&mut self.particles.pos, &mut self.scratch.pred);
    }

    /// Densities of the initial state, so that the diagnostics before the first step
    /// (and a frame of step 0) say something true.
    pub(super) fn measure_initial_density(&mut self) {
        self.scratch.pred.copy_from_slice(&self.particles.pos);
        self.find_neighbours();
        self.measure_density();
        self.last = self.statistics(0, StageTimes::default());
        self.last.volume = self.grid.filled_volume(self.params.fluid.spacing);
    }

    fn statistics(&self, iterations: u32, stages: StageTimes) -> StepDiagnostics {
        let rho0 = self.params.fluid.rest_density;
        let density = &self.scratch.density;
        let n = density.len();
        let (mut sum_rho, mut max_rho, mut sum_err, mut max_err) = (0.0f64, 0.0f32, 0.0f64, 0.0f32);
        let mut sum_signed = 0.0f64;
        for &rho in density {
            sum_rho += rho as f64;
            sum_signed += (rho / rho0 - 1.0) as f64;
            max_rho = max_rho.max(rho);
            let e = (rho / rho0 - 1.0).max(0.0);
            sum_err += e as f64;
            max_err = max_err.max(e);
        }
        let (mut v2_sum, mut v2_max) = (0.0f64, 0.0f32);
        for v in &self.particles.vel {
            let v2 = v.length_squared();
            v2_sum += v2 as f64;
            v2_max = v2_max.max(v2);
        }
        let mean = |sum: f64| if n == 0 { 0.0 } else { (sum / n as f64) as f32 };
        StepDiagnostics {
            step: self.step,
            time: self.time,
            particles: n as u32,
            rest_density: rho0,
            mean_density: mean(sum_rho),
            max_density: max_rho,
            mean_error: 100.0 * mean(sum_err),
            max_error: 100.0 * max_err,
            iterations,
            max_speed: v2_max.sqrt(),
            kinetic_energy: 0.5 * self.derived.mass as f64 * v2_sum,
            pump_speed: if self.derived.faucet.is_some() {
                self.pump.speed
            } else {
                0.0
            },
            neighbour_pairs: self.grid.blocks().iter().map(|b| b.pairs() as u64).sum(),
            substeps: 0,
            clamped: 0,
            limited: 0,
            speed_limit: 0.0,
            fall_speed: self.fall_speed(),
            signed_error: 100.0 * mean(sum_signed),
            volume: 0.0,
            asleep: self.sleep.as_ref().map_or(0, Sleep::count),
            stages,
            step_time: Default::default(),
        }
    }
}

/// `ρ_i = m (W(0) + Σ_j W(x_i − x_j))` with the constraint's spiky kernel, the fluid's
/// part of the density (the walls add theirs).
#[inline(always)]
pub(super) fn density_at(
    k: &super::Kernels,
    mass: f32,
    pos: &[Vec3A],
    i: usize,
    nbrs: &[u32],
) -> f32 {
    let xi = pos[i];
    let mut w = k.spiky(0.0);
    for &j in nbrs {
        w += k.spiky((xi - pos[j as usize]).length_squared());
    }
    mass * w
}

/// Mean compression error of `density`, %.
fn mean_error(density: &[f32], rho0: f32) -> f32 {
    if density.is_empty() {
        return 0.0;
    }
    let sum: f64 = density
        .iter()
        .map(|&rho| (rho / rho0 - 1.0).max(0.0) as f64)
        .sum();
    (100.0 * sum / density.len() as f64) as f32
}

/// `out[k] = src[perm[k]]`.
pub(super) fn gather<T: Copy + Send + Sync>(perm: &[u32], src: &[T], out: &mut [T]) {
    out.par_iter_mut()
        .zip(perm.par_iter())
        .with_min_len(4096)
        .for_each(|(o, &p)| *o = src[p as usize]);
}

#[cfg(test)]
mod xsph_tests {
    use super::super::World;
    use super::super::params::{Block, EffectRate, SceneParams};

    /// How much of a shear wave `v_x = A sin(2π z / 1 m)` across a 1 m block of water (no
    /// gravity, no walls within reach, only XSPH and the constraint) is left after
    /// `seconds`, at `substeps` per 1/60 s step, XSPH coefficient `c` and `amplitude` `A`.
    fn shear_left(substeps: u32, c: f32, seconds: f32, amplitude: f32) -> f64 {
        shear_left_at(EffectRate::Substep, substeps, c, seconds, amplitude)
    }

    /// [`shear_left`] with XSPH acting at `rate`.
    fn shear_left_at(rate: EffectRate, substeps: u32, c: f32, seconds: f32, amplitude: f32) -> f64 {
        let mut s = SceneParams {
            gravity: [0.0; 3],
            ..SceneParams::default()
        };
        s.basin.min = [0.0; 3];
        s.basin.max = [3.0; 3];
        s.fluid.blocks = vec![Block {
            min: [1.0; 3],
            max: [2.0; 3],
        }];
        s.time.substeps = substeps;
        s.time.effects = rate;
        s.vorticity.enabled = false;
        s.tensile.enabled = false;
        s.viscosity.c = c;
        let mut w = World::new(s).unwrap();
        let k = std::f32::consts::TAU;
        let mode = |w: &World| {
            let p = w.particles();
            let sum: f64 = p
                .pos
                .iter()
                .zip(&p.vel)
                .map(|(x, v)| (v.x * (k * (x.z - 1.0)).sin()) as f64)
                .sum();
            2.0 * sum / p.len() as f64
        };
        for (x, v) in w.particles.pos.iter().zip(w.particles.vel.iter_mut()) {
            v.x = amplitude * (k * (x.z - 1.0)).sin();
        }
        let start = mode(&w);
        for _ in 0..(seconds * 60.0).round() as u32 {
            w.step();
        }
        mode(&w) / start
    }

    /// A viscosity damps a shear wave at a rate per second, not per substep: halving the
    /// substep must not double the damping (it did, when `c` applied per substep).
    #[test]
    fn xsph_damps_per_second_whatever_the_substep() {
        let undamped = shear_left(4, 0.0, 0.5, 0.2);
        let damped: Vec<f64> = [2, 4, 8]
            .map(|n| 1.0 - shear_left(n, 0.05, 0.5, 0.2))
            .into();
        eprintln!("shear damped in 0.5 s at 2, 4, 8 substeps: {damped:?}; without XSPH {undamped}");
        // XSPH does the damping (without it the wave keeps nearly all of itself) ...
        assert!(undamped > 0.97, "without XSPH {undamped}");
        assert!(damped[1] > 0.1, "damped by {damped:?}");
        // ... and damps as much per second at every substep.
        for d in &damped {
            assert!((d / damped[1] - 1.0).abs() < 0.1, "damped by {damped:?}");
        }
    }

    /// Once a step over the whole step, XSPH damps as much per second as every substep
    /// over each (`time.effects = "step"`): the same rate, applied less often.
    #[test]
    fn xsph_once_a_step_damps_as_much_per_second() {
        let every = 1.0 - shear_left_at(EffectRate::Substep, 4, 0.05, 0.5, 0.2);
        let once = 1.0 - shear_left_at(EffectRate::Step, 4, 0.05, 0.5, 0.2);
        eprintln!("shear damped in 0.5 s: {once} once a step, {every} every substep");
        assert!(every > 0.1, "damped by {every}");
        assert!(
            (once / every - 1.0).abs() < 0.05,
            "damped by {once} once a step, {every} every substep"
        );
    }

    /// XSPH is linear in the velocities, so it damps a slow wave by the same share as a
    /// fast one. It did not while velocities were recovered from f32 positions, which
    /// resolve 1e-7 m: a 0.01 m/s wave stopped decaying after five steps at 8 substeps.
    #[test]
    fn xsph_damps_a_slow_wave_as_much_as_a_fast_one() {
        let fast = 1.0 - shear_left(8, 0.05, 0.5, 0.2);
        let slow = 1.0 - shear_left(8, 0.05, 0.5, 0.01);
        assert!(
            (slow / fast - 1.0).abs() < 0.05,
            "damped by {slow} at 0.01 m/s, {fast} at 0.2 m/s"
        );
    }
}

#[cfg(test)]
mod pump_tests {
    use std::collections::BTreeMap;

    use super::super::World;

    /// Each faucet particle's speed as `predict` sets it, by particle id.
    fn faucet_speeds(w: &mut World) -> BTreeMap<u32, f32> {
        let faucet = w.derived.faucet.expect("the jet scene has a faucet");
        w.predict();
        let p = &w.particles;
        p.pos
            .iter()
            .zip(&p.vel)
            .zip(&p.id)
            .filter(|((x, _), _)| faucet.contains(**x))
            .map(|((_, v), &id)| (id, v.z))
            .collect()
    }

    /// The pump's jitter is one draw a particle a step: every substep of a step gives a
    /// faucet particle the same speed, so the forcing is the same at any substep count
    /// (it was drawn every substep until 2026-12-18), and the next step draws again.
    #[test]
    fn the_pumps_jitter_is_drawn_once_a_step() {
        let mut scene = crate::physics::jet_scene(6.0);
        scene.fountain.jitter = 5.0;
        let mut w = World::new(scene).unwrap();
        let first = faucet_speeds(&mut w);
        assert!(first.len() >= 10, "{} particles in the faucet", first.len());
        assert!(first.values().all(|v| (6.0..11.0).contains(v)), "{first:?}");
        // The step's first substep, then the second's prediction: the same draws for
        // every particle still in the faucet.
        w.substep(false, None, &mut [0; 2], &mut super::StageTimes::default());
        let (same, redrawn) = compare(&first, &faucet_speeds(&mut w));
        assert!(same >= 10 && redrawn == 0, "{same} kept, {redrawn} redrawn");
        // The next step draws again.
        w.step();
        let (same, redrawn) = compare(&first, &faucet_speeds(&mut w));
        assert!(
            same == 0 && redrawn >= 5,
            "{same} kept, {redrawn} redrawn a step later"
        );
    }

    /// How many of the particles in both `a` and `b` have the same speed in both, and
    /// how many not.
    fn compare(a: &BTreeMap<u32, f32>, b: &BTreeMap<u32, f32>) -> (usize, usize) {
        let both: Vec<bool> = b
            .iter()
            .filter_map(|(id, v)| a.get(id).map(|u| u == v))
            .collect();
        let same = both.iter().filter(|&&s| s).count();
        (same, both.len() - same)
    }
}
