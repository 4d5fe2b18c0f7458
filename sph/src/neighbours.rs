//! Cell-linked list: particles binned into square cells of half the search
//! radius and sorted by cell, so that the 5×5 cell stencil of a particle is
//! five contiguous runs of memory (or up to 25 with periodic images): 6.25 h'²
//! of candidates for the π h'² of the support h', where 3×3 cells of the
//! support radius give 9 h'² (61 candidates for 21 neighbours at h = 1.3 dx,
//! against 42 with half cells).
//!
//! A binning may carry a skin (a Verlet list): the candidates of each particle
//! within the support and the skin are listed once per binning, and the
//! binning holds, without a new sort, as long as no particle has moved half
//! the skin from where it was binned. Each step the pairs within the support
//! are picked from the candidates, in their cell order of the binning, and
//! every pass over the pairs of that step reads that list; a pair is its
//! index j and its periodic image, r_ij is computed from the positions.

// Index loops over cell ranges read clearer than iterator chains here.
#![allow(clippy::needless_range_loop)]

use crate::kernel::Kernel;
use rayon::prelude::*;

/// Cell binning of the particle positions, and their neighbours.
#[derive(Debug, Clone)]
pub struct CellList {
    origin: [f64; 2],
    cell: [f64; 2],
    /// 1 / cell width along x, for the searches' column bounds (a product
    /// where the binning divides; the bounds carry [`CellList::slack`] for
    /// the difference).
    inv_cell_x: f64,
    n: [usize; 2],
    /// Period of each axis (None = not periodic).
    period: [Option<f64>; 2],
    /// `start[c]..start[c+1]` are the particles of cell c (row-major, x fastest).
    start: Vec<u32>,
    support2: f64,
    /// Width of the Verlet skin (0: every step a new binning).
    skin: f64,
    /// Positions at the last binning, and the candidates listed from them
    /// (pairs within the support and the skin), once per binning.
    binned: Vec<[f64; 2]>,
    candidates: Vec<PairChunk>,
    candidates_current: bool,
    /// Largest displacement since the binning (what searches by radius add).
    drift: f64,
    /// The pairs of the last [`CellList::build_pairs`], in chunks of
    /// [`PAIR_CHUNK`] consecutive particles (one chunk per parallel task).
    pairs: Vec<PairChunk>,
    /// Particle count of the pair list.
    listed: usize,
    /// Whether the pairs of the last build carry their kernel gradient
    /// factor ([`CellList::build_weighed_pairs`]).
    weighed: bool,
    /// Shift of r_j of each periodic image code of a candidate (see
    /// [`image_code`]; codes 9 to 15 unused).
    images: [[f64; 2]; 16],
    /// Work arrays of [`CellList::sort_order`]: cell of each particle, next
    /// free slot of each cell, and the order itself.
    keys: Vec<u32>,
    next_slot: Vec<u32>,
    order: Vec<u32>,
}

/// Particles per chunk of the pair and candidate lists.
const PAIR_CHUNK: usize = 256;

/// The neighbours of [`PAIR_CHUNK`] consecutive particles, each particle's in
/// cell order: `offsets[k]..offsets[k + 1]` index `j` and `r` for the k-th.
#[derive(Debug, Clone, Default)]
struct PairChunk {
    offsets: Vec<u32>,
    /// Neighbour index j; of a candidate, with its image code in the bits
    /// from [`IMAGE_SHIFT`] on.
    j: Vec<u32>,
    /// r_ij = r_i − r_j, periodic images resolved (pairs only).
    r: Vec<[f64; 2]>,
    /// The kernel's F(|r_ij|) = W'(r)/r of each pair, once per build
    /// ([`CellList::build_weighed_pairs`]; pairs only).
    f: Vec<f64>,
}

/// Bits of a candidate that hold the index j; the 4 above are its image.
const IMAGE_SHIFT: u32 = 28;
const INDEX_MASK: u32 = (1 << IMAGE_SHIFT) - 1;

/// Code of the periodic image shift `(sx, sy)`, each −L, 0 or +L: 0 for none.
fn image_code(shift: [f64; 2]) -> u32 {
    let step = |s: f64| if s < 0.0 { 2 } else { (s > 0.0) as u32 };
    step(shift[0]) + 3 * step(shift[1])
}

/// Candidates of one particle that the branch-free filters of
/// [`CellList::build_pairs`] take (a power of two; the 5×5 cells hold about
/// 42 on a lattice with h = 1.3 dx); more take a slower path.
const STENCIL_BUFFER: usize = 128;

/// Neighbours whose kernel quantities are evaluated together (about 21 per
/// particle on a lattice with h = 1.3 dx).
const WEIGHT_BLOCK: usize = 32;

/// Cells per search radius (support and skin) along each axis.
const CELLS_PER_SUPPORT: usize = 2;

/// At most (2·CELLS_PER_SUPPORT + 1)² runs of candidate particles (first,
/// end, image shift of r_j).
type Stencil = ([(u32, u32, [f64; 2]); STENCIL_RUNS], usize);

const STENCIL_RUNS: usize = (2 * CELLS_PER_SUPPORT + 1) * (2 * CELLS_PER_SUPPORT + 1);

