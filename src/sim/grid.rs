//! Neighbour search on a uniform grid of cell size `h`.
//!
//! Particles are sorted by cell with a counting sort (stable, so the order is a pure
//! function of the positions), the particle arrays are then permuted into that order
//! for cache locality, and each particle's neighbours within `h` are listed once per
//! substep from its own and the 26 adjacent cells. With the cell index x-fastest, the
//! 27 cells are 9 contiguous runs of the sorted arrays.
//!
//! The lists live in fixed-size [`NeighbourBlock`]s of [`BLOCK`] particles, filled in
//! parallel; a block's buffers are kept across substeps, so the steady state allocates
//! nothing. Because the block size does not depend on the thread count, neither does
//! anything computed from the lists.

use glam::Vec3A;
use rayon::prelude::*;

use super::simd::{self, Path, StagedScan};

/// Particles per neighbour block (the solver's parallel work items are a quarter of one).
pub const BLOCK: usize = 1024;

/// The neighbours of [`BLOCK`] consecutive (cell-ordered) particles.
#[derive(Clone, Debug, Default)]
pub struct NeighbourBlock {
    /// `start[k]..start[k + 1]` indexes `list` for the block's `k`-th particle.
    start: Vec<u32>,
    /// Neighbour indices into the cell-ordered particle arrays (never the particle itself).
    list: Vec<u32>,
    /// The candidates of the cell last scanned (reused by its other particles).
    stage: simd::Stage,
}

impl NeighbourBlock {
    /// Neighbours of the block's `k`-th particle.
    #[inline(always)]
    pub fn of(&self, k: usize) -> &[u32] {
        &self.list[self.start[k] as usize..self.start[k + 1] as usize]
    }

    /// Total neighbour entries in this block.
    pub fn pairs(&self) -> usize {
        self.list.len()
    }

    /// Bytes the block's buffers hold.
    fn buffer_bytes(&self) -> usize {
        4 * (self.start.capacity() + self.list.capacity()) + self.stage.buffer_bytes()
    }
}

/// Maps positions to cells: x-fastest linear indices on a grid of cubes.
///
/// Binning runs in f64 on cells a hair larger than `h`: two particles whose f32 distance
/// test says "within h" must land in adjacent cells, and with f32 binning a pair 0.9999999 h
/// apart across a boundary could land two cells apart.
#[derive(Clone, Copy, Debug)]
struct CellMap {
    origin: [f64; 3],
    inv_cell: f64,
    dims: [u32; 3],
}

/// How much larger than `h` a cell is (relative), to absorb rounding.
const CELL_MARGIN: f64 = 1e-6;

impl CellMap {
    #[inline(always)]
    fn coords(&self, p: Vec3A) -> [u32; 3] {
        // Positions are inside the basin; the clamp also catches the upper planes.
        [0, 1, 2].map(|a| {
            (((p[a] as f64 - self.origin[a]) * self.inv_cell).max(0.0) as u32).min(self.dims[a] - 1)
        })
    }

    #[inline(always)]
    fn index(&self, c: [u32; 3]) -> u32 {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }
}

/// A uniform grid over the basin, its cell sort and the neighbour lists.
#[derive(Clone, Debug)]
pub struct Grid {
    map: CellMap,
    h2: f32,
    /// Cell of each particle, in the input order, then (after `sort`) in cell order.
    keys: Vec<u32>,
    sorted_keys: Vec<u32>,
    /// `cell_start[c]..cell_start[c + 1]`: the sorted particles in cell `c`.
    cell_start: Vec<u32>,
    /// `perm[k]` = input index of the `k`-th particle in cell order.
    perm: Vec<u32>,
    blocks: Vec<NeighbourBlock>,
    /// The sorted positions' x, y and z as three arrays (the lane scans' source):
    /// staging a cell's candidates from them is three slice copies a run.
    columns: simd::Columns,
    /// Particle counts per cube of 2 × 2 × 2 cells (scratch of `filled_volume`).
    cubes: Vec<u32>,
}

