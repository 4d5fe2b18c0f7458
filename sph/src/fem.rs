//! Pressure Poisson equation by finite elements on a fixed structured grid of
//! 8-node serendipity quadrilaterals (DESIGN.md §2, steps 4–5; thesis ch. 5 and
//! Appendix B).
//!
//! [`Q8Grid`] is the mesh: a rectangle split into `nex × ney` equal elements
//! whose nodes are the element corners and mid-sides, i.e. the
//! (2nex+1) × (2ney+1) lattice of half-element spacing without the element
//! centres. It locates points and evaluates a nodal field and its gradient
//! from the element's shape functions (the grid → particle step).
//!
//! [`PoissonSolver`] assembles the Galerkin stiffness K = ∫∇Nₐ·∇N_b dΩ
//! (3 × 3 Gauss, exact on rectangles; the consistent mass M = ∫Nₐ N_b dΩ is
//! applied element by element, every element's being the same), factors
//! K once with faer's sparse Cholesky, and then solves ∇²p = s with
//! ∂p/∂n = 0 on the whole boundary by back-substitution only: the grid never
//! moves, so K never changes (the speed argument of the method).

use std::time::{Duration, Instant};

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::solvers::LltError;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{CreationError, FaerError, SparseColMat, Triplet};
use faer::{ColMut, Conj, Par, Side};
use thiserror::Error;

/// Nodes of one serendipity element.
pub const NODES_PER_ELEMENT: usize = 8;

/// Reference coordinates (ξₐ, ηₐ) of the element nodes: the four corners
/// counter-clockwise from (−1, −1), then the mid-sides of the bottom, right,
/// top and left edges.
pub const Q8_NODE_COORDINATES: [[f64; 2]; NODES_PER_ELEMENT] = [
    [-1.0, -1.0],
    [1.0, -1.0],
    [1.0, 1.0],
    [-1.0, 1.0],
    [0.0, -1.0],
    [1.0, 0.0],
    [0.0, 1.0],
    [-1.0, 0.0],
];

/// 3-point Gauss–Legendre rule on [−1, 1] (points, weights): exact for
/// polynomials of degree 5, hence for the Q8 stiffness and mass integrands on
/// rectangles (degree ≤ 4 in each reference coordinate).
const GAUSS_3: ([f64; 3], [f64; 3]) = (
    [-0.774_596_669_241_483_4, 0.0, 0.774_596_669_241_483_4],
    [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0],
);

/// Errors of grid construction and of the Poisson solver.
#[derive(Debug, Error)]
pub enum FemError {
    /// Fewer than one element in a direction.
    #[error("a Q8 grid needs at least one element per direction, got {nex} × {ney}")]
    GridTooSmall {
        /// Elements requested along x.
        nex: usize,
        /// Elements requested along y.
        ney: usize,
    },
    /// Node count does not fit the index type.
    #[error("a {nex} × {ney} Q8 grid has too many nodes to index")]
    GridTooLarge {
        /// Elements requested along x.
        nex: usize,
        /// Elements requested along y.
        ney: usize,
    },
    /// Origin not finite, or a side length not positive and finite.
    #[error(
        "a Q8 grid needs a finite origin and positive finite sizes, got origin {origin:?}, size {size:?}"
    )]
    InvalidGeometry {
        /// Lower-left corner requested.
        origin: [f64; 2],
        /// Side lengths requested.
        size: [f64; 2],
    },
    /// A nodal array does not have one value per grid node.
    #[error("{what} has {actual} values, the grid has {expected} nodes")]
    LengthMismatch {
        /// Which array.
        what: &'static str,
        /// Node count of the grid.
        expected: usize,
        /// Length passed.
        actual: usize,
    },
    /// Building a sparse matrix from its triplets failed.
    #[error("assembling the sparse {0} matrix failed")]
    Assembly(&'static str, #[source] CreationError),
    /// The symbolic Cholesky analysis failed (memory, index overflow).
    #[error("symbolic Cholesky factorisation of the stiffness matrix failed")]
    SymbolicFactorization(#[source] FaerError),
    /// The numeric Cholesky factorisation failed (matrix not positive definite).
    #[error("numeric Cholesky factorisation of the stiffness matrix failed")]
    NumericFactorization(#[source] LltError),
    /// An MLS support radius too small for every point of the grid to have a
    /// sample inside it.
    #[error(
        "MLS radius {radius} must be finite and larger than half the element diagonal, {min_radius}"
    )]
    MlsRadiusTooSmall {
        /// Radius requested.
        radius: f64,
        /// Half the element diagonal: no point of the grid is farther from a
        /// grid node.
        min_radius: f64,
    },
    /// More sub-nodes requested than can be stored.
    #[error("{subdivisions} × {subdivisions} sub-nodes per element are too many to store")]
    TooManySubNodes {
        /// Sub-nodes per element side requested.
        subdivisions: usize,
    },
    /// A workspace could not be allocated.
    #[error("out of memory allocating the Cholesky workspace")]
    OutOfMemory,
}

/// Q8 serendipity shape functions Nₐ(ξ, η), node order of
/// [`Q8_NODE_COORDINATES`]:
/// corners ¼(1+ξξₐ)(1+ηηₐ)(ξξₐ+ηηₐ−1), mid-sides ½(1−ξ²)(1+ηηₐ) or
/// ½(1+ξξₐ)(1−η²).
#[inline]
pub fn q8_shape_functions(xi: f64, eta: f64) -> [f64; NODES_PER_ELEMENT] {
    std::array::from_fn(|a| {
        let [xa, ya] = Q8_NODE_COORDINATES[a];
        if a < 4 {
            0.25 * (1.0 + xi * xa) * (1.0 + eta * ya) * (xi * xa + eta * ya - 1.0)
        } else if xa == 0.0 {
            0.5 * (1.0 - xi * xi) * (1.0 + eta * ya)
        } else {
            0.5 * (1.0 + xi * xa) * (1.0 - eta * eta)
        }
    })
}

