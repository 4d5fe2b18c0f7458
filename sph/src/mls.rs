//! Moving least squares (MLS) fits at one target point (thesis Appendix A).
//!
//! The local polynomial u(x) ≈ Pᵀ(x) a (eqs. 8.0.1–8.0.5) is fitted by
//! minimising the weighted residual J = Σᵢ Wᵢ (Pᵀ(xᵢ) a − uᵢ)² (eq. 8.0.6), so
//! a = A⁻¹ Σᵢ Wᵢ P(xᵢ) uᵢ with the moment matrix A = Σᵢ Wᵢ P(xᵢ) Pᵀ(xᵢ)
//! (eqs. 8.0.12–8.0.14). The basis is written in coordinates centred on the
//! target and divided by the support radius R, so that every entry of A is
//! O(1) whatever the physical scale.
//!
//! The gradient returned is the *diffuse* derivative: the linear coefficients
//! (a₂, a₃)/R of the local polynomial, not the full derivative of the MLS
//! interpolant (eq. 8.0.25, which also differentiates the weights). It is
//! exact for every field in the span of the basis and needs no weight
//! derivatives.
//!
//! A fit keeps the 15 distinct weighted moments of A and solves with a
//! Cholesky factorisation on the stack: it allocates nothing, so it can be
//! called for every target of a particle set from rayon threads.
//! [`fit_batch`] fits a particle field at a few points at once straight from
//! the cell list (the FEM nodes' divergence); [`fluid_mls`] fits one over the
//! fluid particles around a point (the wall flux, the pressure at a body's
//! surface samples, the velocity probes of `sampling`).

use crate::neighbours::{Band, CellList};
use crate::particles::{Kind, Particles};

/// Default for [`MlsSettings::min_reciprocal_condition`].
///
/// The criterion is rcond = 1 / (tr A · tr A⁻¹) (see [`MlsSettings`]), which is
/// never larger than λ_min/λ_max. Measured for the quadratic basis of this
/// module on a square lattice of spacing dx, R = 2.6 dx (R = 3.5 dx): a full
/// disc of sources gives 2.5e-3 (2.5e-3), a half disc cut by a wall through
/// a lattice row 6.2e-4 (6.7e-4), a quarter disc 3.4e-4 (3.5e-4), a quarter
/// disc with the corner half a spacing outside the lattice 6.0e-7 (1.2e-4);
/// eight sources within 0.01 R of a line give 4e-11 and exactly degenerate
/// sets (two lattice columns only, one line) fail the Cholesky factorisation.
/// The linear basis stays above 8e-3 in all these lattice cases. 1e-6 keeps
/// every well-spread neighbourhood on the quadratic basis and sends
/// the near-degenerate ones, whose least-squares coefficients would amplify
/// noise in the data by ~√(1/rcond) ≳ 10³, to the linear basis.
pub const DEFAULT_MIN_RECIPROCAL_CONDITION: f64 = 1e-6;

/// Number of monomials in the quadratic basis [1, x, y, x², xy, y²].
const QUADRATIC_TERMS: usize = 6;
/// Number of monomials in the linear basis [1, x, y].
const LINEAR_TERMS: usize = 3;

/// Parameters of an MLS fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MlsSettings {
    /// Support radius R of the weight function (ρ_mf in the thesis): sources
    /// at distance ≥ R get zero weight. A non-positive or non-finite radius
    /// gives every source zero weight, so every fit is `None`.
    pub radius: f64,
    /// A basis is used only if its moment matrix A has
    /// rcond = 1 / (tr A · tr A⁻¹) at least this large. tr A · tr A⁻¹ is the
    /// condition number of the symmetric positive definite A in the trace
    /// (nuclear) norm; for an n × n matrix it lies between λ_max/λ_min and
    /// n² λ_max/λ_min, and it costs one small Cholesky factorisation and
    /// inverse instead of an eigenvalue decomposition.
    pub min_reciprocal_condition: f64,
}

impl MlsSettings {
    /// Settings with the given support radius and
    /// [`DEFAULT_MIN_RECIPROCAL_CONDITION`].
    pub fn with_radius(radius: f64) -> Self {
        Self {
            radius,
            min_reciprocal_condition: DEFAULT_MIN_RECIPROCAL_CONDITION,
        }
    }
}

/// The polynomial basis a fit ended up using.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MlsBasis {
    /// [1, x, y, x², xy, y²]: exact for quadratic fields.
    Quadratic,
    /// [1, x, y]: exact for linear fields; used where the quadratic moment
    /// matrix is ill-conditioned or there are fewer than six sources.
    Linear,
    /// [1]: the Shepard weighted mean, zero gradient; used where even the
    /// linear moment matrix is ill-conditioned (one source, collinear sources).
    Shepard,
}

/// Result of an MLS fit at the target point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MlsFit {
    /// Fitted value at the target.
    pub value: f64,
    /// Diffuse gradient at the target (zero for [`MlsBasis::Shepard`]).
    pub gradient: [f64; 2],
    /// Basis actually used.
    pub basis: MlsBasis,
}