impl Grid {
    /// A grid of cells of size `h` covering `[min, max]`.
    pub fn new(min: Vec3A, max: Vec3A, h: f32) -> Self {
        let cell = h as f64 * (1.0 + CELL_MARGIN);
        let dims =
            [0, 1, 2].map(|a| (((max[a] as f64 - min[a] as f64) / cell).ceil() as u32).max(1));
        let cells = dims.iter().map(|&d| d as usize).product::<usize>();
        Self {
            map: CellMap {
                origin: [0, 1, 2].map(|a| min[a] as f64),
                inv_cell: 1.0 / cell,
                dims,
            },
            h2: h * h,
            keys: Vec::new(),
            sorted_keys: Vec::new(),
            cell_start: vec![0; cells + 1],
            perm: Vec::new(),
            blocks: Vec::new(),
            columns: simd::Columns::default(),
            cubes: Vec::new(),
        }
    }

    /// Cells per axis.
    pub fn dims(&self) -> [u32; 3] {
        self.map.dims
    }

    /// Sorts the particles by cell. Returns the permutation: `perm[k]` is the index in
    /// `positions` of the `k`-th particle in cell order.
    pub fn sort(&mut self, positions: &[Vec3A]) -> &[u32] {
        let n = positions.len();
        self.keys.resize(n, 0);
        let map = self.map;
        self.keys
            .par_iter_mut()
            .zip(positions.par_iter())
            .with_min_len(4096)
            .for_each(|(k, &p)| {
                *k = map.index(map.coords(p));
            });

        // Counting sort: counts, exclusive prefix sum, stable scatter.
        let starts = &mut self.cell_start;
        starts.fill(0);
        for &k in self.keys.iter() {
            starts[k as usize + 1] += 1;
        }
        for c in 1..starts.len() {
            starts[c] += starts[c - 1];
        }
        self.perm.resize(n, 0);
        self.sorted_keys.resize(n, 0);
        // Stable scatter: `starts[k]` is cell k's next free slot while we go.
        for (i, &k) in self.keys.iter().enumerate() {
            let slot = &mut starts[k as usize];
            self.perm[*slot as usize] = i as u32;
            self.sorted_keys[*slot as usize] = k;
            *slot += 1;
        }
        // `starts[c]` now holds the end of cell c, i.e. the start of cell c + 1.
        for c in (1..starts.len()).rev() {
            starts[c] = starts[c - 1];
        }
        starts[0] = 0;
        &self.perm
    }

    /// Lists every particle's neighbours within `h`. `sorted` are the positions already
    /// permuted into cell order by the last [`Grid::sort`].
    pub fn build_neighbours(&mut self, sorted: &[Vec3A]) {
        self.build_neighbours_with(sorted, Path::detect());
    }

    /// [`Grid::build_neighbours`] on a chosen implementation. Both give the same lists.
    pub fn build_neighbours_with(&mut self, sorted: &[Vec3A], path: Path) {
        self.build_neighbours_skipping(sorted, path, |_| false);
    }

    /// [`Grid::build_neighbours_with`], with an empty list for every particle `i` (in
    /// cell order) where `skip(i)`; the others' lists still hold those particles.
    pub fn build_neighbours_skipping(
        &mut self,
        sorted: &[Vec3A],
        path: Path,
        skip: impl Fn(usize) -> bool + Sync,
    ) {
        let n = sorted.len();
        let nblocks = n.div_ceil(BLOCK);
        self.blocks.resize_with(nblocks, NeighbourBlock::default);
        let mut blocks = std::mem::take(&mut self.blocks);
        if path != Path::Portable {
            self.columns.fill(sorted);
        }
        let this = &*self;
        blocks
            .par_iter_mut()
            .enumerate()
            .with_max_len(1)
            .for_each(|(b, block)| {
                let lo = b * BLOCK;
                let hi = (lo + BLOCK).min(n);
                block.start.clear();
                block.list.clear();
                block.start.push(0);
                // The path is matched once per block; each arm's loop calls its scan directly.
                match path {
                    #[cfg(target_arch = "x86_64")]
                    Path::Avx512(cpu) => this.scan_staged(cpu, sorted, lo..hi, &skip, block),
                    #[cfg(target_arch = "x86_64")]
                    Path::Avx2(cpu) => this.scan_staged(cpu, sorted, lo..hi, &skip, block),
                    _ => {
                        for i in lo..hi {
                            if skip(i) {
                                block.start.push(block.list.len() as u32);
                                continue;
                            }
                            let runs = this.stencil_runs(i);
                            simd::scan_runs(sorted, &runs, i, this.h2, &mut block.list);
                            block.start.push(block.list.len() as u32);
                        }
                    }
                }
            });
        self.blocks = blocks;
    }