/// Reference derivatives (∂Nₐ/∂ξ, ∂Nₐ/∂η) of [`q8_shape_functions`].
#[inline]
pub fn q8_shape_derivatives(xi: f64, eta: f64) -> [[f64; 2]; NODES_PER_ELEMENT] {
    std::array::from_fn(|a| {
        let [xa, ya] = Q8_NODE_COORDINATES[a];
        if a < 4 {
            [
                0.25 * xa * (1.0 + eta * ya) * (2.0 * xi * xa + eta * ya),
                0.25 * ya * (1.0 + xi * xa) * (xi * xa + 2.0 * eta * ya),
            ]
        } else if xa == 0.0 {
            [-xi * (1.0 + eta * ya), 0.5 * ya * (1.0 - xi * xi)]
        } else {
            [0.5 * xa * (1.0 - eta * eta), -eta * (1.0 + xi * xa)]
        }
    })
}

/// Element matrix of the Q8 rectangle `h = [hx, hy]`, ∫ f(Nₐ, N_b) dΩ by
/// 3 × 3 Gauss, with `integrand(N, ∇N, a, b)` in physical coordinates.
fn q8_element_matrix(
    h: [f64; 2],
    integrand: impl Fn(&[f64; 8], &[[f64; 2]; 8], usize, usize) -> f64,
) -> [[f64; 8]; 8] {
    let (points, weights) = GAUSS_3;
    let jacobian = 0.25 * h[0] * h[1];
    let mut matrix = [[0.0; 8]; 8];
    for (xi, wx) in points.iter().zip(weights) {
        for (eta, wy) in points.iter().zip(weights) {
            let shape = q8_shape_functions(*xi, *eta);
            let gradients = q8_shape_derivatives(*xi, *eta)
                .map(|[dxi, deta]| [2.0 * dxi / h[0], 2.0 * deta / h[1]]);
            for (a, row) in matrix.iter_mut().enumerate() {
                for (b, entry) in row.iter_mut().enumerate() {
                    *entry += wx * wy * jacobian * integrand(&shape, &gradients, a, b);
                }
            }
        }
    }
    matrix
}

/// Element stiffness ∫∇Nₐ·∇N_b dΩ of a Q8 rectangle of sides `h`.
pub fn q8_stiffness(h: [f64; 2]) -> [[f64; 8]; 8] {
    q8_element_matrix(h, |_, g, a, b| g[a][0] * g[b][0] + g[a][1] * g[b][1])
}

/// Element consistent mass ∫Nₐ N_b dΩ of a Q8 rectangle of sides `h`.
pub fn q8_mass(h: [f64; 2]) -> [[f64; 8]; 8] {
    q8_element_matrix(h, |n, _, a, b| n[a] * n[b])
}

/// Structured grid of Q8 serendipity elements over a rectangle.
///
/// Elements are numbered row by row, e = ey·nex + ex. Nodes are numbered row
/// by row over the half-spacing lattice (i, j), i ∈ 0..=2nex, j ∈ 0..=2ney,
/// skipping the element centres (i and j both odd): an even row j holds
/// 2nex+1 nodes, an odd row nex+1, so the stiffness bandwidth is about 3nex.
#[derive(Debug, Clone, PartialEq)]
pub struct Q8Grid {
    origin: [f64; 2],
    size: [f64; 2],
    elements: [usize; 2],
    element_size: [f64; 2],
    node_count: usize,
}

impl Q8Grid {
    /// Grid over `[origin, origin + size]` with `nex × ney` equal elements.
    pub fn new(origin: [f64; 2], size: [f64; 2], nex: usize, ney: usize) -> Result<Self, FemError> {
        if nex == 0 || ney == 0 {
            return Err(FemError::GridTooSmall { nex, ney });
        }
        let geometry_ok =
            origin.iter().all(|v| v.is_finite()) && size.iter().all(|v| v.is_finite() && *v > 0.0);
        if !geometry_ok {
            return Err(FemError::InvalidGeometry { origin, size });
        }
        // (ney+1)(2nex+1) + ney(nex+1) nodes; the symbolic factorisation also
        // needs the stiffness nonzeros (≲ 21 per node) to be indexable.
        let node_count = (ney + 1)
            .checked_mul(2 * nex + 1)
            .and_then(|even_rows| Some((even_rows, ney.checked_mul(nex + 1)?)))
            .and_then(|(even_rows, odd_rows)| even_rows.checked_add(odd_rows))
            .filter(|n| {
                n.checked_mul(32)
                    .is_some_and(|nnz| nnz <= isize::MAX as usize)
            })
            .ok_or(FemError::GridTooLarge { nex, ney })?;
        Ok(Self {
            origin,
            size,
            elements: [nex, ney],
            element_size: [size[0] / nex as f64, size[1] / ney as f64],
            node_count,
        })
    }

    /// Lower-left corner of the grid.
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    /// Side lengths of the grid.
    pub fn size(&self) -> [f64; 2] {
        self.size
    }

    /// Elements along x and y, `[nex, ney]`.
    pub fn elements_per_side(&self) -> [usize; 2] {
        self.elements
    }

    /// Element side lengths `[hx, hy]`.
    pub fn element_size(&self) -> [f64; 2] {
        self.element_size
    }

    /// Number of nodes (corners and mid-sides).
    pub fn node_count(&self) -> usize {
        self.node_count
    }

    /// Number of elements.
    pub fn element_count(&self) -> usize {
        self.elements[0] * self.elements[1]
    }

    /// Nodes in one even lattice row (corners and bottom/top mid-sides).
    fn even_row_len(&self) -> usize {
        2 * self.elements[0] + 1
    }

    /// Nodes in one even plus one odd lattice row.
    fn row_pair_len(&self) -> usize {
        3 * self.elements[0] + 2
    }

    /// Node number of lattice point (i, j) (not both odd).
    #[inline]
    fn lattice_node(&self, i: usize, j: usize) -> usize {
        let pair = (j / 2) * self.row_pair_len();
        if j.is_multiple_of(2) {
            pair + i
        } else {
            pair + self.even_row_len() + i / 2
        }
    }