/// Tally of the bases used by many fits, so a caller can report how often the
/// fit fell back.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MlsFallbackCounts {
    /// Fits with the full quadratic basis.
    pub quadratic: usize,
    /// Fits that fell back to the linear basis.
    pub linear: usize,
    /// Fits that fell back to the Shepard mean.
    pub shepard: usize,
    /// Targets with no source inside the support (no fit at all).
    pub empty: usize,
}

impl MlsFallbackCounts {
    /// Counts one fit: `Some(basis)` for a fit, `None` for a target without
    /// sources.
    pub fn add(&mut self, basis: Option<MlsBasis>) {
        match basis {
            Some(MlsBasis::Quadratic) => self.quadratic += 1,
            Some(MlsBasis::Linear) => self.linear += 1,
            Some(MlsBasis::Shepard) => self.shepard += 1,
            None => self.empty += 1,
        }
    }

    /// Sum of two tallies (for a parallel reduction).
    pub fn merge(self, other: Self) -> Self {
        Self {
            quadratic: self.quadratic + other.quadratic,
            linear: self.linear + other.linear,
            shepard: self.shepard + other.shepard,
            empty: self.empty + other.empty,
        }
    }

    /// Number of targets counted.
    pub fn total(&self) -> usize {
        self.quadratic + self.linear + self.shepard + self.empty
    }
}

/// Quartic spline weight (thesis eq. 8.0.24), radial:
/// w(q) = 1 − 6q² + 8q³ − 3q⁴ = (1 − q)³ (1 + 3q) for 0 ≤ q < 1, else 0.
///
/// w(0) = 1, w(1) = w'(1) = w''(1) = 0, and w'(q) = −12 q (1 − q)² ≤ 0.
#[inline(always)]
pub fn quartic_spline_weight(q: f64) -> f64 {
    if (0.0..1.0).contains(&q) {
        let one_minus_q = 1.0 - q;
        one_minus_q * one_minus_q * one_minus_q * (1.0 + 3.0 * q)
    } else {
        0.0
    }
}

/// Monomials of degree ≤ 4 whose weighted sums are the entries of the
/// quadratic moment matrix: [1, x, y, x², xy, y², x³, x²y, xy², y³, x⁴, x³y,
/// x²y², xy³, y⁴] (15 sums for the 36 entries of the symmetric 6 × 6 A).
const MOMENTS: usize = 15;

/// A_ij = Σ w P_i P_j as an index into the moment sums.
const MOMENT_OF: [[usize; QUADRATIC_TERMS]; QUADRATIC_TERMS] = [
    [0, 1, 2, 3, 4, 5],
    [1, 3, 4, 6, 7, 8],
    [2, 4, 5, 7, 8, 9],
    [3, 6, 7, 10, 11, 12],
    [4, 7, 8, 11, 12, 13],
    [5, 8, 9, 12, 13, 14],
];

/// The sums of one source, w P_i P_j for the 15 moments and w P u for the 6
/// right-hand sides, from its scaled offset (x, y), weight w and value u.
#[inline(always)]
fn source_terms(x: f64, y: f64, w: f64, u: f64) -> ([f64; MOMENTS], [f64; QUADRATIC_TERMS]) {
    let (wx, wy) = (w * x, w * y);
    let (wxx, wxy, wyy) = (wx * x, wx * y, wy * y);
    let (wxxx, wxxy, wxyy, wyyy) = (wxx * x, wxx * y, wxy * y, wyy * y);
    (
        [
            w,
            wx,
            wy,
            wxx,
            wxy,
            wyy,
            wxxx,
            wxxy,
            wxyy,
            wyyy,
            wxxx * x,
            wxxx * y,
            wxxy * y,
            wxyy * y,
            wyyy * y,
        ],
        [u * w, u * wx, u * wy, u * wxx, u * wxy, u * wyy],
    )
}

/// Σ w P Pᵀ (as its 15 distinct moments) and Σ w P u over the sources with
/// positive weight, and how many there were.
#[derive(Debug, Clone, Copy, Default)]
struct MomentSums {
    moments: [f64; MOMENTS],
    weighted_values: [f64; QUADRATIC_TERMS],
    weighted_sources: usize,
}