    /// The lists of the particles `range` (in cell order) into `block`, scanned from a
    /// [`Stage`](simd::Stage) of each cell's candidates on the lanes of `cpu`.
    fn scan_staged(
        &self,
        cpu: impl StagedScan,
        sorted: &[Vec3A],
        range: std::ops::Range<usize>,
        skip: &(impl Fn(usize) -> bool + Sync),
        block: &mut NeighbourBlock,
    ) {
        let mut staged = None;
        for (i, &xi) in range.clone().zip(&sorted[range]) {
            if skip(i) {
                block.start.push(block.list.len() as u32);
                continue;
            }
            let key = self.sorted_keys[i];
            if staged != Some(key) {
                block.stage.fill(&self.columns, &self.stencil_runs(i));
                staged = Some(key);
            }
            cpu.scan(&block.stage, xi, i, self.h2, &mut block.list);
            block.start.push(block.list.len() as u32);
        }
    }

    /// The 9 contiguous runs of sorted particles that make up the 27 cells around
    /// particle `i`'s cell (empty runs where the grid ends).
    #[inline(always)]
    fn stencil_runs(&self, i: usize) -> [(u32, u32); 9] {
        let key = self.sorted_keys[i];
        let [nx, ny, nz] = self.map.dims;
        let (cx, cy, cz) = (key % nx, (key / nx) % ny, key / (nx * ny));
        let (x_lo, x_hi) = (cx.saturating_sub(1), (cx + 1).min(nx - 1));
        let mut runs = [(0, 0); 9];
        let mut k = 0;
        for z in cz.saturating_sub(1)..=(cz + 1).min(nz - 1) {
            for y in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                let first = self.map.index([x_lo, y, z]) as usize;
                let last = self.map.index([x_hi, y, z]) as usize;
                runs[k] = (self.cell_start[first], self.cell_start[last + 1]);
                k += 1;
            }
        }
        runs
    }

    /// The volume the last sorted particles fill, m³, counted on cubes of 2 × 2 × 2
    /// cells: each cube counts its particles' rest volume `spacing³`, but at most its
    /// own volume, so squeezed water counts less than it would at rest. (On single cells
    /// the disorder of water at rest alone reads 5 % low; on cubes of 8 cells about 1 %.)
    pub fn filled_volume(&mut self, spacing: f32) -> f32 {
        let [nx, ny, nz] = self.map.dims;
        let coarse = |n: u32| n.div_ceil(2) as usize;
        let (cx, cy) = (coarse(nx), coarse(ny));
        self.cubes.clear();
        self.cubes.resize(cx * cy * coarse(nz), 0);
        let mut c = 0;
        for z in 0..nz as usize {
            for y in 0..ny as usize {
                for x in 0..nx as usize {
                    let n = self.cell_start[c + 1] - self.cell_start[c];
                    self.cubes[x / 2 + cx * (y / 2 + cy * (z / 2))] += n;
                    c += 1;
                }
            }
        }
        let v = (spacing as f64).powi(3);
        let cap = (2.0 * self.map.inv_cell.recip()).powi(3);
        let sum: f64 = self.cubes.iter().map(|&n| (n as f64 * v).min(cap)).sum();
        sum as f32
    }

    /// Bytes the grid's buffers hold: cells, sort, neighbour lists.
    pub fn buffer_bytes(&self) -> usize {
        let u = |v: &Vec<u32>| 4 * v.capacity();
        u(&self.keys)
            + u(&self.sorted_keys)
            + u(&self.cell_start)
            + u(&self.perm)
            + u(&self.cubes)
            + self.columns.buffer_bytes()
            + self
                .blocks
                .iter()
                .map(NeighbourBlock::buffer_bytes)
                .sum::<usize>()
            + self.blocks.capacity() * std::mem::size_of::<NeighbourBlock>()
    }

    /// The neighbour blocks built by the last [`Grid::build_neighbours`].
    pub fn blocks(&self) -> &[NeighbourBlock] {
        &self.blocks
    }

    /// Neighbours of the `i`-th particle in cell order.
    pub fn neighbours(&self, i: usize) -> &[u32] {
        self.blocks[i / BLOCK].of(i % BLOCK)
    }

    /// Cell of a position (exposed for tests and tools).
    pub fn cell_of(&self, p: Vec3A) -> u32 {
        self.map.index(self.map.coords(p))
    }
}