    /// The element sides on the box boundary, each with its three nodes (end,
    /// mid-side, end), outward unit normal and length.
    pub fn boundary_edges(&self) -> Vec<BoundaryEdge> {
        let (ni, nj) = (2 * self.elements[0], 2 * self.elements[1]);
        let [hx, hy] = self.element_size;
        let mut edges = Vec::with_capacity(2 * (self.elements[0] + self.elements[1]));
        for k in 0..self.elements[0] {
            let i = 2 * k;
            edges.push(BoundaryEdge {
                nodes: [0, 1, 2].map(|d| self.lattice_node(i + d, 0)),
                normal: [0.0, -1.0],
                length: hx,
            });
            edges.push(BoundaryEdge {
                nodes: [0, 1, 2].map(|d| self.lattice_node(i + d, nj)),
                normal: [0.0, 1.0],
                length: hx,
            });
        }
        for k in 0..self.elements[1] {
            let j = 2 * k;
            edges.push(BoundaryEdge {
                nodes: [0, 1, 2].map(|d| self.lattice_node(0, j + d)),
                normal: [-1.0, 0.0],
                length: hy,
            });
            edges.push(BoundaryEdge {
                nodes: [0, 1, 2].map(|d| self.lattice_node(ni, j + d)),
                normal: [1.0, 0.0],
                length: hy,
            });
        }
        edges
    }

    /// Position of node `n`.
    ///
    /// # Panics
    /// If `n >= self.node_count()`.
    pub fn node_position(&self, n: usize) -> [f64; 2] {
        assert!(n < self.node_count, "node {n} out of range");
        let pair = n / self.row_pair_len();
        let rest = n % self.row_pair_len();
        let (i, j) = if rest < self.even_row_len() {
            (rest, 2 * pair)
        } else {
            (2 * (rest - self.even_row_len()), 2 * pair + 1)
        };
        [
            self.origin[0] + 0.5 * self.element_size[0] * i as f64,
            self.origin[1] + 0.5 * self.element_size[1] * j as f64,
        ]
    }

    /// Positions of all nodes, in node order (for the particle → node step).
    pub fn node_positions(&self) -> Vec<[f64; 2]> {
        (0..self.node_count)
            .map(|n| self.node_position(n))
            .collect()
    }

    /// Nodes of element `e`, in the order of [`Q8_NODE_COORDINATES`].
    ///
    /// # Panics
    /// If `e >= self.element_count()`.
    #[inline]
    pub fn element_nodes(&self, e: usize) -> [usize; NODES_PER_ELEMENT] {
        assert!(e < self.element_count(), "element {e} out of range");
        let i0 = 2 * (e % self.elements[0]) + 1;
        let j0 = 2 * (e / self.elements[0]) + 1;
        Q8_NODE_COORDINATES.map(|[xa, ya]| {
            self.lattice_node(
                i0.wrapping_add_signed(xa as isize),
                j0.wrapping_add_signed(ya as isize),
            )
        })
    }

    /// Element containing `p` and the reference coordinates (ξ, η) ∈ [−1, 1]²
    /// of `p` in it. A point outside the rectangle is first clamped onto its
    /// boundary, so a particle a hair outside uses the boundary element.
    #[inline]
    pub fn locate(&self, p: [f64; 2]) -> (usize, f64, f64) {
        let [(ex, xi), (ey, eta)] = std::array::from_fn(|k| {
            let n = self.elements[k];
            let u = ((p[k] - self.origin[k]) / self.element_size[k]).clamp(0.0, n as f64);
            // `as usize` saturates (NaN → 0), `min` keeps u = n in the last element.
            let element = (u.floor() as usize).min(n - 1);
            (element, 2.0 * (u - element as f64) - 1.0)
        });
        (ey * self.elements[0] + ex, xi, eta)
    }

    /// Value at `p` of the nodal field `field` (clamped into the grid as in
    /// [`Self::locate`]).
    ///
    /// # Panics
    /// If `field` has fewer than `self.node_count()` values.
    #[inline]
    pub fn interpolate(&self, field: &[f64], p: [f64; 2]) -> f64 {
        let (e, xi, eta) = self.locate(p);
        value_in(field, &self.element_nodes(e), xi, eta)
    }

    /// Gradient at `p` of the nodal field `field` from the element's
    /// shape-function gradients (clamped into the grid as in
    /// [`Self::locate`]). No allocation; `&self` only, so it can run on many
    /// threads.
    ///
    /// # Panics
    /// If `field` has fewer than `self.node_count()` values.
    #[inline]
    pub fn gradient(&self, field: &[f64], p: [f64; 2]) -> [f64; 2] {
        let (e, xi, eta) = self.locate(p);
        self.gradient_in(field, &self.element_nodes(e), xi, eta)
    }

    /// [`Self::interpolate`] and [`Self::gradient`] at `p` together, the
    /// element found once (the same values).
    #[inline]
    pub fn value_and_gradient(&self, field: &[f64], p: [f64; 2]) -> (f64, [f64; 2]) {
        let (e, xi, eta) = self.locate(p);
        let nodes = self.element_nodes(e);
        (
            value_in(field, &nodes, xi, eta),
            self.gradient_in(field, &nodes, xi, eta),
        )
    }

    /// ∇ of `field` at (ξ, η) in the element of `nodes`.
    #[inline(always)]
    fn gradient_in(
        &self,
        field: &[f64],
        nodes: &[usize; NODES_PER_ELEMENT],
        xi: f64,
        eta: f64,
    ) -> [f64; 2] {
        let derivatives = q8_shape_derivatives(xi, eta);
        let mut reference = [0.0; 2];
        for (&n, [dxi, deta]) in nodes.iter().zip(derivatives) {
            reference[0] += dxi * field[n];
            reference[1] += deta * field[n];
        }
        [
            2.0 * reference[0] / self.element_size[0],
            2.0 * reference[1] / self.element_size[1],
        ]
    }
}

/// `field` at (ξ, η) in the element of `nodes`.
#[inline(always)]
fn value_in(field: &[f64], nodes: &[usize; NODES_PER_ELEMENT], xi: f64, eta: f64) -> f64 {
    let shape = q8_shape_functions(xi, eta);
    nodes
        .iter()
        .zip(shape)
        .map(|(&n, weight)| weight * field[n])
        .sum()
}