/// Fits the richest well-conditioned basis to each of `L` sets of sums:
/// quadratic, else linear, else the Shepard mean; `None` where no source had
/// positive weight. The quadratic systems are solved side by side, one per
/// lane of each instruction; each lane does the arithmetic of a fit alone.
#[inline(always)]
fn fit_sums<const L: usize>(
    sums: &[MomentSums; L],
    min_rcond: f64,
    inv_radius: f64,
) -> [Option<MlsFit>; L] {
    let polynomial = |a0: f64, ax: f64, ay: f64, basis| MlsFit {
        value: a0,
        gradient: [ax * inv_radius, ay * inv_radius],
        basis,
    };
    // Plain loops rather than array::from_fn: closures are not inlined into
    // a caller compiled for AVX2, and would run without it.
    let mut a = [[[0.0; L]; QUADRATIC_TERMS]; QUADRATIC_TERMS];
    let mut b = [[0.0; L]; QUADRATIC_TERMS];
    for (s, m) in sums.iter().enumerate() {
        for i in 0..QUADRATIC_TERMS {
            for j in 0..QUADRATIC_TERMS {
                a[i][j][s] = m.moments[MOMENT_OF[i][j]];
            }
            b[i][s] = m.weighted_values[i];
        }
    }
    let (a, solved) = solve_if_well_conditioned(&a, &b, min_rcond);
    let mut fits = [None; L];
    for (s, (m, fit)) in sums.iter().zip(&mut fits).enumerate() {
        if m.weighted_sources == 0 {
            continue;
        }
        if m.weighted_sources >= QUADRATIC_TERMS && solved[s] {
            *fit = Some(polynomial(a[0][s], a[1][s], a[2][s], MlsBasis::Quadratic));
            continue;
        }
        if m.weighted_sources >= LINEAR_TERMS {
            let mut a = [[[0.0]; LINEAR_TERMS]; LINEAR_TERMS];
            let mut b = [[0.0]; LINEAR_TERMS];
            for i in 0..LINEAR_TERMS {
                for j in 0..LINEAR_TERMS {
                    a[i][j] = [m.moments[MOMENT_OF[i][j]]];
                }
                b[i] = [m.weighted_values[i]];
            }
            let (a, solved) = solve_if_well_conditioned(&a, &b, min_rcond);
            if solved[0] {
                *fit = Some(polynomial(a[0][0], a[1][0], a[2][0], MlsBasis::Linear));
                continue;
            }
        }
        *fit = Some(MlsFit {
            value: m.weighted_values[0] / m.moments[0],
            gradient: [0.0, 0.0],
            basis: MlsBasis::Shepard,
        });
    }
    fits
}

/// Weighted moment sums of one MLS fit, accumulated source by source, so that
/// a caller walking a neighbour structure needs no temporary arrays.
#[derive(Debug, Clone)]
pub struct MlsAccumulator {
    settings: MlsSettings,
    inv_radius: f64,
    sums: MomentSums,
}

impl MlsAccumulator {
    /// An empty accumulator for a fit with these settings.
    pub fn new(settings: &MlsSettings) -> Self {
        Self {
            settings: *settings,
            inv_radius: 1.0 / settings.radius,
            sums: MomentSums::default(),
        }
    }

    /// Adds one source at `offset` = source position − target position with
    /// value `value`. Sources outside the support are ignored.
    #[inline]
    pub fn add(&mut self, offset: [f64; 2], value: f64) {
        let x = offset[0] * self.inv_radius;
        let y = offset[1] * self.inv_radius;
        let weight = quartic_spline_weight((x * x + y * y).sqrt());
        if weight > 0.0 {
            let (moments, weighted) = source_terms(x, y, weight, value);
            let s = &mut self.sums;
            for (sum, term) in s.moments.iter_mut().zip(moments) {
                *sum += term;
            }
            for (sum, term) in s.weighted_values.iter_mut().zip(weighted) {
                *sum += term;
            }
            s.weighted_sources += 1;
        }
    }

    /// Number of sources with positive weight added so far.
    pub fn weighted_sources(&self) -> usize {
        self.sums.weighted_sources
    }

    /// Fits the richest well-conditioned basis: quadratic, else linear, else
    /// the Shepard mean; `None` if no source had positive weight.
    pub fn fit(&self) -> Option<MlsFit> {
        let [fit] = fit_sums(
            &[self.sums],
            self.settings.min_reciprocal_condition,
            self.inv_radius,
        );
        fit
    }
}