impl CellList {
    /// A binning of `[lo, hi]` with cells at least half the `support` wide,
    /// without a skin. A periodic axis must span exactly its period from
    /// `lo`, and at least 2.5 supports (5 cells).
    pub fn new(lo: [f64; 2], hi: [f64; 2], support: f64, period: [Option<f64>; 2]) -> Self {
        Self::with_skin(lo, hi, support, 0.0, period)
    }

    /// [`CellList::new`] with a Verlet skin: the cells are half of
    /// `support + skin` wide, and a binning holds until a particle has moved
    /// `skin / 2` ([`CellList::binning_holds`]).
    pub fn with_skin(
        lo: [f64; 2],
        hi: [f64; 2],
        support: f64,
        skin: f64,
        period: [Option<f64>; 2],
    ) -> Self {
        let reach = support + skin;
        let mut n = [0usize; 2];
        let mut cell = [0.0; 2];
        for a in 0..2 {
            let len = (hi[a] - lo[a]).max(reach);
            let width = reach / CELLS_PER_SUPPORT as f64;
            n[a] = ((len / width).floor() as usize).max(1);
            if period[a].is_some() {
                assert!(
                    n[a] > 2 * CELLS_PER_SUPPORT,
                    "periodic axis {a} needs at least 2.5 support radii"
                );
            }
            cell[a] = len / n[a] as f64;
        }
        let mut images = [[0.0; 2]; 16];
        for (code, image) in images.iter_mut().enumerate().take(9) {
            let shift = |a: usize, step: usize| match step {
                1 => period[a].unwrap_or(0.0),
                2 => -period[a].unwrap_or(0.0),
                _ => 0.0,
            };
            *image = [shift(0, code % 3), shift(1, code / 3)];
        }
        Self {
            origin: lo,
            cell,
            inv_cell_x: 1.0 / cell[0],
            n,
            period,
            start: vec![0; n[0] * n[1] + 1],
            support2: support * support,
            skin,
            binned: Vec::new(),
            candidates: Vec::new(),
            candidates_current: false,
            drift: 0.0,
            pairs: Vec::new(),
            listed: 0,
            weighed: false,
            images,
            keys: Vec::new(),
            next_slot: Vec::new(),
            order: Vec::new(),
        }
    }

    /// Cell of a position (clamped into the grid).
    #[inline(always)]
    fn cell_of(&self, p: [f64; 2]) -> (usize, usize) {
        // Truncation equals floor once negative values are clamped to 0.
        let cx = ((p[0] - self.origin[0]) / self.cell[0]).max(0.0);
        let cy = ((p[1] - self.origin[1]) / self.cell[1]).max(0.0);
        let cx = (cx as usize).min(self.n[0] - 1);
        let cy = (cy as usize).min(self.n[1] - 1);
        (cx, cy)
    }

    /// Bins `pos` and returns the order that sorts particles by cell
    /// (new index i holds old particle order[i]); stable, so deterministic.
    /// The sorted positions are the new binning's. Reuses its arrays from
    /// call to call.
    pub fn sort_order(&mut self, pos: &[[f64; 2]]) -> &[u32] {
        let mut keys = std::mem::take(&mut self.keys);
        keys.clear();
        keys.par_extend(pos.par_iter().map(|&p| {
            let (cx, cy) = self.cell_of(p);
            (cy * self.n[0] + cx) as u32
        }));
        let ncell = self.n[0] * self.n[1];
        self.start.fill(0);
        for &k in &keys {
            self.start[k as usize + 1] += 1;
        }
        for c in 0..ncell {
            self.start[c + 1] += self.start[c];
        }
        let next = &mut self.next_slot;
        next.clear();
        next.extend_from_slice(&self.start[..ncell]);
        self.order.resize(pos.len(), 0);
        for (i, &k) in keys.iter().enumerate() {
            let slot = &mut next[k as usize];
            self.order[*slot as usize] = i as u32;
            *slot += 1;
        }
        self.keys = keys;
        let order = &self.order;
        self.binned.clear();
        self.binned
            .par_extend(order.par_iter().map(|&o| pos[o as usize]));
        self.candidates_current = false;
        self.drift = 0.0;
        &self.order
    }

    /// True when the last binning still serves the positions `pos`: as many
    /// particles, none moved `skin / 2` or more from where it was binned. Never
    /// without a skin.
    pub fn binning_holds(&self, pos: &[[f64; 2]]) -> bool {
        self.skin > 0.0
            && pos.len() == self.binned.len()
            && largest_displacement(&self.binned, pos) < 0.5 * self.skin
    }

    /// True when `pos` is in cell order (as after [`CellList::sort_order`]).
    pub fn check_sorted(&self, pos: &[[f64; 2]]) -> bool {
        pos.windows(2).all(|w| {
            let (ax, ay) = self.cell_of(w[0]);
            let (bx, by) = self.cell_of(w[1]);
            ay * self.n[0] + ax <= by * self.n[0] + bx
        })
    }