/// Wall-clock time of each setup stage of a [`PoissonSolver`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetupTimings {
    /// Element matrices and global sparse K and M.
    pub assembly: Duration,
    /// Fill-reducing ordering and symbolic Cholesky analysis of K.
    pub symbolic_factorization: Duration,
    /// Numeric Cholesky factorisation of K.
    pub numeric_factorization: Duration,
}

/// What one [`PoissonSolver::solve`] had to change to make the problem
/// well posed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoissonSolveReport {
    /// Mean source ∫s dΩ / |Ω| that was subtracted (the discrete net source).
    pub mean_source_removed: f64,
}

/// Galerkin Q8 solver of ∇²p = s with ∂p/∂n = 0 on every side, K factored
/// once.
///
/// The pure Neumann stiffness K is singular, its null space the constants.
/// It is made definite by **pinning one reference node** (node 0, the
/// lower-left corner): its row and column are replaced by the diagonal entry
/// alone and its right-hand side set to zero. Once the right-hand side sums
/// to zero the dropped equation is implied by the others (the rows of K sum
/// to zero), so the pinned system gives an exact solution of the singular
/// one; the constant is then fixed by shifting p to zero mean, ∫p dΩ = 0.
pub struct PoissonSolver {
    grid: Q8Grid,
    /// The element consistent mass matrix, the same for every element of
    /// the uniform grid: M s is summed element by element, with no global
    /// M stored (21 entries at a corner node, 13 at a mid-side one: about
    /// 140 bytes a particle as a sparse matrix).
    element_mass: [[f64; NODES_PER_ELEMENT]; NODES_PER_ELEMENT],
    /// M s of the last solve (work array).
    mass_times_source: Vec<f64>,
    /// ∫Nᵢ dΩ = Σⱼ Mᵢⱼ for every node (negative at Q8 corners).
    node_weights: Vec<f64>,
    symbolic: SymbolicCholesky<u32>,
    factor_values: Vec<f64>,
    solve_workspace: MemBuffer,
    factorizations: usize,
    timings: SetupTimings,
}

impl PoissonSolver {
    /// The reference node whose value is pinned before the back-substitution.
    pub const PINNED_NODE: usize = 0;

    /// Assembles K and M on `grid` and factors K (once, for the lifetime of
    /// the solver).
    pub fn new(grid: &Q8Grid) -> Result<Self, FemError> {
        let start = Instant::now();
        let h = grid.element_size();
        let stiffness = assemble(grid, &q8_stiffness(h), Some(Self::PINNED_NODE))
            .map_err(|e| FemError::Assembly("stiffness", e))?;
        let element_mass = q8_mass(h);
        // ∫Nᵢ dΩ = (M 1)ᵢ.
        let mut node_weights = vec![0.0; grid.node_count()];
        mass_times(
            grid,
            &element_mass,
            &vec![1.0; grid.node_count()],
            &mut node_weights,
        );
        let assembled = Instant::now();

        let symbolic = factorize_symbolic_cholesky(
            stiffness.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            // The simplicial factor: its back-substitution, the one done every
            // solve, is 16-29 % faster than the supernodal one's on these
            // Q8 grids (5.9 -> 4.2 ms at 40 000 particles; 26.6 -> 22.2 and
            // 26.0 -> 19.8 in two runs at 160 000), for a slower
            // factorisation, done once a run.
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SIMPLICIAL,
                ..Default::default()
            },
        )
        .map_err(FemError::SymbolicFactorization)?;
        let analysed = Instant::now();