/// Solves A a = b for `L` symmetric positive definite N × N
/// systems at once, lane l of every entry belonging to the l-th (the lower
/// triangle of A is read). A lane's flag is false where its A is not
/// numerically positive definite or 1 / (tr A · tr A⁻¹) < `min_rcond`; its
/// solution is then meaningless. A = L Lᵀ by Cholesky; tr A⁻¹ is the squared
/// Frobenius norm of L⁻¹, since A⁻¹ = L⁻ᵀ L⁻¹.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // the textbook's indices read clearer
fn solve_if_well_conditioned<const N: usize, const L: usize>(
    a: &[[[f64; L]; N]; N],
    b: &[[f64; L]; N],
    min_rcond: f64,
) -> ([[f64; L]; N], [bool; L]) {
    // Every loop runs over 0..N and masks by its indices, so that each has a
    // constant trip count and the compiler unrolls the whole factorisation
    // into straight-line code in registers (the triangular bounds kept it a
    // loop nest over the stack); the arithmetic and its order are the
    // textbook's.
    let mut l = [[[0.0; L]; N]; N];
    let mut inv_diag = [[0.0; L]; N];
    let mut positive = [true; L];
    for j in 0..N {
        let mut d = a[j][j];
        for k in 0..N {
            if k < j {
                for s in 0..L {
                    d[s] -= l[j][k][s] * l[j][k][s];
                }
            }
        }
        for s in 0..L {
            positive[s] &= d[s] > 0.0;
            inv_diag[j][s] = 1.0 / d[s].sqrt();
        }
        for i in 0..N {
            if i > j {
                let mut t = a[i][j];
                for k in 0..N {
                    if k < j {
                        for s in 0..L {
                            t[s] -= l[i][k][s] * l[j][k][s];
                        }
                    }
                }
                for s in 0..L {
                    l[i][j][s] = t[s] * inv_diag[j][s];
                }
            }
        }
    }
    // ‖L⁻¹‖²_F, column by column of L⁻¹ (forward substitution of eⱼ).
    let mut trace_inverse = [0.0; L];
    for j in 0..N {
        let mut column = [[0.0; L]; N];
        column[j] = inv_diag[j];
        for s in 0..L {
            trace_inverse[s] += column[j][s] * column[j][s];
        }
        for i in 0..N {
            if i > j {
                let mut t = [0.0; L];
                for k in 0..N {
                    if k >= j && k < i {
                        for s in 0..L {
                            t[s] += l[i][k][s] * column[k][s];
                        }
                    }
                }
                for s in 0..L {
                    column[i][s] = -t[s] * inv_diag[i][s];
                    trace_inverse[s] += column[i][s] * column[i][s];
                }
            }
        }
    }
    let mut solved = positive;
    for s in 0..L {
        let mut trace = 0.0;
        for i in 0..N {
            trace += a[i][i][s];
        }
        solved[s] &= 1.0 / (trace * trace_inverse[s]) >= min_rcond;
    }
    // L y = b, then Lᵀ a = y.
    let mut y = [[0.0; L]; N];
    for i in 0..N {
        let mut t = b[i];
        for k in 0..N {
            if k < i {
                for s in 0..L {
                    t[s] -= l[i][k][s] * y[k][s];
                }
            }
        }
        for s in 0..L {
            y[i][s] = t[s] * inv_diag[i][s];
        }
    }
    let mut x = [[0.0; L]; N];
    for i in (0..N).rev() {
        let mut t = y[i];
        for k in 0..N {
            if k > i {
                for s in 0..L {
                    t[s] -= l[k][i][s] * x[k][s];
                }
            }
        }
        for s in 0..L {
            x[i][s] = t[s] * inv_diag[i][s];
        }
    }
    (x, solved)
}

/// Sources gathered per block of [`fit_batch`] before their weights and
/// moments are evaluated together (a power of two: the gathering masks its
/// index with it).
const SOURCE_BLOCK: usize = 64;
const _: () = assert!(SOURCE_BLOCK.is_power_of_two());

/// Lanes of the moment sums in [`fit_batch`] (four doubles to an AVX2
/// register).
const LANES: usize = 4;

/// Targets of one [`fit_batch`], whose moment matrices are factored side by
/// side.
pub const FIT_BATCH: usize = 4;

/// Moment sums kept in [`LANES`] partial sums, source k going to lane k mod
/// [`LANES`], so that the compiler evaluates four sources per instruction.
/// The lanes are added in a fixed order at the end: the result depends on
/// the order of the sources only, not on the machine or the thread count.
struct MomentLanes {
    moments: [[f64; LANES]; MOMENTS],
    weighted_values: [[f64; LANES]; QUADRATIC_TERMS],
    weighted_sources: [usize; LANES],
}

impl MomentLanes {
    fn new() -> Self {
        Self {
            moments: [[0.0; LANES]; MOMENTS],
            weighted_values: [[0.0; LANES]; QUADRATIC_TERMS],
            weighted_sources: [0; LANES],
        }
    }

    /// Adds the sources at offsets (`dx`, `dy`) (physical, source − target)
    /// with values `u`, a whole number of lane groups; padding sources lie
    /// outside the support.
    #[inline(always)]
    fn add_block(&mut self, dx: &[f64], dy: &[f64], u: &[f64], inv_radius: f64) {
        for ((dx, dy), u) in dx
            .chunks_exact(LANES)
            .zip(dy.chunks_exact(LANES))
            .zip(u.chunks_exact(LANES))
        {
            for lane in 0..LANES {
                let x = dx[lane] * inv_radius;
                let y = dy[lane] * inv_radius;
                let w = quartic_spline_weight((x * x + y * y).sqrt());
                let (moments, weighted) = source_terms(x, y, w, u[lane]);
                for (sum, term) in self.moments.iter_mut().zip(moments) {
                    sum[lane] += term;
                }
                for (sum, term) in self.weighted_values.iter_mut().zip(weighted) {
                    sum[lane] += term;
                }
                self.weighted_sources[lane] += (w > 0.0) as usize;
            }
        }
    }

    /// The lanes summed: (l0 + l1) + (l2 + l3).
    fn total(&self) -> MomentSums {
        let mut sums = MomentSums::default();
        for (sum, l) in sums.moments.iter_mut().zip(&self.moments) {
            *sum = (l[0] + l[1]) + (l[2] + l[3]);
        }
        for (sum, l) in sums.weighted_values.iter_mut().zip(&self.weighted_values) {
            *sum = (l[0] + l[1]) + (l[2] + l[3]);
        }
        sums.weighted_sources = self.weighted_sources.iter().sum();
        sums
    }
}

