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

/// Particles per neighbour block (and per parallel work item in the solver).
pub const BLOCK: usize = 1024;

/// The neighbours of [`BLOCK`] consecutive (cell-ordered) particles.
#[derive(Clone, Debug, Default)]
pub struct NeighbourBlock {
    /// `start[k]..start[k + 1]` indexes `list` for the block's `k`-th particle.
    start: Vec<u32>,
    /// Neighbour indices into the cell-ordered particle arrays (never the particle itself).
    list: Vec<u32>,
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
}

/// Maps positions to cells: x-fastest linear indices on a grid of cubes.
#[derive(Clone, Copy, Debug)]
struct CellMap {
    origin: Vec3A,
    inv_cell: f32,
    dims: [u32; 3],
}

impl CellMap {
    #[inline(always)]
    fn coords(&self, p: Vec3A) -> [u32; 3] {
        let q = (p - self.origin) * self.inv_cell;
        // Positions are inside the basin; the clamp also catches the upper planes.
        [0, 1, 2].map(|a| (q[a].max(0.0) as u32).min(self.dims[a] - 1))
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
}

impl Grid {
    /// A grid of cells of size `h` covering `[min, max]`.
    pub fn new(min: Vec3A, max: Vec3A, h: f32) -> Self {
        let size = max - min;
        let dims = [0, 1, 2].map(|a| ((size[a] / h).ceil() as u32).max(1));
        let cells = dims.iter().map(|&d| d as usize).product::<usize>();
        Self {
            map: CellMap {
                origin: min,
                inv_cell: 1.0 / h,
                dims,
            },
            h2: h * h,
            keys: Vec::new(),
            sorted_keys: Vec::new(),
            cell_start: vec![0; cells + 1],
            perm: Vec::new(),
            blocks: Vec::new(),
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
        let n = sorted.len();
        let nblocks = n.div_ceil(BLOCK);
        self.blocks.resize_with(nblocks, NeighbourBlock::default);
        let mut blocks = std::mem::take(&mut self.blocks);
        let this = &*self;
        blocks.par_iter_mut().enumerate().for_each(|(b, block)| {
            let lo = b * BLOCK;
            let hi = (lo + BLOCK).min(n);
            block.start.clear();
            block.list.clear();
            block.start.push(0);
            for i in lo..hi {
                this.scan_neighbours(i, sorted, &mut block.list);
                block.start.push(block.list.len() as u32);
            }
        });
        self.blocks = blocks;
    }

    #[inline(always)]
    fn scan_neighbours(&self, i: usize, sorted: &[Vec3A], out: &mut Vec<u32>) {
        let key = self.sorted_keys[i];
        let [nx, ny, nz] = self.map.dims;
        let cx = key % nx;
        let cy = (key / nx) % ny;
        let cz = key / (nx * ny);
        let pi = sorted[i];
        let x_lo = cx.saturating_sub(1);
        let x_hi = (cx + 1).min(nx - 1);
        for z in cz.saturating_sub(1)..=(cz + 1).min(nz - 1) {
            for y in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                let first = self.map.index([x_lo, y, z]) as usize;
                let last = self.map.index([x_hi, y, z]) as usize;
                let run = self.cell_start[first] as usize..self.cell_start[last + 1] as usize;
                for j in run {
                    if (sorted[j] - pi).length_squared() < self.h2 && j != i {
                        out.push(j as u32);
                    }
                }
            }
        }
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