        let mut solver = Self {
            grid: grid.clone(),
            element_mass,
            mass_times_source: vec![0.0; grid.node_count()],
            node_weights,
            factor_values: Vec::new(),
            solve_workspace: MemBuffer::try_new(
                symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
            )
            .map_err(|_| FemError::OutOfMemory)?,
            symbolic,
            factorizations: 0,
            timings: SetupTimings {
                assembly: assembled - start,
                symbolic_factorization: analysed - assembled,
                numeric_factorization: Duration::ZERO,
            },
        };
        let factor_start = Instant::now();
        solver.factorize(&stiffness)?;
        solver.timings.numeric_factorization = factor_start.elapsed();
        Ok(solver)
    }

    /// Numeric Cholesky factorisation of the pinned stiffness matrix.
    /// Sequential, so that the factor does not depend on the thread count.
    fn factorize(&mut self, stiffness: &SparseColMat<u32, f64>) -> Result<(), FemError> {
        self.factor_values = vec![0.0; self.symbolic.len_val()];
        let mut workspace = MemBuffer::try_new(
            self.symbolic
                .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        )
        .map_err(|_| FemError::OutOfMemory)?;
        self.symbolic
            .factorize_numeric_llt(
                &mut self.factor_values,
                stiffness.as_ref(),
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut workspace),
                Default::default(),
            )
            .map_err(FemError::NumericFactorization)?;
        self.factorizations += 1;
        Ok(())
    }

    /// Solves ∇²p = s, ∂p/∂n = 0, for nodal source values `source`, writing
    /// nodal pressures with ∫p dΩ = 0 into `out`.
    ///
    /// Weak form K p = −M s. A pure Neumann problem has a solution only if
    /// ∫s dΩ = ∮∂p/∂n ds = 0; physically, a net source would be fluid created
    /// or destroyed inside a closed box. The discrete net source (from SPH
    /// divergence and particle → node interpolation errors) is removed by
    /// subtracting the mean source s̄ = ∫s dΩ/|Ω| before the solve, so that the
    /// right-hand side −M(s − s̄) sums to zero up to round-off; s̄ is
    /// returned in the report.
    ///
    /// Sequential faer routines and a preallocated workspace: no allocation,
    /// and the result is bit-identical whatever the thread count.
    pub fn solve(
        &mut self,
        source: &[f64],
        out: &mut [f64],
    ) -> Result<PoissonSolveReport, FemError> {
        self.solve_with_load(source, None, out)
    }

    /// As [`PoissonSolver::solve`], with an inhomogeneous Neumann condition:
    /// `boundary_load` = ∮ Nᵢ ∂p/∂n ds (see [`add_boundary_load`]) is added to
    /// the right-hand side, K p = −M s + b. Compatibility (∫s dΩ = ∮∂p/∂n ds)
    /// is restored by removing a uniform source, as in `solve`.
    pub fn solve_with_load(
        &mut self,
        source: &[f64],
        boundary_load: Option<&[f64]>,
        out: &mut [f64],
    ) -> Result<PoissonSolveReport, FemError> {
        let nodes = self.grid.node_count();
        let load_len = boundary_load.map_or(nodes, <[f64]>::len);
        for (what, len) in [
            ("source", source.len()),
            ("boundary load", load_len),
            ("pressure output", out.len()),
        ] {
            if len != nodes {
                return Err(FemError::LengthMismatch {
                    what,
                    expected: nodes,
                    actual: len,
                });
            }
        }
        let area = self.grid.size()[0] * self.grid.size()[1];
        let net_flux = boundary_load.map_or(0.0, |b| b.iter().sum::<f64>());
        let mean_source = (weighted_sum(&self.node_weights, source) - net_flux) / area;

        // out = −M (s − s̄) + b.
        let ms = &mut self.mass_times_source;
        mass_times(&self.grid, &self.element_mass, source, ms);
        for (j, (b, w)) in out.iter_mut().zip(&self.node_weights).enumerate() {
            *b = mean_source * w - ms[j] + boundary_load.map_or(0.0, |l| l[j]);
        }
        out[Self::PINNED_NODE] = 0.0;

        LltRef::new(&self.symbolic, &self.factor_values).solve_in_place_with_conj(
            Conj::No,
            ColMut::from_slice_mut(out).as_mat_mut(),
            Par::Seq,
            MemStack::new(&mut self.solve_workspace),
        );

        let mean_pressure = weighted_sum(&self.node_weights, out) / area;
        for p in out.iter_mut() {
            *p -= mean_pressure;
        }
        Ok(PoissonSolveReport {
            mean_source_removed: mean_source,
        })
    }

    /// The grid the solver was built on.
    pub fn grid(&self) -> &Q8Grid {
        &self.grid
    }

    /// Number of unknowns (one per node, the pinned one included).
    pub fn unknown_count(&self) -> usize {
        self.grid.node_count()
    }

    /// Stored entries of the Cholesky factor (a measure of its memory and of
    /// the cost of one solve).
    pub fn factor_nonzeros(&self) -> usize {
        self.factor_values.len()
    }

    /// How many numeric factorisations this solver has done: always 1, since
    /// K depends on the fixed grid only.
    pub fn factorizations(&self) -> usize {
        self.factorizations
    }

    /// Wall-clock time of assembly and factorisation.
    pub fn setup_timings(&self) -> SetupTimings {
        self.timings
    }

    /// ∫Nᵢ dΩ for every node, so that Σᵢ wᵢ fᵢ = ∫f_h dΩ.
    pub fn node_weights(&self) -> &[f64] {
        &self.node_weights
    }
}

/// One element side on the boundary of the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundaryEdge {
    /// End node, mid-side node, end node.
    pub nodes: [usize; 3],
    /// Outward unit normal.
    pub normal: [f64; 2],
    /// Length of the side.
    pub length: f64,
}

/// Adds ∮ Nᵢ g ds to `load` for a flux g that is quadratic along each edge,
/// given by its values at the edge's three nodes (1D quadratic mass matrix
/// L/30 [[4, 2, −1], [2, 16, 2], [−1, 2, 4]]).
pub fn add_boundary_load(edges: &[BoundaryEdge], flux: &[[f64; 3]], load: &mut [f64]) {
    const EDGE_MASS: [[f64; 3]; 3] = [[4.0, 2.0, -1.0], [2.0, 16.0, 2.0], [-1.0, 2.0, 4.0]];
    for (edge, g) in edges.iter().zip(flux) {
        for (row, &node) in EDGE_MASS.iter().zip(&edge.nodes) {
            let integral: f64 = row.iter().zip(g).map(|(m, g)| m * g).sum();
            load[node] += edge.length / 30.0 * integral;
        }
    }
}

/// Σᵢ wᵢ fᵢ.
fn weighted_sum(weights: &[f64], field: &[f64]) -> f64 {
    weights.iter().zip(field).map(|(w, f)| w * f).sum()
}

/// out = M s for the global consistent mass matrix M, summed element by
/// element from the uniform grid's one element matrix (no global M stored).
fn mass_times(
    grid: &Q8Grid,
    element_mass: &[[f64; NODES_PER_ELEMENT]; NODES_PER_ELEMENT],
    s: &[f64],
    out: &mut [f64],
) {
    out.fill(0.0);
    for e in 0..grid.element_count() {
        let nodes = grid.element_nodes(e);
        for (row, &a) in element_mass.iter().zip(&nodes) {
            out[a] += row.iter().zip(&nodes).map(|(m, &b)| m * s[b]).sum::<f64>();
        }
    }
}