/// The moment sums at `x` over the particles within `radius`, binned in
/// `cells` at the positions `pos` (a non-finite position takes no part),
/// particle j carrying `value[j]`; `bands` are the rows of cells that the
/// disc about x reaches ([`CellList::for_each_band`] at x's height), or
/// None to find them here. Candidates are filtered run by run of the cell
/// list into blocks, and each block's weights and moments are evaluated
/// four sources at a time.
#[inline(always)]
fn moments_over_particles(
    cells: &CellList,
    pos: &[[f64; 2]],
    value: &[f64],
    radius: f64,
    x: [f64; 2],
    bands: Option<&[Band]>,
) -> MomentSums {
    let inv_radius = 1.0 / radius;
    let r2max = radius * radius;
    let mut lanes = MomentLanes::new();
    // One block of sources; the padding lies outside the support (scaled
    // offset (2, 0): zero weight, zero terms).
    let mut dx = [2.0 * radius; SOURCE_BLOCK];
    let mut dy = [0.0; SOURCE_BLOCK];
    let mut u = [0.0; SOURCE_BLOCK];
    let mut kept = 0;
    let mut gather = |first: usize, end: usize, shift: [f64; 2]| {
        // The count in a register for the run (not through the closure's
        // capture), and masked to the block so that the stores need no
        // bounds check: it is below SOURCE_BLOCK here.
        let mut k = kept;
        for (p, &v) in pos[first..end].iter().zip(&value[first..end]) {
            let o = [(p[0] + shift[0]) - x[0], (p[1] + shift[1]) - x[1]];
            // Every candidate written, kept by advancing only when inside.
            let slot = k & (SOURCE_BLOCK - 1);
            dx[slot] = o[0];
            dy[slot] = o[1];
            u[slot] = v;
            k += (o[0] * o[0] + o[1] * o[1] < r2max) as usize;
            if k == SOURCE_BLOCK {
                lanes.add_block(&dx, &dy, &u, inv_radius);
                k = 0;
            }
        }
        kept = k;
    };
    match bands {
        Some(bands) => {
            for band in bands {
                cells.for_each_run_in_band(band, x[0], &mut gather);
            }
        }
        None => cells.for_each_run_within(x, radius, &mut gather),
    }
    let padded = kept.div_ceil(LANES) * LANES;
    dx[kept..padded].fill(2.0 * radius);
    dy[kept..padded].fill(0.0);
    u[kept..padded].fill(0.0);
    lanes.add_block(&dx[..padded], &dy[..padded], &u[..padded], inv_radius);
    lanes.total()
}

/// Rows of cells a batch of [`fit_batch`] targets at one height shares (a
/// radius of 3 dx reaches 6 rows of the projection's cells; a wider one
/// finds its rows target by target).
const SHARED_BANDS: usize = 16;

/// MLS fits at up to [`FIT_BATCH`] `targets` over the particles within
/// `settings.radius`, binned in `cells` at the positions `pos` (a particle
/// with a non-finite position takes no part), particle j carrying `value[j]`;
/// entry k is the fit at `targets[k]`, `None` beyond them. The same fit as
/// adding those particles in cell order to an [`MlsAccumulator`], up to the
/// order of the sums. Targets at one height (a row of FEM nodes) share the
/// rows of cells their discs reach.
#[inline(always)]
pub fn fit_batch(
    cells: &CellList,
    pos: &[[f64; 2]],
    value: &[f64],
    settings: &MlsSettings,
    targets: &[[f64; 2]],
) -> [Option<MlsFit>; FIT_BATCH] {
    assert!(targets.len() <= FIT_BATCH, "at most {FIT_BATCH} targets");
    let radius = settings.radius;
    let mut bands = [Band::default(); SHARED_BANDS];
    let mut count = 0;
    if let Some(first) = targets.first()
        && targets.iter().all(|t| t[1] == first[1])
    {
        cells.for_each_band(first[1], radius, |band| {
            if count < SHARED_BANDS {
                bands[count] = band;
            }
            count += 1;
        });
    }
    // Lazily: a radius reaching more rows than SHARED_BANDS (count above it)
    // has no slice of them to take, and finds its rows target by target.
    let shared = (count > 0 && count <= SHARED_BANDS).then(|| &bands[..count]);
    let mut sums = [MomentSums::default(); FIT_BATCH];
    for (s, &x) in sums.iter_mut().zip(targets) {
        *s = moments_over_particles(cells, pos, value, radius, x, shared);
    }
    fit_sums(
        &sums,
        settings.min_reciprocal_condition,
        1.0 / settings.radius,
    )
}

/// MLS fit at a target from sources at `offsets` (source position − target
/// position) carrying `values`. Pairs beyond the shorter of the two slices are
/// ignored. Returns `None` when no source lies inside the support radius.
pub fn mls_fit(offsets: &[[f64; 2]], values: &[f64], settings: &MlsSettings) -> Option<MlsFit> {
    let mut accumulator = MlsAccumulator::new(settings);
    for (offset, value) in offsets.iter().zip(values) {
        accumulator.add(*offset, *value);
    }
    accumulator.fit()
}