    /// The runs of particles in the 5×5 cells around position `pi`, with the
    /// shift that brings a periodic image next to `pi`.
    #[inline(always)]
    fn stencil(&self, pi: [f64; 2]) -> Stencil {
        let mut runs = [(0, 0, [0.0; 2]); STENCIL_RUNS];
        let reach = CELLS_PER_SUPPORT as isize;
        let mut count = 0;
        let (cx, cy) = self.cell_of(pi);
        let (nx, ny) = (self.n[0] as isize, self.n[1] as isize);
        for dy in -reach..=reach {
            let mut row = cy as isize + dy;
            let mut shift_y = 0.0;
            if row < 0 || row >= ny {
                match self.period[1] {
                    Some(l) => {
                        shift_y = if row < 0 { -l } else { l };
                        row = row.rem_euclid(ny);
                    }
                    None => continue,
                }
            }
            let base = row as usize * self.n[0];
            match self.period[0] {
                None => {
                    let lo = (cx as isize - reach).max(0) as usize;
                    let hi = (cx as isize + reach).min(nx - 1) as usize;
                    runs[count] = (
                        self.start[base + lo],
                        self.start[base + hi + 1],
                        [0.0, shift_y],
                    );
                    count += 1;
                }
                Some(l) => {
                    for dx in -reach..=reach {
                        let mut col = cx as isize + dx;
                        let mut shift_x = 0.0;
                        if col < 0 {
                            shift_x = -l;
                            col += nx;
                        } else if col >= nx {
                            shift_x = l;
                            col -= nx;
                        }
                        let c = base + col as usize;
                        runs[count] = (self.start[c], self.start[c + 1], [shift_x, shift_y]);
                        count += 1;
                    }
                }
            }
        }
        (runs, count)
    }

    /// Lists, for every particle of the positions `pos`, the particles within
    /// the support (itself included, with r = 0) in cell order of the binning,
    /// for [`CellList::for_each_neighbour`]: from the candidates of the
    /// binning, listed first if they are not yet. `pos` must be the sorted
    /// positions of the last [`CellList::sort_order`], moved less than half
    /// the skin since ([`CellList::binning_holds`]). Keeps its buffers from
    /// step to step.
    pub fn build_pairs(&mut self, pos: &[[f64; 2]]) {
        self.list_pairs(pos, None::<&fn(usize, f64) -> f64>);
    }

    /// [`CellList::build_pairs`] with the kernel's gradient factor F(|r_ij|)
    /// of every pair, each particle's evaluated as its pairs are listed
    /// (while they are in cache), for the passes that read it
    /// ([`CellList::for_each_neighbour_gradient`]) instead of evaluating it
    /// each (its square root and divisions are most of what a pair costs).
    pub fn build_weighed_pairs<K: Kernel>(&mut self, pos: &[[f64; 2]], kernel: &K) {
        let grad = |_: usize, r2: f64| kernel.grad_factor(r2.sqrt());
        self.list_pairs(pos, Some(&grad));
        self.weighed = true;
    }

    /// The pairs of [`CellList::build_pairs`], each particle's weighed by
    /// `grad(j, |r_ij|²)` as it is listed when given.
    fn list_pairs<G: Fn(usize, f64) -> f64 + Sync>(&mut self, pos: &[[f64; 2]], grad: Option<&G>) {
        debug_assert_eq!(pos.len(), self.binned.len(), "positions of another binning");
        self.listed = pos.len();
        self.weighed = false;
        if self.skin == 0.0 {
            // Without a skin the candidates are the pairs.
            debug_assert_eq!(pos, &self.binned[..], "the binning no longer holds");
            let mut pairs = std::mem::take(&mut self.pairs);
            self.list_within::<true, G>(self.support2, &mut pairs, grad);
            self.pairs = pairs;
            return;
        }
        if !self.candidates_current {
            let mut candidates = std::mem::take(&mut self.candidates);
            let reach = self.support2.sqrt() + self.skin;
            self.list_within::<false, G>(reach * reach, &mut candidates, None);
            self.candidates = candidates;
            self.candidates_current = true;
        }
        self.drift = largest_displacement(&self.binned, pos);
        debug_assert!(self.drift < 0.5 * self.skin, "the binning no longer holds");
        let mut pairs = std::mem::take(&mut self.pairs);
        pairs.resize_with(self.candidates.len(), PairChunk::default);
        let (images, support2) = (&self.images, self.support2);
        pairs
            .par_iter_mut()
            .zip(&self.candidates)
            .enumerate()
            .for_each(|(c, (chunk, candidates))| {
                refill(chunk);
                // Every candidate written and kept by advancing the end only
                // when in the support (no branch to mispredict).
                let mut js = [0u32; STENCIL_BUFFER];
                let mut rs = [[0.0; 2]; STENCIL_BUFFER];
                for (k, run) in candidates.offsets.windows(2).enumerate() {
                    let pi = pos[c * PAIR_CHUNK + k];
                    let listed = &candidates.j[run[0] as usize..run[1] as usize];
                    let separation = |code: u32| {
                        let pj = pos[(code & INDEX_MASK) as usize];
                        let shift = images[(code >> IMAGE_SHIFT) as usize & 15];
                        [pi[0] - (pj[0] + shift[0]), pi[1] - (pj[1] + shift[1])]
                    };
                    if listed.len() <= STENCIL_BUFFER {
                        let mut kept = 0;
                        for &code in listed {
                            let r = separation(code);
                            // kept < candidates ≤ STENCIL_BUFFER (a power of two).
                            js[kept & (STENCIL_BUFFER - 1)] = code & INDEX_MASK;
                            rs[kept & (STENCIL_BUFFER - 1)] = r;
                            kept += (r[0] * r[0] + r[1] * r[1] < support2) as usize;
                        }
                        chunk.j.extend_from_slice(&js[..kept]);
                        chunk.r.extend_from_slice(&rs[..kept]);
                    } else {
                        for &code in listed {
                            let r = separation(code);
                            if r[0] * r[0] + r[1] * r[1] < support2 {
                                chunk.j.push(code & INDEX_MASK);
                                chunk.r.push(r);
                            }
                        }
                    }
                    weigh_listed(grad, chunk);
                    chunk.offsets.push(chunk.j.len() as u32);
                }
            });
        self.pairs = pairs;
    }