/// Lower triangle (row ≥ column, all that a Cholesky factorisation with
/// `Side::Lower` reads) of the global matrix assembled from the uniform
/// element matrix `element`. With
/// `pinned = Some(r)`, row and column r keep only their diagonal entry.
fn assemble(
    grid: &Q8Grid,
    element: &[[f64; 8]; 8],
    pinned: Option<usize>,
) -> Result<SparseColMat<u32, f64>, CreationError> {
    // 32-bit indices: half the memory of the factor's row indices (the
    // largest array of a run). faer refuses a matrix or factor with more
    // than 2³¹ − 1 entries (IndexOverflow, an error of the solver's setup).
    let index =
        |n: usize| u32::try_from(n).map_err(|_| CreationError::Generic(FaerError::IndexOverflow));
    // At most the 36 entries of an element's lower triangle.
    let mut triplets = Vec::with_capacity(grid.element_count() * 36);
    for e in 0..grid.element_count() {
        let nodes = grid.element_nodes(e);
        for (row, &i) in element.iter().zip(&nodes) {
            for (&value, &j) in row.iter().zip(&nodes) {
                let touches_pin = pinned.is_some_and(|r| (i == r) != (j == r));
                if i >= j && !touches_pin {
                    triplets.push(Triplet::new(index(i)?, index(j)?, value));
                }
            }
        }
    }
    SparseColMat::try_new_from_triplets(grid.node_count(), grid.node_count(), &triplets)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mls::tests::TestRng;

    /// p = c₀ + c₁x + c₂y + c₃x² + c₄xy + c₅y² and its gradient.
    fn quadratic(c: &[f64; 6], p: [f64; 2]) -> (f64, [f64; 2]) {
        let [x, y] = p;
        (
            c[0] + c[1] * x + c[2] * y + c[3] * x * x + c[4] * x * y + c[5] * y * y,
            [
                c[1] + 2.0 * c[3] * x + c[4] * y,
                c[2] + c[4] * x + 2.0 * c[5] * y,
            ],
        )
    }

    fn nodal_field(grid: &Q8Grid, f: impl Fn([f64; 2]) -> f64) -> Vec<f64> {
        grid.node_positions().into_iter().map(f).collect()
    }

    #[test]
    fn q8_shape_functions_are_a_partition_of_unity_and_kronecker_at_nodes() {
        for (a, [xa, ya]) in Q8_NODE_COORDINATES.iter().enumerate() {
            let n = q8_shape_functions(*xa, *ya);
            for (b, value) in n.iter().enumerate() {
                assert_eq!(*value, if a == b { 1.0 } else { 0.0 });
            }
        }
        let mut rng = TestRng::new(1);
        for _ in 0..100 {
            let (xi, eta) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
            assert!((q8_shape_functions(xi, eta).iter().sum::<f64>() - 1.0).abs() < 1e-14);
            let derivatives = q8_shape_derivatives(xi, eta);
            for k in 0..2 {
                assert!(derivatives.iter().map(|d| d[k]).sum::<f64>().abs() < 1e-14);
            }
            // Derivatives match central differences of the shape functions.
            let delta = 1e-6;
            let fx = (
                q8_shape_functions(xi + delta, eta),
                q8_shape_functions(xi - delta, eta),
            );
            let fy = (
                q8_shape_functions(xi, eta + delta),
                q8_shape_functions(xi, eta - delta),
            );
            for (a, [dxi, deta]) in derivatives.iter().enumerate() {
                assert!((dxi - (fx.0[a] - fx.1[a]) / (2.0 * delta)).abs() < 1e-8);
                assert!((deta - (fy.0[a] - fy.1[a]) / (2.0 * delta)).abs() < 1e-8);
            }
        }
    }

    #[test]
    fn q8_element_stiffness_annihilates_constants_and_mass_integrates_the_area() {
        let h = [0.3, 0.7];
        let stiffness = q8_stiffness(h);
        let mass = q8_mass(h);
        for a in 0..8 {
            assert!(stiffness[a].iter().sum::<f64>().abs() < 1e-13);
            for b in 0..8 {
                assert!((stiffness[a][b] - stiffness[b][a]).abs() < 1e-14);
                assert!((mass[a][b] - mass[b][a]).abs() < 1e-15);
            }
            // ∫Nₐ dΩ: −A/12 at corners, A/3 at mid-sides (serendipity).
            let expected = if a < 4 { -1.0 / 12.0 } else { 1.0 / 3.0 } * h[0] * h[1];
            assert!((mass[a].iter().sum::<f64>() - expected).abs() < 1e-15);
        }
        // ∫|∇x|² dΩ = A: the stiffness energy of the linear field x.
        let x: [f64; 8] = std::array::from_fn(|a| 0.5 * h[0] * Q8_NODE_COORDINATES[a][0]);
        let energy: f64 = (0..8)
            .map(|a| (0..8).map(|b| x[a] * stiffness[a][b] * x[b]).sum::<f64>())
            .sum();
        assert!((energy - h[0] * h[1]).abs() < 1e-14);
    }

    #[test]
    fn node_numbering_is_row_by_row_over_the_lattice_without_element_centres() {
        let grid = Q8Grid::new([-1.0, 2.0], [3.0, 1.0], 3, 2).unwrap();
        assert_eq!(grid.node_count(), 3 * 7 + 2 * 4);
        assert_eq!(grid.element_count(), 6);
        let [hx, hy] = grid.element_size();
        let mut seen = vec![false; grid.node_count()];
        for e in 0..grid.element_count() {
            let centre = [
                -1.0 + hx * (e % 3) as f64 + 0.5 * hx,
                2.0 + hy * (e / 3) as f64 + 0.5 * hy,
            ];
            for (&n, [xa, ya]) in grid.element_nodes(e).iter().zip(Q8_NODE_COORDINATES) {
                let p = grid.node_position(n);
                assert!((p[0] - (centre[0] + 0.5 * hx * xa)).abs() < 1e-14);
                assert!((p[1] - (centre[1] + 0.5 * hy * ya)).abs() < 1e-14);
                seen[n] = true;
            }
        }
        assert!(seen.iter().all(|s| *s));
        // Row by row: y never decreases, x increases within a row.
        let positions = grid.node_positions();
        for pair in positions.windows(2) {
            assert!(
                pair[1][1] > pair[0][1] || (pair[1][1] == pair[0][1] && pair[1][0] > pair[0][0])
            );
        }
        // Bandwidth: the nodes of one element span one row pair plus two.
        for e in 0..grid.element_count() {
            let nodes = grid.element_nodes(e);
            let spread = nodes.iter().max().unwrap() - nodes.iter().min().unwrap();
            assert_eq!(spread, 3 * 3 + 4);
        }
    }

    #[test]
    fn locate_clamps_points_just_outside_into_the_boundary_element() {
        let grid = Q8Grid::new([0.0, 0.0], [2.0, 1.0], 4, 2).unwrap();
        // Second element row, last column.
        assert_eq!(grid.locate([2.0 + 1e-12, 0.7]).0, 7);
        let (e, xi, eta) = grid.locate([-1e-9, 1.0 + 1e-9]);
        assert_eq!((e, xi, eta), (4, -1.0, 1.0));
        let (e, xi, eta) = grid.locate([1.25, 0.25]);
        assert_eq!(e, 2);
        assert!((xi - 0.0).abs() < 1e-14 && (eta - 0.0).abs() < 1e-14);
        // A non-finite point does not panic.
        let _ = grid.locate([f64::NAN, f64::INFINITY]);
    }

    #[test]
    fn q8_interpolate_and_gradient_are_exact_for_quadratics() {
        let grid = Q8Grid::new([-0.4, 1.3], [1.7, 0.9], 5, 3).unwrap();
        let mut rng = TestRng::new(11);
        for _ in 0..20 {
            let c: [f64; 6] = std::array::from_fn(|_| rng.range(-2.0, 2.0));
            let field = nodal_field(&grid, |p| quadratic(&c, p).0);
            for _ in 0..50 {
                let p = [rng.range(-0.4, 1.3), rng.range(1.3, 2.2)];
                let (value, gradient) = quadratic(&c, p);
                assert!((grid.interpolate(&field, p) - value).abs() < 1e-12);
                let g = grid.gradient(&field, p);
                assert!((g[0] - gradient[0]).abs() < 1e-11);
                assert!((g[1] - gradient[1]).abs() < 1e-11);
            }
        }
    }

    #[test]
    fn grid_and_solver_can_be_shared_across_threads() {
        fn shareable<T: Send + Sync>() {}
        shareable::<Q8Grid>();
        shareable::<PoissonSolver>();
    }

    #[test]
    fn grid_and_solver_report_bad_input_as_errors() {
        assert!(matches!(
            Q8Grid::new([0.0; 2], [1.0; 2], 0, 3),
            Err(FemError::GridTooSmall { nex: 0, ney: 3 })
        ));
        assert!(matches!(
            Q8Grid::new([0.0; 2], [1.0, -1.0], 2, 2),
            Err(FemError::InvalidGeometry { .. })
        ));
        assert!(matches!(
            Q8Grid::new([f64::NAN, 0.0], [1.0; 2], 2, 2),
            Err(FemError::InvalidGeometry { .. })
        ));
        assert!(matches!(
            Q8Grid::new([0.0; 2], [1.0; 2], usize::MAX / 2, 2),
            Err(FemError::GridTooLarge { .. })
        ));
        let grid = Q8Grid::new([0.0; 2], [1.0; 2], 2, 2).unwrap();
        let mut solver = PoissonSolver::new(&grid).unwrap();
        let mut out = vec![0.0; grid.node_count()];
        assert!(matches!(
            solver.solve(&[0.0; 3], &mut out),
            Err(FemError::LengthMismatch { what: "source", .. })
        ));
    }

    /// Manufactured solution with ∂p/∂n = 0 on the four walls of the unit
    /// square, not an eigenmode of the Neumann Laplacian:
    /// p = cos(πx)cos(2πy) + x²(1−x)² + y³(1−y)³, mean 1/30 + 1/140.
    mod manufactured {
        use std::f64::consts::PI;

        pub const MEAN: f64 = 1.0 / 30.0 + 1.0 / 140.0;

        pub fn pressure(p: [f64; 2]) -> f64 {
            let [x, y] = p;
            (PI * x).cos() * (2.0 * PI * y).cos()
                + x * x * (1.0 - x) * (1.0 - x)
                + y.powi(3) * (1.0 - y).powi(3)
        }

        pub fn gradient(p: [f64; 2]) -> [f64; 2] {
            let [x, y] = p;
            [
                -PI * (PI * x).sin() * (2.0 * PI * y).cos() + 2.0 * x * (1.0 - x) * (1.0 - 2.0 * x),
                -2.0 * PI * (PI * x).cos() * (2.0 * PI * y).sin()
                    + 3.0 * y * y * (1.0 - y) * (1.0 - y) * (1.0 - 2.0 * y),
            ]
        }

        pub fn laplacian(p: [f64; 2]) -> f64 {
            let [x, y] = p;
            -5.0 * PI * PI * (PI * x).cos() * (2.0 * PI * y).cos() + 2.0 - 12.0 * x
                + 12.0 * x * x
                + 6.0 * y
                - 36.0 * y * y
                + 60.0 * y.powi(3)
                - 30.0 * y.powi(4)
        }
    }

    /// 5-point Gauss–Legendre rule, for error integrals (more accurate than
    /// the 3-point rule the method uses, so it does not sample any
    /// superconvergent points).
    const GAUSS_5: ([f64; 5], [f64; 5]) = (
        [
            -0.906_179_845_938_664,
            -0.538_469_310_105_683_1,
            0.0,
            0.538_469_310_105_683_1,
            0.906_179_845_938_664,
        ],
        [
            0.236_926_885_056_189_1,
            0.478_628_670_499_366_5,
            0.568_888_888_888_888_9,
            0.478_628_670_499_366_5,
            0.236_926_885_056_189_1,
        ],
    );

    /// (‖p_h − p‖_L2, |p_h − p|_H1) over the grid by 5 × 5 Gauss per element.
    fn l2_and_h1_errors(
        grid: &Q8Grid,
        field: &[f64],
        exact: impl Fn([f64; 2]) -> f64,
        exact_gradient: impl Fn([f64; 2]) -> [f64; 2],
    ) -> (f64, f64) {
        let (points, weights) = GAUSS_5;
        let [hx, hy] = grid.element_size();
        let [nex, _] = grid.elements_per_side();
        let (mut l2, mut h1) = (0.0, 0.0);
        for e in 0..grid.element_count() {
            let corner = [
                grid.origin()[0] + hx * (e % nex) as f64,
                grid.origin()[1] + hy * (e / nex) as f64,
            ];
            for (xi, wx) in points.iter().zip(weights) {
                for (eta, wy) in points.iter().zip(weights) {
                    let p = [
                        corner[0] + 0.5 * hx * (xi + 1.0),
                        corner[1] + 0.5 * hy * (eta + 1.0),
                    ];
                    let w = wx * wy * 0.25 * hx * hy;
                    l2 += w * (grid.interpolate(field, p) - exact(p)).powi(2);
                    let (g, ge) = (grid.gradient(field, p), exact_gradient(p));
                    h1 += w * ((g[0] - ge[0]).powi(2) + (g[1] - ge[1]).powi(2));
                }
            }
        }
        (l2.sqrt(), h1.sqrt())
    }

    #[test]
    fn manufactured_solution_has_zero_normal_derivative_on_the_walls() {
        for i in 0..=20 {
            let t = i as f64 / 20.0;
            assert!(manufactured::gradient([0.0, t])[0].abs() < 1e-14);
            assert!(manufactured::gradient([1.0, t])[0].abs() < 1e-14);
            assert!(manufactured::gradient([t, 0.0])[1].abs() < 1e-14);
            assert!(manufactured::gradient([t, 1.0])[1].abs() < 1e-14);
        }
    }

    #[test]
    fn q8_poisson_converges_third_order_l2_second_order_h1() {
        let levels = [8, 16, 32, 64];
        let mut errors = Vec::new();
        for n in levels {
            let grid = Q8Grid::new([0.0, 0.0], [1.0, 1.0], n, n).unwrap();
            let mut solver = PoissonSolver::new(&grid).unwrap();
            let source = nodal_field(&grid, manufactured::laplacian);
            let mut pressure = vec![0.0; grid.node_count()];
            solver.solve(&source, &mut pressure).unwrap();
            errors.push(l2_and_h1_errors(
                &grid,
                &pressure,
                |p| manufactured::pressure(p) - manufactured::MEAN,
                manufactured::gradient,
            ));
        }
        let order = |coarse: f64, fine: f64| (coarse / fine).log2();
        for (k, (n, (l2, h1))) in levels.iter().zip(&errors).enumerate() {
            let orders = k
                .checked_sub(1)
                .map(|c| (order(errors[c].0, *l2), order(errors[c].1, *h1)));
            eprintln!("n = {n:3}: L2 {l2:.3e}, H1 {h1:.3e}, orders {orders:.2?}");
        }
        for k in levels.len() - 2..levels.len() {
            assert!(
                order(errors[k - 1].0, errors[k].0) >= 2.7,
                "L2 order, {errors:?}"
            );
            assert!(
                order(errors[k - 1].1, errors[k].1) >= 1.8,
                "H1 order, {errors:?}"
            );
        }
    }

    #[test]
    fn poisson_solver_factors_once_and_repeated_solves_are_identical() {
        let grid = Q8Grid::new([0.0, 0.0], [1.0, 1.0], 12, 12).unwrap();
        let mut solver = PoissonSolver::new(&grid).unwrap();
        assert_eq!(solver.factorizations(), 1);
        let source = nodal_field(&grid, manufactured::laplacian);
        let other = nodal_field(&grid, |p| (3.0 * p[0]).sin() * p[1]);
        let (mut first, mut second, mut third) = (
            vec![0.0; grid.node_count()],
            vec![1.0; grid.node_count()],
            vec![0.0; grid.node_count()],
        );
        solver.solve(&source, &mut first).unwrap();
        solver.solve(&other, &mut third).unwrap();
        solver.solve(&source, &mut second).unwrap();
        assert_eq!(first, second);
        assert_ne!(first, third);
        assert_eq!(solver.factorizations(), 1);
    }

    #[test]
    fn poisson_solution_has_zero_mean_and_ignores_the_net_source() {
        let grid = Q8Grid::new([0.5, -1.0], [2.0, 1.0], 10, 6).unwrap();
        let mut solver = PoissonSolver::new(&grid).unwrap();
        let source = nodal_field(&grid, |p| (p[0] * p[1]).cos() + p[0]);
        let shifted: Vec<f64> = source.iter().map(|s| s + 7.5).collect();
        let (mut p, mut q) = (vec![0.0; grid.node_count()], vec![0.0; grid.node_count()]);
        let report = solver.solve(&source, &mut p).unwrap();
        let shifted_report = solver.solve(&shifted, &mut q).unwrap();
        assert!(
            (shifted_report.mean_source_removed - report.mean_source_removed - 7.5).abs() < 1e-12
        );
        let scale = p.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        assert!(p.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-12 * scale));
        assert!(weighted_sum(solver.node_weights(), &p).abs() < 1e-13 * scale);
        // A uniform source is pure net source: the pressure is zero.
        solver.solve(&vec![3.0; grid.node_count()], &mut q).unwrap();
        assert!(q.iter().all(|v| v.abs() < 1e-12));
    }

    /// Setup and solve cost at 50 × 50 and 100 × 100 elements. Run with
    /// `cargo test --release -p sph --lib poisson_timings -- --ignored --nocapture`.
    #[test]
    #[ignore = "timing report, not a check"]
    fn poisson_timings() {
        for n in [50, 100] {
            let grid = Q8Grid::new([0.0, 0.0], [1.0, 1.0], n, n).unwrap();
            let mut solver = PoissonSolver::new(&grid).unwrap();
            let source = nodal_field(&grid, manufactured::laplacian);
            let mut pressure = vec![0.0; grid.node_count()];
            // The median of 41 solves: this machine's neighbours are noisy.
            let mut times: Vec<Duration> = (0..41)
                .map(|_| {
                    let start = Instant::now();
                    solver.solve(&source, &mut pressure).unwrap();
                    start.elapsed()
                })
                .collect();
            times.sort();
            let solve = times[times.len() / 2];
            let t = solver.setup_timings();
            eprintln!(
                "{n} × {n} elements, {} unknowns, {} factor entries: assembly {:?}, symbolic {:?}, numeric {:?}, one solve (median of 41) {:?}",
                solver.unknown_count(),
                solver.factor_nonzeros(),
                t.assembly,
                t.symbolic_factorization,
                t.numeric_factorization,
                solve
            );
        }
    }
}