/// MLS value at `x` of a per-particle field (N components, each fitted on its
/// own) over the fluid particles within `settings.radius`; None where no fluid
/// particle is in reach. `particles` must be binned in `cells`.
pub fn fluid_mls<const N: usize>(
    cells: &CellList,
    particles: &Particles,
    settings: &MlsSettings,
    x: [f64; 2],
    value: impl Fn(usize) -> [f64; N],
) -> Option<[f64; N]> {
    let mut fits: [MlsAccumulator; N] = std::array::from_fn(|_| MlsAccumulator::new(settings));
    cells.for_each_within(&particles.pos, x, settings.radius, |j, r| {
        if particles.kind[j] == Kind::Fluid {
            for (fit, v) in fits.iter_mut().zip(value(j)) {
                fit.add([-r[0], -r[1]], v);
            }
        }
    });
    let mut out = [0.0; N];
    for (o, fit) in out.iter_mut().zip(&fits) {
        *o = fit.fit()?.value;
    }
    Some(out)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// SplitMix64: a small deterministic generator for test data.
    pub(crate) struct TestRng(u64);

    impl TestRng {
        pub(crate) fn new(seed: u64) -> Self {
            Self(seed)
        }

        /// Uniform in [0, 1).
        pub(crate) fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64
        }

        /// Uniform in [lo, hi).
        pub(crate) fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.uniform()
        }
    }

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

    fn relative_error(approx: f64, exact: f64, scale: f64) -> f64 {
        (approx - exact).abs() / scale.max(exact.abs())
    }

    /// Fits the field `f` from sources at `offsets` around `target`.
    fn fit_field(
        target: [f64; 2],
        offsets: &[[f64; 2]],
        settings: &MlsSettings,
        f: impl Fn([f64; 2]) -> f64,
    ) -> Option<MlsFit> {
        let values: Vec<f64> = offsets
            .iter()
            .map(|o| f([target[0] + o[0], target[1] + o[1]]))
            .collect();
        mls_fit(offsets, &values, settings)
    }

    #[test]
    fn mls_reproduces_quadratics_exactly() {
        let mut rng = TestRng::new(7);
        let radius = 0.37;
        let settings = MlsSettings::with_radius(radius);
        for _ in 0..200 {
            let c: [f64; 6] = std::array::from_fn(|_| rng.range(-3.0, 3.0));
            let target = [rng.range(-5.0, 5.0), rng.range(-5.0, 5.0)];
            let n = 20 + (rng.uniform() * 20.0) as usize;
            let offsets: Vec<[f64; 2]> = (0..n)
                .map(|_| [rng.range(-radius, radius), rng.range(-radius, radius)])
                .collect();
            let fit = fit_field(target, &offsets, &settings, |p| quadratic(&c, p).0).unwrap();
            assert_eq!(fit.basis, MlsBasis::Quadratic);
            let (value, gradient) = quadratic(&c, target);
            let scale = c.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            assert!(relative_error(fit.value, value, scale) < 1e-10);
            for (approx, exact) in fit.gradient.iter().zip(gradient) {
                assert!(relative_error(*approx, exact, scale) < 1e-10);
            }
        }
    }

    #[test]
    fn mls_falls_back_to_linear_on_collinear_sources_and_reproduces_linear_fields() {
        let settings = MlsSettings::with_radius(1.0);
        let linear = |p: [f64; 2]| 1.5 - 2.0 * p[0] + 0.75 * p[1];
        // Two parallel lines: no quadratic can be fitted (y² and y are
        // indistinguishable up to a constant), a plane can.
        let offsets: Vec<[f64; 2]> = (0..10)
            .flat_map(|i| {
                let x = -0.45 + 0.1 * i as f64;
                [[x, -0.2], [x, 0.3]]
            })
            .collect();
        let fit = fit_field([0.3, -0.1], &offsets, &settings, linear).unwrap();
        assert_eq!(fit.basis, MlsBasis::Linear);
        assert!((fit.value - linear([0.3, -0.1])).abs() < 1e-12);
        assert!((fit.gradient[0] + 2.0).abs() < 1e-12);
        assert!((fit.gradient[1] - 0.75).abs() < 1e-12);
    }

    #[test]
    fn mls_rejects_ill_conditioned_quadratic_moments_by_reciprocal_condition() {
        // Sources within 0.005 R of a line: the quadratic moment matrix is
        // positive definite but its rcond (4e-11) is far below the default
        // threshold, the linear one (8e-6) is above it.
        let linear = |p: [f64; 2]| 0.25 + p[0] - 4.0 * p[1];
        let offsets: Vec<[f64; 2]> = (0..8)
            .map(|i| [0.15 * i as f64 - 0.5, 0.005 * (i as f64).sin()])
            .collect();
        let target = [1.0, 2.0];
        let default = MlsSettings::with_radius(1.0);
        let fit = fit_field(target, &offsets, &default, linear).unwrap();
        assert_eq!(fit.basis, MlsBasis::Linear);
        assert!((fit.value - linear(target)).abs() < 1e-9);
        assert!((fit.gradient[0] - 1.0).abs() < 1e-8);
        assert!((fit.gradient[1] + 4.0).abs() < 1e-8);
        // With the criterion switched off the same sources keep the
        // quadratic basis: the threshold, not the source count, decided.
        let unguarded = MlsSettings {
            min_reciprocal_condition: 0.0,
            ..default
        };
        let fit = fit_field(target, &offsets, &unguarded, linear).unwrap();
        assert_eq!(fit.basis, MlsBasis::Quadratic);
    }

    #[test]
    fn mls_falls_back_to_linear_with_fewer_than_six_sources() {
        let settings = MlsSettings::with_radius(1.0);
        let linear = |p: [f64; 2]| -0.5 + 3.0 * p[0] - p[1];
        let offsets = [
            [0.1, 0.2],
            [-0.3, 0.1],
            [0.2, -0.4],
            [-0.1, -0.2],
            [0.4, 0.3],
        ];
        let fit = fit_field([2.0, 1.0], &offsets, &settings, linear).unwrap();
        assert_eq!(fit.basis, MlsBasis::Linear);
        assert!((fit.value - linear([2.0, 1.0])).abs() < 1e-12);
        assert!((fit.gradient[0] - 3.0).abs() < 1e-12);
        assert!((fit.gradient[1] + 1.0).abs() < 1e-12);
    }

    #[test]
    fn mls_falls_back_to_shepard_on_one_or_collinear_sources() {
        let settings = MlsSettings::with_radius(1.0);
        let one = mls_fit(&[[0.2, 0.1]], &[4.0], &settings).unwrap();
        assert_eq!(one.basis, MlsBasis::Shepard);
        assert_eq!(one.value, 4.0);
        assert_eq!(one.gradient, [0.0, 0.0]);

        // Sources on one line through the target: no plane is determined;
        // the Shepard mean is the weighted average of the values.
        let offsets: Vec<[f64; 2]> = (0..8).map(|i| [0.1 * i as f64 - 0.35, 0.0]).collect();
        let values: Vec<f64> = (0..8).map(|i| i as f64).collect();
        let fit = mls_fit(&offsets, &values, &settings).unwrap();
        assert_eq!(fit.basis, MlsBasis::Shepard);
        let weights: Vec<f64> = offsets
            .iter()
            .map(|o| quartic_spline_weight(o[0].abs()))
            .collect();
        let mean = weights.iter().zip(&values).map(|(w, v)| w * v).sum::<f64>()
            / weights.iter().sum::<f64>();
        assert!((fit.value - mean).abs() < 1e-12);
    }

    #[test]
    fn mls_returns_none_without_sources_in_the_support() {
        let settings = MlsSettings::with_radius(0.5);
        assert_eq!(mls_fit(&[], &[], &settings), None);
        // A source exactly on the support boundary has zero weight.
        assert_eq!(
            mls_fit(&[[0.5, 0.0], [0.0, -0.7]], &[1.0, 2.0], &settings),
            None
        );
        assert_eq!(
            mls_fit(&[[0.1, 0.0]], &[1.0], &MlsSettings::with_radius(0.0)),
            None
        );
    }

    #[test]
    fn batched_fits_from_the_cell_list_equal_single_fits_up_to_rounding() {
        // Random particles binned in a cell list, every fifth one at infinity
        // (taking no part); targets in the middle, near a side and at a corner
        // (full and cut supports).
        let mut rng = TestRng::new(11);
        let n = 4000;
        let mut pos: Vec<[f64; 2]> = (0..n).map(|_| [rng.uniform(), rng.uniform()]).collect();
        let value: Vec<f64> = pos
            .iter()
            .map(|p| (3.0 * p[0]).sin() + p[1] * p[1])
            .collect();
        let mut cells = CellList::new([0.0, 0.0], [1.0, 1.0], 0.04, [None, None]);
        let order = cells.sort_order(&pos).to_vec();
        pos = order.iter().map(|&o| pos[o as usize]).collect();
        let value: Vec<f64> = order.iter().map(|&o| value[o as usize]).collect();
        for p in pos.iter_mut().step_by(5) {
            *p = [f64::INFINITY; 2];
        }
        let settings = MlsSettings::with_radius(0.05);
        let targets = [[0.5, 0.5], [0.3, 0.001], [0.0, 0.0]];
        let batch = fit_batch(&cells, &pos, &value, &settings, &targets);
        assert_eq!(batch[3], None);
        for (x, fit) in targets.iter().zip(batch) {
            let mut single = MlsAccumulator::new(&settings);
            for (p, &v) in pos.iter().zip(&value) {
                if p[0].is_finite() {
                    single.add([p[0] - x[0], p[1] - x[1]], v);
                }
            }
            let (fit, single) = (fit.unwrap(), single.fit().unwrap());
            assert_eq!(fit.basis, single.basis, "at {x:?}");
            assert!((fit.value - single.value).abs() < 1e-12, "at {x:?}");
        }
    }

    #[test]
    fn a_radius_reaching_more_rows_than_a_batch_shares_is_fitted_target_by_target() {
        // 20 cells' rows each side (41 > SHARED_BANDS): it used to slice
        // beyond the shared rows and panic.
        let mut rng = TestRng::new(9);
        let mut pos: Vec<[f64; 2]> = (0..4000).map(|_| [rng.uniform(), rng.uniform()]).collect();
        let mut cells = CellList::new([0.0, 0.0], [1.0, 1.0], 0.04, [None, None]);
        let order = cells.sort_order(&pos).to_vec();
        pos = order.iter().map(|&o| pos[o as usize]).collect();
        let value: Vec<f64> = pos.iter().map(|p| 1.0 + p[0] - 2.0 * p[1]).collect();
        let settings = MlsSettings::with_radius(0.4);
        let targets = [[0.3, 0.5], [0.4, 0.5], [0.5, 0.5], [0.6, 0.5]];
        let fits = fit_batch(&cells, &pos, &value, &settings, &targets);
        for (x, fit) in targets.iter().zip(fits) {
            let exact = 1.0 + x[0] - 2.0 * x[1];
            assert!((fit.unwrap().value - exact).abs() < 1e-9, "at {x:?}");
        }
    }

    #[test]
    fn targets_at_one_height_sharing_their_cell_rows_sum_the_same_bits() {
        // Rows of cells found once for four targets at one height (a row of
        // FEM nodes) against each target's own search: the same sources in
        // the same order, so the same sums to the last bit; bounded and
        // periodic, in the middle and at an edge.
        for period in [[None, None], [Some(1.0), Some(1.0)]] {
            let mut rng = TestRng::new(5);
            let mut pos: Vec<[f64; 2]> =
                (0..4000).map(|_| [rng.uniform(), rng.uniform()]).collect();
            let mut cells = CellList::new([0.0, 0.0], [1.0, 1.0], 0.04, period);
            let order = cells.sort_order(&pos).to_vec();
            pos = order.iter().map(|&o| pos[o as usize]).collect();
            let value: Vec<f64> = pos.iter().map(|p| (5.0 * p[0]).cos() + p[1]).collect();
            // A radius of exactly three cells (the cells are 0.02 wide).
            let radius = 0.06;
            for y in [0.5, 0.001, 0.999] {
                let targets: Vec<[f64; 2]> = (0..FIT_BATCH)
                    .map(|k| [0.01 + 0.02 * k as f64, y])
                    .collect();
                let mut bands = Vec::new();
                cells.for_each_band(y, radius, |band| bands.push(band));
                for &x in &targets {
                    let shared =
                        moments_over_particles(&cells, &pos, &value, radius, x, Some(&bands));
                    let own = moments_over_particles(&cells, &pos, &value, radius, x, None);
                    // Nothing within the radius is missed: a brute-force
                    // count over every particle and periodic image.
                    let images: Vec<f64> = match period[0] {
                        Some(l) => vec![-l, 0.0, l],
                        None => vec![0.0],
                    };
                    let within = pos
                        .iter()
                        .filter(|p| {
                            images.iter().any(|&sx| {
                                images.iter().any(|&sy| {
                                    let d = [p[0] + sx - x[0], p[1] + sy - x[1]];
                                    let q = (d[0] * d[0] + d[1] * d[1]).sqrt() / radius;
                                    quartic_spline_weight(q) > 0.0
                                })
                            })
                        })
                        .count();
                    assert_eq!(own.weighted_sources, within, "at {x:?}, {period:?}");
                    assert!(own.weighted_sources > 10, "at {x:?}");
                    assert_eq!(shared.weighted_sources, own.weighted_sources, "at {x:?}");
                    let bits = |m: &MomentSums| {
                        m.moments
                            .iter()
                            .chain(&m.weighted_values)
                            .map(|v| v.to_bits())
                            .collect::<Vec<_>>()
                    };
                    assert_eq!(bits(&shared), bits(&own), "at {x:?}, {period:?}");
                }
            }
        }
    }

    #[test]
    fn quartic_spline_weight_is_one_at_centre_and_vanishes_smoothly_at_support() {
        assert_eq!(quartic_spline_weight(0.0), 1.0);
        assert_eq!(quartic_spline_weight(1.0), 0.0);
        assert_eq!(quartic_spline_weight(1.5), 0.0);
        // Same polynomial as eq. 8.0.24 in its expanded form.
        for i in 0..100 {
            let q = i as f64 / 100.0;
            let expanded = 1.0 - 6.0 * q * q + 8.0 * q.powi(3) - 3.0 * q.powi(4);
            assert!((quartic_spline_weight(q) - expanded).abs() < 1e-14);
        }
        // w'(1) = 0: the one-sided difference quotient vanishes like δ².
        for delta in [1e-2, 1e-3] {
            let slope = (quartic_spline_weight(1.0) - quartic_spline_weight(1.0 - delta)) / delta;
            assert!(slope.abs() < 5.0 * delta * delta);
        }
        // Strictly decreasing on [0, 1].
        let samples: Vec<f64> = (0..=1000)
            .map(|i| quartic_spline_weight(i as f64 / 1000.0))
            .collect();
        assert!(samples.windows(2).all(|w| w[1] < w[0]));
    }

    #[test]
    fn fallback_counts_add_and_merge() {
        let mut a = MlsFallbackCounts::default();
        a.add(Some(MlsBasis::Quadratic));
        a.add(Some(MlsBasis::Quadratic));
        a.add(Some(MlsBasis::Linear));
        let mut b = MlsFallbackCounts::default();
        b.add(Some(MlsBasis::Shepard));
        b.add(None);
        let total = a.merge(b);
        assert_eq!(
            total,
            MlsFallbackCounts {
                quadratic: 2,
                linear: 1,
                shepard: 1,
                empty: 1
            }
        );
        assert_eq!(total.total(), 5);
    }
}