    /// Lists into `chunks`, for every particle of the binning, the particles
    /// closer than √`reach2` (itself included) in cell order: as pairs
    /// (index and r_ij) when `PAIRS`, else as candidates (index and image code).
    /// With `grad` (pairs only), each particle's pairs are weighed as listed.
    fn list_within<const PAIRS: bool, G: Fn(usize, f64) -> f64 + Sync>(
        &self,
        reach2: f64,
        chunks: &mut Vec<PairChunk>,
        grad: Option<&G>,
    ) {
        let pos = &self.binned;
        let n = pos.len();
        assert!(n <= INDEX_MASK as usize, "more than 2^28 particles");
        chunks.resize_with(n.div_ceil(PAIR_CHUNK), PairChunk::default);
        let this = self;
        chunks.par_iter_mut().enumerate().for_each(|(c, chunk)| {
            refill(chunk);
            // Candidates of one particle, every one written and kept by
            // advancing the end only when in reach (no branch to mispredict).
            let mut js = [0u32; STENCIL_BUFFER];
            let mut rs = [[0.0; 2]; STENCIL_BUFFER];
            for i in c * PAIR_CHUNK..((c + 1) * PAIR_CHUNK).min(n) {
                let pi = pos[i];
                let (runs, count) = this.stencil(pi);
                let runs = &runs[..count];
                let candidates: u32 = runs.iter().map(|&(a, b, _)| b - a).sum();
                if candidates as usize <= STENCIL_BUFFER {
                    let mut kept = 0;
                    for &(a, b, shift) in runs {
                        let image = if PAIRS {
                            0
                        } else {
                            image_code(shift) << IMAGE_SHIFT
                        };
                        for (k, pj) in pos[a as usize..b as usize].iter().enumerate() {
                            let r = [pi[0] - (pj[0] + shift[0]), pi[1] - (pj[1] + shift[1])];
                            let r2 = r[0] * r[0] + r[1] * r[1];
                            // kept < candidates ≤ STENCIL_BUFFER (a power of two).
                            js[kept & (STENCIL_BUFFER - 1)] = (a + k as u32) | image;
                            if PAIRS {
                                rs[kept & (STENCIL_BUFFER - 1)] = r;
                            }
                            kept += (r2 < reach2) as usize;
                        }
                    }
                    chunk.j.extend_from_slice(&js[..kept]);
                    if PAIRS {
                        chunk.r.extend_from_slice(&rs[..kept]);
                    }
                } else {
                    for &(a, b, shift) in runs {
                        let image = if PAIRS {
                            0
                        } else {
                            image_code(shift) << IMAGE_SHIFT
                        };
                        for (k, pj) in pos[a as usize..b as usize].iter().enumerate() {
                            let r = [pi[0] - (pj[0] + shift[0]), pi[1] - (pj[1] + shift[1])];
                            if r[0] * r[0] + r[1] * r[1] < reach2 {
                                chunk.j.push((a + k as u32) | image);
                                if PAIRS {
                                    chunk.r.push(r);
                                }
                            }
                        }
                    }
                }
                if PAIRS {
                    weigh_listed(grad, chunk);
                }
                chunk.offsets.push(chunk.j.len() as u32);
            }
        });
    }

    /// [`CellList::for_each_neighbour`] with the pair's gradient factor of
    /// [`CellList::build_weighed_pairs`]: `f(j, r_ij, |r_ij|², F)`.
    ///
    /// # Panics
    /// If the pairs of the last build were not weighed.
    #[inline(always)]
    pub fn for_each_neighbour_gradient<F: FnMut(usize, [f64; 2], f64, f64)>(
        &self,
        i: usize,
        mut f: F,
    ) {
        assert!(self.weighed, "pairs read with F before build_weighed_pairs");
        let (chunk, a, b) = self.pairs_of(i);
        for ((&j, &r), &g) in chunk.j[a..b].iter().zip(&chunk.r[a..b]).zip(&chunk.f[a..b]) {
            f(j as usize, r, r[0] * r[0] + r[1] * r[1], g);
        }
    }

    /// Number of listed pairs (each ordered pair once, self-pairs included).
    pub fn pair_count(&self) -> usize {
        self.pairs.iter().map(|c| c.j.len()).sum()
    }

    /// Calls `f(j, r_ij, |r_ij|²)` for every particle j within the support of
    /// particle i (itself included, with r = 0), r_ij = r_i − r_j with periodic
    /// images resolved, in cell order, from the list of the last
    /// [`CellList::build_pairs`].
    #[inline(always)]
    pub fn for_each_neighbour<F: FnMut(usize, [f64; 2], f64)>(&self, i: usize, mut f: F) {
        let (chunk, a, b) = self.pairs_of(i);
        for (&j, &r) in chunk.j[a..b].iter().zip(&chunk.r[a..b]) {
            f(j as usize, r, r[0] * r[0] + r[1] * r[1]);
        }
    }

    /// [`CellList::for_each_neighbour`] with a kernel quantity: `weight(j, |r_ij|²)`
    /// is first evaluated for a block of neighbours in a loop of its own, which
    /// the compiler vectorises (the square roots and divisions of a kernel are
    /// what a pair costs), then `f(j, r_ij, |r_ij|², weight)` runs in cell order.
    #[inline(always)]
    pub fn for_each_neighbour_weighted<T, W, F>(&self, i: usize, weight: W, mut f: F)
    where
        T: Copy + Default,
        W: Fn(usize, f64) -> T,
        F: FnMut(usize, [f64; 2], f64, T),
    {
        self.visit_weighted::<false, _, _, _>(i, weight, |j, r, r2, _, w| f(j, r, r2, w));
    }

    /// [`CellList::for_each_neighbour_weighted`] with the pair's gradient
    /// factor of [`CellList::build_weighed_pairs`] as well: `f(j, r_ij, |r_ij|², F, weight)`.
    ///
    /// # Panics
    /// If the pairs of the last build were not weighed.
    #[inline(always)]
    pub fn for_each_neighbour_gradient_weighted<T, W, F>(&self, i: usize, weight: W, f: F)
    where
        T: Copy + Default,
        W: Fn(usize, f64) -> T,
        F: FnMut(usize, [f64; 2], f64, f64, T),
    {
        assert!(self.weighed, "pairs read with F before build_weighed_pairs");
        self.visit_weighted::<true, _, _, _>(i, weight, f);
    }

    /// The pairs of particle i in blocks: `weight` over a block, then `f(j,
    /// r, r², F, weight)` in cell order (F = 0 unless `GRADIENT`).
    #[inline(always)]
    fn visit_weighted<const GRADIENT: bool, T, W, F>(&self, i: usize, weight: W, mut f: F)
    where
        T: Copy + Default,
        W: Fn(usize, f64) -> T,
        F: FnMut(usize, [f64; 2], f64, f64, T),
    {
        let (chunk, a, b) = self.pairs_of(i);
        let mut weights = [T::default(); WEIGHT_BLOCK];
        for (block, (js, rs)) in chunk.j[a..b]
            .chunks(WEIGHT_BLOCK)
            .zip(chunk.r[a..b].chunks(WEIGHT_BLOCK))
            .enumerate()
        {
            weigh(&weight, js, rs, &mut weights);
            let first = a + block * WEIGHT_BLOCK;
            for (n, ((&j, &r), &w)) in js.iter().zip(rs).zip(&weights).enumerate() {
                let g = if GRADIENT { chunk.f[first + n] } else { 0.0 };
                f(j as usize, r, r[0] * r[0] + r[1] * r[1], g, w);
            }
        }
    }

    /// The chunk holding particle i's pairs, and their range in it.
    #[inline(always)]
    fn pairs_of(&self, i: usize) -> (&PairChunk, usize, usize) {
        debug_assert!(i < self.listed, "particle {i} is not in the pair list");
        let chunk = &self.pairs[i / PAIR_CHUNK];
        let k = i % PAIR_CHUNK;
        (
            chunk,
            chunk.offsets[k] as usize,
            chunk.offsets[k + 1] as usize,
        )
    }

    /// Calls `f(j, r)` for every particle j with |x − r_j| < radius, for any
    /// radius (covers as many cells as needed), in cell order; r = x − r_j. On
    /// a periodic axis the radius must stay below half the period.
    #[inline(always)]
    pub fn for_each_within<F: FnMut(usize, [f64; 2])>(
        &self,
        pos: &[[f64; 2]],
        x: [f64; 2],
        radius: f64,
        mut f: F,
    ) {
        let r2max = radius * radius;
        self.for_each_run_within(x, radius, |first, end, shift| {
            for (k, p) in pos[first..end].iter().enumerate() {
                let r = [x[0] - (p[0] + shift[0]), x[1] - (p[1] + shift[1])];
                if r[0] * r[0] + r[1] * r[1] < r2max {
                    f(first + k, r);
                }
            }
        });
    }

    /// Calls `f(first, end, shift)` for runs of consecutive particles
    /// `first..end` that hold, in cell order, every particle within `radius`
    /// of `x` (and others near it) at the positions of the last
    /// [`CellList::build_pairs`]: in each row of cells, the cells that the disc
    /// widened by the drift since the binning reaches, with the shift that
    /// brings a periodic image next to `x`. On a periodic axis the radius must
    /// stay below half the period.
    #[inline(always)]
    pub fn for_each_run_within<F: FnMut(usize, usize, [f64; 2])>(
        &self,
        x: [f64; 2],
        radius: f64,
        mut f: F,
    ) {
        self.for_each_band(x[1], radius, |band| {
            self.for_each_run_in_band(&band, x[0], &mut f)
        });
    }

    /// Calls `f(band)` for each row of cells, in order, that the disc of
    /// `radius` (widened by the drift since the binning) about any point at
    /// height `y` reaches: what [`CellList::for_each_run_within`] needs of
    /// the disc that does not depend on the abscissa, so that targets at one
    /// height share it ([`CellList::for_each_run_in_band`] does the rest).
    #[inline(always)]
    pub fn for_each_band<F: FnMut(Band)>(&self, y: f64, radius: f64, mut f: F) {
        let radius = radius + self.drift;
        let reach = [
            (radius / self.cell[0]).ceil() as isize,
            (radius / self.cell[1]).ceil() as isize,
        ];
        for a in 0..2 {
            assert!(
                self.period[a].is_none() || 2 * reach[a] < self.n[a] as isize,
                "search radius {radius} too large for periodic axis {a}"
            );
        }
        let ny = self.n[1] as isize;
        // Rows from y − radius to y + radius: on a bounded axis clamped as
        // cell_of clamps (so particles binned into an edge row from outside
        // the grid are found), on a periodic one about the row of y, to be
        // wrapped.
        let slack = self.slack();
        let (row_first, row_last) = match self.period[1] {
            None => (
                self.index(1, y - radius).clamp(0, ny - 1),
                self.index(1, y + radius).clamp(0, ny - 1),
            ),
            Some(_) => {
                let c = self.index(1, y).clamp(0, ny - 1);
                (c - reach[1], c + reach[1])
            }
        };
        let r2max = radius * radius;
        for band in row_first..=row_last {
            let (row, sy) = match self.period[1] {
                Some(l) if band < 0 => (band + ny, -l),
                Some(l) if band >= ny => (band - ny, l),
                _ => (band, 0.0),
            };
            // Distance from y to the row (the edge rows of a bounded axis
            // reach to infinity: cell_of clamps into them).
            let lo = self.origin[1] + band as f64 * self.cell[1];
            let hi = lo + self.cell[1];
            let bounded = self.period[1].is_none();
            let gap = if y < lo && !(bounded && row == 0) {
                lo - y
            } else if y > hi && !(bounded && row == ny - 1) {
                y - hi
            } else {
                0.0
            };
            let gap = (gap - slack).max(0.0);
            if gap * gap >= r2max {
                continue;
            }
            f(Band {
                base: row as usize * self.n[0],
                shift_y: sy,
                half: (r2max - gap * gap).sqrt() + slack,
                reach_x: reach[0],
            });
        }
    }

    /// Calls `f(first, end, shift)` for the runs of `band` (from
    /// [`CellList::for_each_band`]) that hold every particle of the band
    /// within the disc's half-width of the abscissa `x`.
    #[inline(always)]
    pub fn for_each_run_in_band<F: FnMut(usize, usize, [f64; 2])>(
        &self,
        band: &Band,
        x: f64,
        mut f: F,
    ) {
        let nx = self.n[0] as isize;
        let (base, half, sy) = (band.base, band.half, band.shift_y);
        match self.period[0] {
            None => {
                // `half` has the slack, so the columns from a product hold
                // every particle the binning's quotient put within it.
                let column = |u: f64| {
                    (((u - self.origin[0]) * self.inv_cell_x).floor() as isize).clamp(0, nx - 1)
                        as usize
                };
                let (first, last) = (column(x - half), column(x + half));
                f(
                    self.start[base + first] as usize,
                    self.start[base + last + 1] as usize,
                    [0.0, sy],
                );
            }
            Some(l) => {
                let c = self.index(0, x).clamp(0, nx - 1);
                let first = self.index(0, x - half).max(c - band.reach_x);
                let last = self.index(0, x + half).min(c + band.reach_x);
                for col in first..=last {
                    let (col, sx) = if col < 0 {
                        (col + nx, -l)
                    } else if col >= nx {
                        (col - nx, l)
                    } else {
                        (col, 0.0)
                    };
                    let c = base + col as usize;
                    f(self.start[c] as usize, self.start[c + 1] as usize, [sx, sy]);
                }
            }
        }
    }

    /// Cell index of a coordinate along axis `a`, before clamping: cell_of
    /// is this clamped to the grid, and both are monotone in the coordinate
    /// (the same quotient: a periodic search's window is this index ± the
    /// reach, without slack).
    #[inline(always)]
    fn index(&self, a: usize, u: f64) -> isize {
        ((u - self.origin[a]) / self.cell[a]).floor() as isize
    }

    /// A hair of slack on the trimming of the searches, against the rounding
    /// of the cell edges; the callers' distance tests are exact.
    #[inline(always)]
    fn slack(&self) -> f64 {
        1e-9 * (self.cell[0] + self.cell[1])
    }
}

/// A row of cells that a search disc reaches (see [`CellList::for_each_band`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct Band {
    /// Index of the row's first cell.
    base: usize,
    /// Shift of r_j that brings a periodic image of the row next to the disc.
    shift_y: f64,
    /// Half-width of the disc within the row, with the slack.
    half: f64,
    /// Cells the radius spans along x (the bound of a periodic x axis).
    reach_x: isize,
}

/// Room in a chunk for what it held last time and an eighth more, so that
/// a list does not keep the slack of doubling; emptied.
fn refill(chunk: &mut PairChunk) {
    chunk.offsets.clear();
    refill_list(&mut chunk.j);
    refill_list(&mut chunk.r);
    refill_list(&mut chunk.f);
    chunk.offsets.push(0);
}

/// One list of [`refill`]: emptied, with room for its last length and an
/// eighth more (shrunk first when it holds a quarter more than that).
fn refill_list<T>(list: &mut Vec<T>) {
    let want = list.len() + list.len() / 8;
    list.clear();
    if list.capacity() > want + want / 4 {
        list.shrink_to(want);
    }
    list.reserve_exact(want);
}

/// F of the pairs listed in `chunk` since its last offset, by `grad`
/// (nothing without it).
#[inline(always)]
fn weigh_listed<G: Fn(usize, f64) -> f64>(grad: Option<&G>, chunk: &mut PairChunk) {
    if let Some(grad) = grad {
        let (a, b) = (chunk.f.len(), chunk.j.len());
        chunk.f.resize(b, 0.0);
        weigh(grad, &chunk.j[a..b], &chunk.r[a..b], &mut chunk.f[a..b]);
    }
}

/// Largest |b − a| over the particles.
fn largest_displacement(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.par_iter()
        .zip(b)
        .map(|(a, b)| (b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2))
        .reduce(|| 0.0, f64::max)
        .sqrt()
}

/// `out[k] = weight(js[k], |rs[k]|²)`. With AVX2 (detected at run time) the
/// loop runs four pairs per instruction; IEEE square roots and divisions give
/// the same bits in any lane width, so results do not depend on the machine.
#[inline(always)]
fn weigh<T, W: Fn(usize, f64) -> T>(weight: &W, js: &[u32], rs: &[[f64; 2]], out: &mut [T]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { weigh_avx2(weight, js, rs, out) };
        return;
    }
    weigh_portable(weight, js, rs, out);
}

#[inline(always)]
fn weigh_portable<T, W: Fn(usize, f64) -> T>(
    weight: &W,
    js: &[u32],
    rs: &[[f64; 2]],
    out: &mut [T],
) {
    for ((w, &j), r) in out.iter_mut().zip(js).zip(rs) {
        *w = weight(j as usize, r[0] * r[0] + r[1] * r[1]);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn weigh_avx2<T, W: Fn(usize, f64) -> T>(weight: &W, js: &[u32], rs: &[[f64; 2]], out: &mut [T]) {
    weigh_portable(weight, js, rs, out);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Small deterministic generator (xorshift) so tests need no crate.
    pub(crate) struct Rng(u64);
    impl Rng {
        pub(crate) fn new(seed: u64) -> Self {
            Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
        }
        pub(crate) fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn brute(pos: &[[f64; 2]], i: usize, support: f64, period: [Option<f64>; 2]) -> Vec<usize> {
        let mut out = Vec::new();
        for (j, pj) in pos.iter().enumerate() {
            let mut r = [pos[i][0] - pj[0], pos[i][1] - pj[1]];
            for a in 0..2 {
                if let Some(l) = period[a] {
                    r[a] -= l * (r[a] / l).round();
                }
            }
            if r[0] * r[0] + r[1] * r[1] < support * support {
                out.push(j);
            }
        }
        out
    }

    #[test]
    fn weighed_pairs_carry_the_kernels_gradient_factor_of_their_separation() {
        use crate::kernel::{CubicSpline, Kernel};
        let k = CubicSpline::new(0.05);
        // Without a skin, and with one and moves below half of it (the pairs
        // picked from the binning's candidates); bounded and periodic.
        for skin in [0.0, 0.02] {
            for period in [[None, None], [Some(1.0), Some(0.8)]] {
                let mut rng = Rng::new(11);
                let pos: Vec<[f64; 2]> = (0..1200)
                    .map(|_| [rng.uniform() * 1.0, rng.uniform() * 0.8])
                    .collect();
                let mut cells =
                    CellList::with_skin([0.0, 0.0], [1.0, 0.8], k.support(), skin, period);
                let order = cells.sort_order(&pos).to_vec();
                let sorted: Vec<[f64; 2]> = order.iter().map(|&o| pos[o as usize]).collect();
                let moved: Vec<[f64; 2]> = sorted
                    .iter()
                    .map(|p| {
                        let step = 0.3 * skin;
                        [
                            p[0] + step * (rng.uniform() - 0.5),
                            p[1] + step * (rng.uniform() - 0.5),
                        ]
                    })
                    .collect();
                cells.build_weighed_pairs(&moved, &k);
                let listed: Vec<Vec<(usize, [u64; 2])>> = (0..moved.len())
                    .map(|i| {
                        let mut pairs = Vec::new();
                        cells.for_each_neighbour_gradient(i, |j, r, r2, g| {
                            assert_eq!(g.to_bits(), k.grad_factor(r2.sqrt()).to_bits(), "{i}, {j}");
                            pairs.push((j, r.map(f64::to_bits)));
                        });
                        pairs
                    })
                    .collect();
                // The same pairs as the unweighed list.
                cells.build_pairs(&moved);
                for (i, pairs) in listed.iter().enumerate() {
                    let mut again = Vec::new();
                    cells.for_each_neighbour(i, |j, r, _| again.push((j, r.map(f64::to_bits))));
                    assert_eq!(&again, pairs, "particle {i}, skin {skin}");
                }
                check_against_brute_force(&cells, &moved, k.support(), period);
            }
        }
    }

    #[test]
    #[should_panic(expected = "before build_weighed_pairs")]
    fn unweighed_pairs_refuse_to_give_a_gradient_factor() {
        let pos = vec![[0.1, 0.1], [0.15, 0.1]];
        let mut cells = CellList::new([0.0, 0.0], [1.0, 1.0], 0.2, [None, None]);
        let order = cells.sort_order(&pos).to_vec();
        let sorted: Vec<[f64; 2]> = order.iter().map(|&o| pos[o as usize]).collect();
        cells.build_pairs(&sorted);
        cells.for_each_neighbour_gradient(0, |_, _, _, _| {});
    }

    fn check(period: [Option<f64>; 2]) {
        let mut rng = Rng::new(7);
        let pos: Vec<[f64; 2]> = (0..1500)
            .map(|_| [rng.uniform() * 1.0, rng.uniform() * 0.8])
            .collect();
        let support = 0.11;
        let mut cells = CellList::new([0.0, 0.0], [1.0, 0.8], support, period);
        let order = cells.sort_order(&pos).to_vec();
        let sorted: Vec<[f64; 2]> = order.iter().map(|&o| pos[o as usize]).collect();
        assert!(cells.check_sorted(&sorted));
        cells.build_pairs(&sorted);
        check_against_brute_force(&cells, &sorted, support, period);
    }

    /// Every particle's pairs (r_ij too, up to a period) and radius search
    /// against brute force at `pos`.
    fn check_against_brute_force(
        cells: &CellList,
        pos: &[[f64; 2]],
        support: f64,
        period: [Option<f64>; 2],
    ) {
        for i in 0..pos.len() {
            let mut found = Vec::new();
            cells.for_each_neighbour(i, |j, r, _| {
                for a in 0..2 {
                    let e = (pos[i][a] - pos[j][a] - r[a]).abs();
                    let image = period[a].is_some_and(|l| (e - l).abs() < 1e-12);
                    assert!(e < 1e-12 || image, "r of pair {i}, {j}");
                }
                found.push(j)
            });
            found.sort();
            assert_eq!(found, brute(pos, i, support, period), "particle {i}");
            let mut within = Vec::new();
            cells.for_each_within(pos, pos[i], 0.25, |j, _| within.push(j));
            within.sort();
            assert_eq!(within, brute(pos, i, 0.25, period), "radius search {i}");
        }
    }

    /// A skinned list after moves below half the skin (no new binning): the
    /// pairs and the radius searches at the moved positions.
    fn check_skin(period: [Option<f64>; 2]) {
        let mut rng = Rng::new(11);
        let pos: Vec<[f64; 2]> = (0..1500)
            .map(|_| [rng.uniform() * 1.0, rng.uniform() * 0.8])
            .collect();
        let (support, skin) = (0.11, 0.02);
        let mut cells = CellList::with_skin([0.0, 0.0], [1.0, 0.8], support, skin, period);
        let order = cells.sort_order(&pos).to_vec();
        let mut moved: Vec<[f64; 2]> = order.iter().map(|&o| pos[o as usize]).collect();
        cells.build_pairs(&moved);
        for step in 0..3 {
            // Not wrapped: a particle that crosses a period has moved by it,
            // and the binning would not hold.
            for p in &mut moved {
                // At most 0.1 skin per axis and step, 0.43 skin in all over
                // the three steps: under half the skin.
                let d = [rng.uniform() - 0.5, rng.uniform() - 0.5];
                *p = [p[0] + 0.2 * skin * d[0], p[1] + 0.2 * skin * d[1]];
            }
            assert!(cells.binning_holds(&moved), "step {step}");
            cells.build_pairs(&moved);
            check_against_brute_force(&cells, &moved, support, period);
        }
        moved[0][0] += 0.6 * skin;
        assert!(
            !cells.binning_holds(&moved),
            "moved more than half the skin"
        );
    }

    #[test]
    fn skinned_neighbour_list_equals_brute_force_after_moves_below_half_the_skin() {
        check_skin([None, None]);
        check_skin([Some(1.0), Some(0.8)]);
    }

    #[test]
    fn neighbour_search_equals_brute_force_on_random_particles() {
        check([None, None]);
    }

    #[test]
    fn neighbour_search_equals_brute_force_with_periodic_images() {
        check([Some(1.0), Some(0.8)]);
        check([Some(1.0), None]);
    }
}
