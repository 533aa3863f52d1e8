//! A primal-dual interior-point method for the small conic programs of [`super::conic`], built
//! on their structure: every row and every cone involves a few consecutive unknowns (the nodes
//! of the arc-length grid, the knots of the trajectory) and a few trailing "border" unknowns
//! that enter everywhere (the profile's peak t, the fit's slacks).
//!
//! ```text
//!     minimise   ½ xᵀ P x + qᵀ x
//!     subject to G x + s = h,   s ∈ K = ℝ₊ˡ × SOC(3)ᵏ
//! ```
//!
//! Each iteration is the Mehrotra predictor-corrector step of CVXOPT's `coneqp` (Vandenberghe,
//! "The CVXOPT linear and quadratic cone program solvers", 2010) in the Nesterov-Todd scaling
//! W (W z = W⁻¹ s = λ): the Newton system is reduced to the normal equations
//!
//! ```text
//!     (P + Gᵀ W⁻² G) Δx = r,
//! ```
//!
//! whose matrix is banded (half-bandwidth w, the widest span of a row or cone) with a dense
//! border, factorised by a banded Cholesky and a Schur complement on the border in
//! O(n w² + n b²) — against a general sparse LDLᵀ of the whole KKT system (clarabel), whose
//! setup (ordering, symbolic factorisation) alone costs more than the solve here. Stopping
//! rule: clarabel's full-accuracy tolerances (10⁻⁸ on the primal and dual residuals and the
//! gap). The method has no infeasibility certificate: when it does not meet the tolerances
//! within its iterations (or a pivot is not positive), it says so and the caller solves the
//! program with clarabel, which certifies infeasibility or names its status.

/// Relative tolerance of the primal and dual residuals (clarabel's default).
const TOLERANCE: f64 = 1e-8;
/// Relative tolerance of the duality gap (clarabel's default).
const GAP_TOLERANCE: f64 = 1e-8;
/// A corrected step shorter than this fraction of the predictor's is replaced by the
/// predictor's.
const CORRECTOR_SAFEGUARD: f64 = 0.1;
/// Reduced accuracy (the gap and the dual residual; the primal residual keeps
/// [`TOLERANCE`]): a point that meets it is returned when the iterations stall before the full
/// accuracy (the normal equations' rounding near the boundary), as clarabel's `AlmostSolved`
/// is taken, whose reduced tolerances are 5·10⁻⁵ (the profile's peak is then known to 10⁻⁵,
/// far below the plan's 1 % tolerance).
const REDUCED_TOLERANCE: f64 = 1e-5;
/// A step shorter than this fraction of the Newton step, once a point of reduced accuracy is
/// known, ends the iterations with that point (the last digits are being lost to rounding).
const STALLED: f64 = 0.1;
/// A step shorter than this fraction of the Newton step has stalled.
const MIN_STEP: f64 = 1e-6;
/// Fraction of the step to the boundary of the cone taken.
const STEP_FRACTION: f64 = 0.99;
/// Relative regularisation of the normal equations' diagonal.
const REGULARIZATION: f64 = 1e-13;
/// The corrector's direction is refined below this relative gap.
const REFINE_BELOW: f64 = 1e-3;
/// Steps of iterative refinement of each Newton direction.
const REFINEMENTS: usize = 1;

/// A conic program in the form above: G by rows (sparse), the linear rows first, then the
/// cones (three rows each).
#[derive(Debug, Clone, Default)]
pub(crate) struct Data {
    /// Unknowns n.
    pub n: usize,
    /// The last `border` unknowns are dense (they may enter any row).
    pub border: usize,
    /// Upper-triangle entries of P (row ≤ column; repeated entries add up).
    pub p: Vec<(usize, usize, f64)>,
    /// The linear cost q.
    pub q: Vec<f64>,
    /// Entries (column, value) of G, row after row.
    pub terms: Vec<(usize, f64)>,
    /// Start of each row in `terms` (one more than the rows).
    pub starts: Vec<usize>,
    /// The right-hand side h.
    pub h: Vec<f64>,
    /// Rows of the nonnegative cone (the first rows).
    pub linear: usize,
    /// Second-order cones of dimension 3 (the rows after them).
    pub cones: usize,
}

fn at(v: &[f64], i: usize) -> f64 {
    v.get(i).copied().unwrap_or(0.0)
}

fn add_at(v: &mut [f64], i: usize, x: f64) {
    if let Some(e) = v.get_mut(i) {
        *e += x;
    }
}

fn set_at(v: &mut [f64], i: usize, x: f64) {
    if let Some(e) = v.get_mut(i) {
        *e = x;
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm_inf(a: &[f64]) -> f64 {
    a.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

type Mat3 = [[f64; 3]; 3];

fn mat3_vec(m: &Mat3, v: [f64; 3]) -> [f64; 3] {
    m.map(|row| row[0] * v[0] + row[1] * v[1] + row[2] * v[2])
}

fn mat3_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (row, a_row) in out.iter_mut().zip(a) {
        for (k, slot) in row.iter_mut().enumerate() {
            *slot = a_row
                .iter()
                .zip(b)
                .map(|(aij, b_row)| aij * b_row.get(k).copied().unwrap_or(0.0))
                .sum();
        }
    }
    out
}

/// The Jordan product u ∘ v of SOC(3).
fn soc_product(u: [f64; 3], v: [f64; 3]) -> [f64; 3] {
    [
        u[0] * v[0] + u[1] * v[1] + u[2] * v[2],
        u[0] * v[1] + v[0] * u[1],
        u[0] * v[2] + v[0] * u[2],
    ]
}

/// x₀² − ‖x₁‖², factored to keep its digits near the boundary of the cone.
fn soc_det(x: [f64; 3]) -> f64 {
    let r = (x[1] * x[1] + x[2] * x[2]).sqrt();
    (x[0] - r) * (x[0] + r)
}

/// ξ with λ ∘ ξ = d in SOC(3) (λ in the interior).
fn soc_divide(l: [f64; 3], d: [f64; 3]) -> [f64; 3] {
    let det = soc_det(l);
    let x0 = (l[0] * d[0] - l[1] * d[1] - l[2] * d[2]) / det;
    [x0, (d[1] - x0 * l[1]) / l[0], (d[2] - x0 * l[2]) / l[0]]
}

/// Largest α ≥ 0 with u + α d in SOC(3) (u in the interior); infinite if every α is.
fn soc_step(u: [f64; 3], d: [f64; 3]) -> f64 {
    let a = d[0] * d[0] - d[1] * d[1] - d[2] * d[2];
    let b = 2.0 * (u[0] * d[0] - u[1] * d[1] - u[2] * d[2]);
    let c = soc_det(u);
    let scale = d[0].abs().max(d[1].abs()).max(d[2].abs()).powi(2);
    if a.abs() <= 1e-14 * scale {
        return if b < 0.0 { -c / b } else { f64::INFINITY };
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return f64::INFINITY;
    }
    let root = -0.5 * (b + b.signum() * disc.sqrt());
    let roots = [root / a, if root != 0.0 { c / root } else { f64::INFINITY }];
    roots
        .into_iter()
        .filter(|r| *r > 0.0)
        .fold(f64::INFINITY, f64::min)
}

/// The Nesterov-Todd scaling of one SOC(3): W, W⁻¹ (both symmetric) and W⁻².
#[derive(Debug, Clone, Copy, Default)]
struct SocScaling {
    w: Mat3,
    w_inv: Mat3,
    w_inv2: Mat3,
}

impl SocScaling {
    /// W = β H(w̄) and W⁻¹ = J H(w̄) J / β, with the normalised NT point
    /// w̄ = (s̄ + J z̄)/(2γ) (s̄ = s/√(sᵀJs), z̄ = z/√(zᵀJz), γ = √((1 + s̄ᵀz̄)/2),
    /// β = (sᵀJs / zᵀJz)^¼) and the hyperbolic rotation H(w̄) = [w̄₀ w̄₁ᵀ; w̄₁ I + w̄₁w̄₁ᵀ/(1 + w̄₀)]
    /// (ECOS's form; Q(w̄) z̄ = s̄, so that W z = W⁻¹ s), or None when s or z is not in the
    /// interior.
    fn of(s: [f64; 3], z: [f64; 3]) -> Option<Self> {
        let (ss, zz) = (soc_det(s), soc_det(z));
        if !(ss > 0.0 && zz > 0.0 && s[0] > 0.0 && z[0] > 0.0) {
            return None;
        }
        let (rs, rz) = (ss.sqrt(), zz.sqrt());
        let sb = s.map(|x| x / rs);
        let zb = z.map(|x| x / rz);
        let gamma = (0.5 * (1.0 + sb[0] * zb[0] + sb[1] * zb[1] + sb[2] * zb[2])).sqrt();
        let beta = (ss / zz).sqrt().sqrt();
        let w0 = (sb[0] + zb[0]) / (2.0 * gamma);
        let w1 = [
            (sb[1] - zb[1]) / (2.0 * gamma),
            (sb[2] - zb[2]) / (2.0 * gamma),
        ];
        let k = 1.0 / (1.0 + w0);
        let h = [
            [w0, w1[0], w1[1]],
            [w1[0], 1.0 + k * w1[0] * w1[0], k * w1[0] * w1[1]],
            [w1[1], k * w1[1] * w1[0], 1.0 + k * w1[1] * w1[1]],
        ];
        let j = [1.0, -1.0, -1.0];
        let w = h.map(|row| row.map(|hv| beta * hv));
        let mut w_inv = h;
        for (row, jr) in w_inv.iter_mut().zip(j) {
            for (v, jc) in row.iter_mut().zip(j) {
                *v *= jr * jc / beta;
            }
        }
        Some(SocScaling {
            w,
            w_inv,
            w_inv2: mat3_mul(&w_inv, &w_inv),
        })
    }
}

/// The symmetric normal-equation matrix: a band of half-width `w` over the first `nb` unknowns
/// and a dense border of `ng` unknowns, in one array (band, then the cross block, then the
/// corner's upper triangle); with its Cholesky factor.
struct Normal {
    nb: usize,
    w: usize,
    ng: usize,
    /// values[i (w + 1) + k] = H[i][i + k]; values[cross + i ng + g] = H[i][nb + g];
    /// values[corner + g ng + h] = H[nb + g][nb + h] for g ≤ h.
    values: Vec<f64>,
    cross: usize,
    corner: usize,
    /// l[i (w + 1) + d] = L[i][i − d] of the band's factor.
    l: Vec<f64>,
    /// L⁻¹ C (C = the cross block), column g at y[g nb ..].
    y: Vec<f64>,
    /// Lower Cholesky factor of the border's Schur complement D − Yᵀ Y.
    schur: Vec<f64>,
}

impl Normal {
    fn new(nb: usize, w: usize, ng: usize) -> Self {
        let cross = nb * (w + 1);
        let corner = cross + nb * ng;
        Normal {
            nb,
            w,
            ng,
            values: vec![0.0; corner + ng * ng],
            cross,
            corner,
            l: vec![0.0; nb * (w + 1)],
            y: vec![0.0; nb * ng],
            schur: vec![0.0; ng * ng],
        }
    }

    /// Where H[i][j] (= H[j][i]) is stored; None outside the band.
    fn position(&self, i: usize, j: usize) -> Option<usize> {
        let (i, j) = (i.min(j), i.max(j));
        let (nb, w, ng) = (self.nb, self.w, self.ng);
        if j < nb {
            (j - i <= w).then_some(i * (w + 1) + (j - i))
        } else if i < nb {
            Some(self.cross + i * ng + (j - nb))
        } else {
            Some(self.corner + (i - nb) * ng + (j - nb))
        }
    }

    fn band_at(&self, i: usize, j: usize) -> f64 {
        // i ≤ j ≤ i + w
        at(&self.values, i * (self.w + 1) + (j - i))
    }

    fn cross_at(&self, i: usize, g: usize) -> f64 {
        at(&self.values, self.cross + i * self.ng + g)
    }

    fn corner_at(&self, g: usize, k: usize) -> f64 {
        at(&self.values, self.corner + g.min(k) * self.ng + g.max(k))
    }

    /// Cholesky factorisation of H (with a relative regularisation δ on the diagonal); false if
    /// a pivot is not positive.
    fn factor(&mut self) -> bool {
        let (nb, w, ng) = (self.nb, self.w, self.ng);
        let largest = (0..nb)
            .map(|i| self.band_at(i, i))
            .chain((0..ng).map(|g| self.corner_at(g, g)))
            .fold(0.0f64, f64::max);
        let delta = REGULARIZATION * largest.max(1.0);
        let stride = w + 1;
        for i in 0..nb {
            let first = i.saturating_sub(w);
            for j in first..=i {
                let mut sum = self.band_at(j, i);
                // Σ_k L[i][k] L[j][k] over k in [first, j).
                let (li, lj) = (i * stride, j * stride);
                for k in first..j {
                    sum -= at(&self.l, li + (i - k)) * at(&self.l, lj + (j - k));
                }
                if j == i {
                    sum += delta;
                    if !(sum > 0.0 && sum.is_finite()) {
                        return false;
                    }
                    set_at(&mut self.l, li, sum.sqrt());
                } else {
                    let v = sum / at(&self.l, lj);
                    set_at(&mut self.l, li + (i - j), v);
                }
            }
        }
        // Y = L⁻¹ C, column by column.
        let mut column = vec![0.0; nb];
        for g in 0..ng {
            for (i, c) in column.iter_mut().enumerate() {
                *c = self.cross_at(i, g);
            }
            self.band_forward(&mut column);
            if let Some(y) = self.y.get_mut(g * nb..(g + 1) * nb) {
                y.copy_from_slice(&column);
            }
        }
        // S = D − Yᵀ Y, then its dense Cholesky factor.
        for g in 0..ng {
            for k in 0..=g {
                let yy: f64 = match (
                    self.y.get(g * nb..(g + 1) * nb),
                    self.y.get(k * nb..(k + 1) * nb),
                ) {
                    (Some(a), Some(b)) => dot(a, b),
                    _ => 0.0,
                };
                let mut sum = self.corner_at(g, k) - yy;
                for j in 0..k {
                    sum -= at(&self.schur, g * ng + j) * at(&self.schur, k * ng + j);
                }
                if g == k {
                    sum += delta;
                    if !(sum > 0.0 && sum.is_finite()) {
                        return false;
                    }
                    set_at(&mut self.schur, g * ng + g, sum.sqrt());
                } else {
                    let v = sum / at(&self.schur, k * ng + k);
                    set_at(&mut self.schur, g * ng + k, v);
                }
            }
        }
        true
    }

    /// y ← L⁻¹ y over the band (the first nb entries).
    fn band_forward(&self, y: &mut [f64]) {
        let (nb, w) = (self.nb, self.w);
        let stride = w + 1;
        for i in 0..nb.min(y.len()) {
            let mut sum = at(y, i);
            for k in i.saturating_sub(w)..i {
                sum -= at(&self.l, i * stride + (i - k)) * at(y, k);
            }
            set_at(y, i, sum / at(&self.l, i * stride));
        }
    }

    /// y ← L⁻ᵀ y over the band (the first nb entries).
    fn band_backward(&self, y: &mut [f64]) {
        let (nb, w) = (self.nb, self.w);
        let stride = w + 1;
        for i in (0..nb.min(y.len())).rev() {
            let mut sum = at(y, i);
            for k in (i + 1)..(i + w + 1).min(nb) {
                sum -= at(&self.l, k * stride + (k - i)) * at(y, k);
            }
            set_at(y, i, sum / at(&self.l, i * stride));
        }
    }

    /// x ← H⁻¹ x with the factor.
    fn solve(&self, x: &mut [f64]) {
        let (nb, ng) = (self.nb, self.ng);
        self.band_forward(x);
        // x₂ ← S⁻¹ (r₂ − Yᵀ y₁).
        let (head, tail) = x.split_at_mut(nb.min(x.len()));
        for (g, t) in tail.iter_mut().enumerate().take(ng) {
            if let Some(y) = self.y.get(g * nb..(g + 1) * nb) {
                *t -= dot(y, head);
            }
        }
        for g in 0..ng {
            let mut sum = at(tail, g);
            for k in 0..g {
                sum -= at(&self.schur, g * ng + k) * at(tail, k);
            }
            set_at(tail, g, sum / at(&self.schur, g * ng + g));
        }
        for g in (0..ng).rev() {
            let mut sum = at(tail, g);
            for k in (g + 1)..ng {
                sum -= at(&self.schur, k * ng + g) * at(tail, k);
            }
            set_at(tail, g, sum / at(&self.schur, g * ng + g));
        }
        // x₁ ← L⁻ᵀ (y₁ − Y x₂).
        for (g, &t) in tail.iter().enumerate().take(ng) {
            if let Some(y) = self.y.get(g * nb..(g + 1) * nb) {
                for (h, yi) in head.iter_mut().zip(y) {
                    *h -= yi * t;
                }
            }
        }
        self.band_backward(head);
    }
}

/// A vector of the cone's space: the linear rows, then the 3-vectors of the cones.
#[derive(Debug, Clone, Default, PartialEq)]
struct ConeVector {
    linear: Vec<f64>,
    soc: Vec<[f64; 3]>,
}

impl ConeVector {
    fn zeros(linear: usize, cones: usize) -> Self {
        ConeVector {
            linear: vec![0.0; linear],
            soc: vec![[0.0; 3]; cones],
        }
    }

    fn dot(&self, other: &Self) -> f64 {
        dot(&self.linear, &other.linear)
            + self
                .soc
                .iter()
                .zip(&other.soc)
                .map(|(a, b)| a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
                .sum::<f64>()
    }

    fn norm_inf(&self) -> f64 {
        self.soc
            .iter()
            .flatten()
            .fold(norm_inf(&self.linear), |m, x| m.max(x.abs()))
    }

    /// self ← a · x + b · y, elementwise.
    fn combine(&mut self, a: f64, x: &Self, b: f64, y: &Self) {
        for ((o, xi), yi) in self.linear.iter_mut().zip(&x.linear).zip(&y.linear) {
            *o = a * xi + b * yi;
        }
        for ((o, xi), yi) in self.soc.iter_mut().zip(&x.soc).zip(&y.soc) {
            *o = [
                a * xi[0] + b * yi[0],
                a * xi[1] + b * yi[1],
                a * xi[2] + b * yi[2],
            ];
        }
    }

    /// self += a · x.
    fn add_scaled(&mut self, a: f64, x: &Self) {
        for (o, xi) in self.linear.iter_mut().zip(&x.linear) {
            *o += a * xi;
        }
        for (o, xi) in self.soc.iter_mut().zip(&x.soc) {
            for (ok, xk) in o.iter_mut().zip(xi) {
                *ok += a * xk;
            }
        }
    }

    /// u ∘ v (elementwise on the linear rows, the Jordan product on the cones).
    fn product(&mut self, u: &Self, v: &Self) {
        for ((o, a), b) in self.linear.iter_mut().zip(&u.linear).zip(&v.linear) {
            *o = a * b;
        }
        for ((o, a), b) in self.soc.iter_mut().zip(&u.soc).zip(&v.soc) {
            *o = soc_product(*a, *b);
        }
    }

    /// ξ with λ ∘ ξ = d.
    fn divide(&mut self, lambda: &Self, d: &Self) {
        for ((o, l), di) in self.linear.iter_mut().zip(&lambda.linear).zip(&d.linear) {
            *o = di / l;
        }
        for ((o, l), di) in self.soc.iter_mut().zip(&lambda.soc).zip(&d.soc) {
            *o = soc_divide(*l, *di);
        }
    }

    /// Largest α with self + α d in the cone (infinite if every α is).
    fn step(&self, d: &Self) -> f64 {
        let linear = self
            .linear
            .iter()
            .zip(&d.linear)
            .filter(|(_, di)| **di < 0.0)
            .fold(f64::INFINITY, |m, (u, di)| m.min(-u / di));
        self.soc
            .iter()
            .zip(&d.soc)
            .fold(linear, |m, (u, di)| m.min(soc_step(*u, *di)))
    }

    /// CVXOPT's shift into the interior: self if it is inside the cone, else self + (1 + α) e
    /// with α the smallest shift along e = (1, …, 1; (1, 0, 0), …) onto the cone.
    fn shift_into_interior(&mut self) {
        let alpha = self
            .soc
            .iter()
            .map(|c| (c[1] * c[1] + c[2] * c[2]).sqrt() - c[0])
            .chain(self.linear.iter().map(|v| -v))
            .fold(f64::NEG_INFINITY, f64::max);
        if alpha >= -1e-8 {
            let shift = 1.0 + alpha.max(0.0);
            self.linear.iter_mut().for_each(|v| *v += shift);
            self.soc.iter_mut().for_each(|c| c[0] += shift);
        }
    }

    /// The identity e of the cone.
    fn identity(linear: usize, cones: usize) -> Self {
        ConeVector {
            linear: vec![1.0; linear],
            soc: vec![[1.0, 0.0, 0.0]; cones],
        }
    }
}

/// The Nesterov-Todd scaling of every cone at one iterate.
struct Scaling {
    /// √(s/z) of the linear rows, and z/s.
    linear: Vec<(f64, f64)>,
    soc: Vec<SocScaling>,
    /// λ = W z.
    lambda: ConeVector,
}

#[derive(Debug, Clone, Copy)]
enum Apply {
    W,
    Inverse,
    SquaredInverse,
}

impl Scaling {
    /// The scaling at (s, z), or None if either left the interior.
    fn of(s: &ConeVector, z: &ConeVector) -> Option<Self> {
        let mut linear = Vec::with_capacity(s.linear.len());
        let mut lambda = ConeVector::zeros(s.linear.len(), s.soc.len());
        for ((si, zi), l) in s.linear.iter().zip(&z.linear).zip(lambda.linear.iter_mut()) {
            if !(*si > 0.0 && *zi > 0.0) {
                return None;
            }
            linear.push(((si / zi).sqrt(), zi / si));
            *l = (si * zi).sqrt();
        }
        let mut soc = Vec::with_capacity(s.soc.len());
        for ((sk, zk), l) in s.soc.iter().zip(&z.soc).zip(lambda.soc.iter_mut()) {
            let scaling = SocScaling::of(*sk, *zk)?;
            *l = mat3_vec(&scaling.w, *zk);
            soc.push(scaling);
        }
        Some(Scaling {
            linear,
            soc,
            lambda,
        })
    }

    /// out ← W v, W⁻¹ v or W⁻² v.
    fn apply(&self, v: &ConeVector, mode: Apply, out: &mut ConeVector) {
        for ((o, vi), &(w, d)) in out.linear.iter_mut().zip(&v.linear).zip(&self.linear) {
            *o = match mode {
                Apply::W => w * vi,
                Apply::Inverse => vi / w,
                Apply::SquaredInverse => d * vi,
            };
        }
        for ((o, vi), c) in out.soc.iter_mut().zip(&v.soc).zip(&self.soc) {
            let m = match mode {
                Apply::W => &c.w,
                Apply::Inverse => &c.w_inv,
                Apply::SquaredInverse => &c.w_inv2,
            };
            *o = mat3_vec(m, *vi);
        }
    }
}

/// The program's structure for the iterations: the rows and cones as slices, and, for the
/// normal equations, where each product of two of their coefficients lands.
struct Structure<'a> {
    data: &'a Data,
    rows: Vec<&'a [(usize, f64)]>,
    /// Each cone as its distinct columns with their three coefficients.
    cones: Vec<Vec<(usize, [f64; 3])>>,
    /// P's entries in the normal matrix (position, value).
    p_pairs: Vec<(usize, f64)>,
    /// Per linear row, the products g_i g_j of its coefficients (position, product), in one list.
    linear_pairs: Vec<(usize, f64)>,
    linear_starts: Vec<usize>,
    /// Per cone, for each pair of its columns, the position and the six products that
    /// H_ij = Σ M_ab A_ai A_bj needs for a symmetric M: A₀A₀, A₁A₁, A₂A₂, then the three
    /// symmetrised cross terms (01, 02, 12).
    cone_pairs: Vec<(usize, [f64; 6])>,
    cone_starts: Vec<usize>,
}

impl<'a> Structure<'a> {
    fn of(data: &'a Data, normal: &Normal) -> Self {
        let rows: Vec<&[(usize, f64)]> = (0..data.rows()).map(|r| data.row(r)).collect();
        let mut cones = Vec::with_capacity(data.cones);
        for k in 0..data.cones {
            let mut columns: Vec<(usize, [f64; 3])> = Vec::with_capacity(12);
            for a in 0..3 {
                for &(j, v) in rows.get(data.linear + 3 * k + a).copied().unwrap_or(&[]) {
                    match columns.iter_mut().find(|c| c.0 == j) {
                        Some(c) => add_at(&mut c.1, a, v),
                        None => {
                            let mut block = [0.0; 3];
                            set_at(&mut block, a, v);
                            columns.push((j, block));
                        }
                    }
                }
            }
            cones.push(columns);
        }
        let p_pairs = data
            .p
            .iter()
            .filter_map(|&(i, j, v)| normal.position(i, j).map(|pos| (pos, v)))
            .collect();
        let mut linear_pairs = Vec::new();
        let mut linear_starts = Vec::with_capacity(data.linear + 1);
        for row in rows.iter().take(data.linear) {
            linear_starts.push(linear_pairs.len());
            for (a, &(i, vi)) in row.iter().enumerate() {
                for &(j, vj) in row.iter().skip(a) {
                    if let Some(pos) = normal.position(i, j) {
                        linear_pairs.push((pos, vi * vj));
                    }
                }
            }
        }
        linear_starts.push(linear_pairs.len());
        let mut cone_pairs = Vec::new();
        let mut cone_starts = Vec::with_capacity(data.cones + 1);
        for columns in &cones {
            cone_starts.push(cone_pairs.len());
            for (a, &(i, ai)) in columns.iter().enumerate() {
                for &(j, aj) in columns.iter().skip(a) {
                    if let Some(pos) = normal.position(i, j) {
                        cone_pairs.push((
                            pos,
                            [
                                ai[0] * aj[0],
                                ai[1] * aj[1],
                                ai[2] * aj[2],
                                ai[0] * aj[1] + ai[1] * aj[0],
                                ai[0] * aj[2] + ai[2] * aj[0],
                                ai[1] * aj[2] + ai[2] * aj[1],
                            ],
                        ));
                    }
                }
            }
        }
        cone_starts.push(cone_pairs.len());
        Structure {
            data,
            rows,
            cones,
            p_pairs,
            linear_pairs,
            linear_starts,
            cone_pairs,
            cone_starts,
        }
    }

    fn zeros(&self) -> ConeVector {
        ConeVector::zeros(self.data.linear, self.data.cones)
    }

    /// out ← G x.
    fn g_mul(&self, x: &[f64], out: &mut ConeVector) {
        for (o, row) in out.linear.iter_mut().zip(&self.rows) {
            *o = row.iter().map(|&(j, v)| v * at(x, j)).sum();
        }
        for (o, columns) in out.soc.iter_mut().zip(&self.cones) {
            let mut acc = [0.0; 3];
            for &(j, c) in columns {
                let xj = at(x, j);
                acc[0] += c[0] * xj;
                acc[1] += c[1] * xj;
                acc[2] += c[2] * xj;
            }
            *o = acc;
        }
    }

    /// out ← Gᵀ z.
    fn gt_mul(&self, z: &ConeVector, out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        for (zr, row) in z.linear.iter().zip(&self.rows) {
            for &(j, v) in *row {
                add_at(out, j, v * zr);
            }
        }
        for (zk, columns) in z.soc.iter().zip(&self.cones) {
            for &(j, c) in columns {
                add_at(out, j, c[0] * zk[0] + c[1] * zk[1] + c[2] * zk[2]);
            }
        }
    }

    /// Assembles P + Gᵀ D G into `normal`, D = W⁻² (None: D = I).
    fn assemble(&self, normal: &mut Normal, scaling: Option<&Scaling>) {
        let values = &mut normal.values;
        values.iter_mut().for_each(|v| *v = 0.0);
        for &(pos, v) in &self.p_pairs {
            add_at(values, pos, v);
        }
        for (r, bounds) in self.linear_starts.windows(2).enumerate() {
            let d = scaling.and_then(|s| s.linear.get(r)).map_or(1.0, |l| l.1);
            if let [a, b] = *bounds {
                for &(pos, c) in self.linear_pairs.get(a..b).unwrap_or(&[]) {
                    add_at(values, pos, d * c);
                }
            }
        }
        let identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        for (k, bounds) in self.cone_starts.windows(2).enumerate() {
            let m = scaling
                .and_then(|s| s.soc.get(k))
                .map_or(identity, |c| c.w_inv2);
            let weights = [m[0][0], m[1][1], m[2][2], m[0][1], m[0][2], m[1][2]];
            if let [a, b] = *bounds {
                for &(pos, c) in self.cone_pairs.get(a..b).unwrap_or(&[]) {
                    let v: f64 = weights.iter().zip(&c).map(|(w, c)| w * c).sum();
                    add_at(values, pos, v);
                }
            }
        }
    }
}

impl Data {
    fn rows(&self) -> usize {
        self.linear + 3 * self.cones
    }

    fn row(&self, r: usize) -> &[(usize, f64)] {
        match (self.starts.get(r), self.starts.get(r + 1)) {
            (Some(&a), Some(&b)) => self.terms.get(a..b).unwrap_or(&[]),
            _ => &[],
        }
    }

    /// Half-bandwidth of the band part: the widest span of a P entry, a row or a cone over
    /// the banded unknowns.
    fn bandwidth(&self) -> usize {
        let nb = self.n - self.border.min(self.n);
        let span = |cols: &mut dyn Iterator<Item = usize>| {
            let (lo, hi) = cols
                .filter(|&j| j < nb)
                .fold((usize::MAX, 0), |(lo, hi), j| (lo.min(j), hi.max(j)));
            hi.saturating_sub(lo)
        };
        let p = self
            .p
            .iter()
            .map(|&(i, j, _)| span(&mut [i, j].into_iter()))
            .max()
            .unwrap_or(0);
        let linear = (0..self.linear)
            .map(|r| span(&mut self.row(r).iter().map(|t| t.0)))
            .max()
            .unwrap_or(0);
        let cones = (0..self.cones)
            .map(|k| {
                let r = self.linear + 3 * k;
                span(
                    &mut self
                        .row(r)
                        .iter()
                        .chain(self.row(r + 1))
                        .chain(self.row(r + 2))
                        .map(|t| t.0),
                )
            })
            .max()
            .unwrap_or(0);
        p.max(linear).max(cones)
    }

    /// out ← P x (P symmetric from its upper triangle).
    fn p_mul(&self, x: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        for &(i, j, v) in &self.p {
            add_at(out, i, v * at(x, j));
            if i != j {
                add_at(out, j, v * at(x, i));
            }
        }
    }

    /// The right-hand side as a cone vector.
    fn h(&self) -> ConeVector {
        let mut h = ConeVector::zeros(self.linear, self.cones);
        for (i, v) in h.linear.iter_mut().enumerate() {
            *v = at(&self.h, i);
        }
        for (k, c) in h.soc.iter_mut().enumerate() {
            let r = self.linear + 3 * k;
            *c = [at(&self.h, r), at(&self.h, r + 1), at(&self.h, r + 2)];
        }
        h
    }
}

/// The iteration's work vectors of the Newton step.
struct Newton {
    w_xi: ConeVector,
    u: ConeVector,
    d_u: ConeVector,
    g_dx: ConeVector,
    rhs: Vec<f64>,
    gt: Vec<f64>,
    dx: Vec<f64>,
    ds: ConeVector,
    dz: ConeVector,
}

impl Newton {
    fn new(structure: &Structure<'_>, n: usize) -> Self {
        Newton {
            w_xi: structure.zeros(),
            u: structure.zeros(),
            d_u: structure.zeros(),
            g_dx: structure.zeros(),
            rhs: vec![0.0; n],
            gt: vec![0.0; n],
            dx: vec![0.0; n],
            ds: structure.zeros(),
            dz: structure.zeros(),
        }
    }

    /// The Newton step (Δx, Δs, Δz) of P Δx + Gᵀ Δz = −r_x, G Δx + Δs = −r_z,
    /// W Δz + W⁻¹ Δs = ξ, through the normal equations (`normal` factorised at `scaling`).
    fn step(
        &mut self,
        structure: &Structure<'_>,
        normal: &Normal,
        scaling: &Scaling,
        residual: (&[f64], &ConeVector),
        xi: &ConeVector,
        refine: bool,
    ) {
        let (r_x, r_z) = residual;
        scaling.apply(xi, Apply::W, &mut self.w_xi);
        self.u.combine(1.0, r_z, 1.0, &self.w_xi);
        scaling.apply(&self.u, Apply::SquaredInverse, &mut self.d_u);
        structure.gt_mul(&self.d_u, &mut self.gt);
        for ((o, a), b) in self.rhs.iter_mut().zip(r_x).zip(&self.gt) {
            *o = -a - b;
        }
        self.dx.copy_from_slice(&self.rhs);
        normal.solve(&mut self.dx);
        structure.g_mul(&self.dx, &mut self.g_dx);
        // Δz = W⁻² (G Δx + u).
        self.d_u.combine(1.0, &self.g_dx, 1.0, &self.u);
        scaling.apply(&self.d_u, Apply::SquaredInverse, &mut self.dz);
        // Iterative refinement on the unreduced system [P Gᵀ; G −W²] [Δx; Δz] = [−r_x; −u]
        // (its residuals are accurate where forming Gᵀ W⁻² G lost digits): the correction
        // solves the same system for the residuals (ρ_x, ρ_z).
        for _ in 0..if refine { REFINEMENTS } else { 0 } {
            structure.data.p_mul(&self.dx, &mut self.gt);
            for (o, p) in self.rhs.iter_mut().zip(&self.gt) {
                *o = -p;
            }
            structure.gt_mul(&self.dz, &mut self.gt);
            // ρ_x = −r_x − P Δx − Gᵀ Δz.
            for ((o, g), r) in self.rhs.iter_mut().zip(&self.gt).zip(r_x) {
                *o -= g + r;
            }
            // ρ_z = −u − G Δx + W² Δz.
            scaling.apply(&self.dz, Apply::W, &mut self.w_xi);
            scaling.apply(&self.w_xi, Apply::W, &mut self.d_u);
            self.d_u.add_scaled(-1.0, &self.u);
            self.d_u.add_scaled(-1.0, &self.g_dx);
            // δx = H⁻¹ (ρ_x + Gᵀ W⁻² ρ_z), δz = W⁻² (G δx − ρ_z).
            scaling.apply(&self.d_u, Apply::SquaredInverse, &mut self.w_xi);
            structure.gt_mul(&self.w_xi, &mut self.gt);
            for (o, g) in self.rhs.iter_mut().zip(&self.gt) {
                *o += g;
            }
            normal.solve(&mut self.rhs);
            structure.g_mul(&self.rhs, &mut self.w_xi);
            // G Δx grows by G δx.
            self.g_dx.add_scaled(1.0, &self.w_xi);
            self.w_xi.add_scaled(-1.0, &self.d_u);
            scaling.apply(&self.w_xi, Apply::SquaredInverse, &mut self.d_u);
            for (o, d) in self.dx.iter_mut().zip(&self.rhs) {
                *o += d;
            }
            self.dz.add_scaled(1.0, &self.d_u);
        }
        // Δs = W (ξ − W Δz) = −r_z − G Δx, taken from the primal rows (exact in rounding
        // where W is ill-conditioned near the boundary).
        self.ds.combine(-1.0, r_z, -1.0, &self.g_dx);
    }
}

/// How accurately a point solves the program.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Accuracy {
    /// Within the full tolerances.
    Full,
    /// Within [`REDUCED_TOLERANCE`] (the caller checks its rows and cones).
    Reduced,
}

/// Solves the program: x and its accuracy, or None if no iterate met the reduced tolerances
/// within `max_iterations`.
pub(crate) fn solve(data: &Data, max_iterations: u32) -> Option<(Vec<f64>, Accuracy)> {
    let (n, m) = (data.n, data.rows());
    if data.q.len() != n || data.h.len() != m || data.starts.len() != m + 1 || data.border > n {
        return None;
    }
    let nb = n - data.border;
    let mut normal = Normal::new(nb, data.bandwidth(), data.border);
    let structure = Structure::of(data, &normal);
    let h = data.h();
    // Starting point: x minimises ½ xᵀPx + qᵀx + ½‖Gx − h‖², s = h − Gx and z = Gx − h,
    // each shifted into the cone.
    structure.assemble(&mut normal, None);
    if !normal.factor() {
        return None;
    }
    let mut gth = vec![0.0; n];
    structure.gt_mul(&h, &mut gth);
    let mut x: Vec<f64> = gth.iter().zip(&data.q).map(|(a, b)| a - b).collect();
    normal.solve(&mut x);
    let mut gx = structure.zeros();
    structure.g_mul(&x, &mut gx);
    let mut s = structure.zeros();
    s.combine(1.0, &h, -1.0, &gx);
    let mut z = structure.zeros();
    z.combine(-1.0, &s, 0.0, &h);
    s.shift_into_interior();
    z.shift_into_interior();
    let degree = (data.linear + data.cones).max(1) as f64;
    let (h_norm, q_norm) = (h.norm_inf(), norm_inf(&data.q));
    let e = ConeVector::identity(data.linear, data.cones);
    let mut px = vec![0.0; n];
    let mut gtz = vec![0.0; n];
    let mut r_x = vec![0.0; n];
    let mut r_z = structure.zeros();
    let mut newton = Newton::new(&structure, n);
    let (mut xi, mut ll, mut cross, mut a, mut b) = (
        structure.zeros(),
        structure.zeros(),
        structure.zeros(),
        structure.zeros(),
        structure.zeros(),
    );
    // The best iterate within the reduced tolerances (by its gap).
    let mut reduced: Option<(f64, Vec<f64>)> = None;
    let fallback = |reduced: Option<(f64, Vec<f64>)>| reduced.map(|(_, x)| (x, Accuracy::Reduced));
    let mut saved = Newton::new(&structure, n);
    for _ in 0..=max_iterations {
        data.p_mul(&x, &mut px);
        structure.gt_mul(&z, &mut gtz);
        r_z.combine(1.0, &gx, 1.0, &s);
        r_z.add_scaled(-1.0, &h);
        for (((o, p), q), g) in r_x.iter_mut().zip(&px).zip(&data.q).zip(&gtz) {
            *o = p + q + g;
        }
        let gap = s.dot(&z);
        let primal = 0.5 * dot(&x, &px) + dot(&data.q, &x);
        let dual = -0.5 * dot(&x, &px) - h.dot(&z);
        let primal_error = r_z.norm_inf() / (1.0 + h_norm.max(gx.norm_inf()).max(s.norm_inf()));
        let dual_error = norm_inf(&r_x) / (1.0 + q_norm.max(norm_inf(&px)).max(norm_inf(&gtz)));
        let scale = 1.0 + primal.abs().min(dual.abs());
        let gap_error = gap.max((primal - dual).abs()) / scale;
        let primal_ok = primal_error <= TOLERANCE;
        let dual_ok = dual_error <= TOLERANCE;
        let gap_ok = gap_error <= GAP_TOLERANCE;
        if primal_ok
            && dual_error <= REDUCED_TOLERANCE
            && gap_error <= REDUCED_TOLERANCE
            && reduced
                .as_ref()
                .is_none_or(|(g, _)| gap_error.max(dual_error) < *g)
            && x.iter().all(|v| v.is_finite())
        {
            reduced = Some((gap_error.max(dual_error), x.clone()));
        }
        if primal_ok && dual_ok && gap_ok && x.iter().all(|v| v.is_finite()) {
            return Some((x, Accuracy::Full));
        }
        let Some(scaling) = Scaling::of(&s, &z) else {
            return fallback(reduced);
        };
        structure.assemble(&mut normal, Some(&scaling));
        if !normal.factor() {
            return fallback(reduced);
        }
        let mu = gap / degree;
        let lambda = &scaling.lambda;
        // Predictor: ξ = −λ.
        xi.combine(-1.0, lambda, 0.0, lambda);
        newton.step(&structure, &normal, &scaling, (&r_x, &r_z), &xi, false);
        let alpha_a = s.step(&newton.ds).min(z.step(&newton.dz)).min(1.0);
        a.combine(1.0, &s, alpha_a, &newton.ds);
        b.combine(1.0, &z, alpha_a, &newton.dz);
        let sigma = (a.dot(&b) / gap).clamp(0.0, 1.0).powi(3);
        // Corrector: ξ = λ ⧵ (−λ∘λ − (W⁻¹Δs_a)∘(WΔz_a) + σμe).
        ll.product(lambda, lambda);
        scaling.apply(&newton.ds, Apply::Inverse, &mut a);
        scaling.apply(&newton.dz, Apply::W, &mut b);
        cross.product(&a, &b);
        a.combine(-1.0, &ll, -1.0, &cross);
        a.add_scaled(sigma * mu, &e);
        // Keep the predictor's direction (its buffers swapped out, not copied).
        std::mem::swap(&mut saved.dx, &mut newton.dx);
        std::mem::swap(&mut saved.ds, &mut newton.ds);
        std::mem::swap(&mut saved.dz, &mut newton.dz);
        std::mem::swap(&mut saved.g_dx, &mut newton.g_dx);
        xi.divide(lambda, &a);
        // Refined only where the normal equations lose digits (the gap small).
        let refine = gap_error < REFINE_BELOW;
        newton.step(&structure, &normal, &scaling, (&r_x, &r_z), &xi, refine);
        let mut alpha = (STEP_FRACTION * s.step(&newton.ds).min(z.step(&newton.dz))).min(1.0);
        // Near the boundary the second-order correction can block the step the predictor
        // could take: take the predictor's then.
        if alpha < CORRECTOR_SAFEGUARD * alpha_a {
            std::mem::swap(&mut saved.dx, &mut newton.dx);
            std::mem::swap(&mut saved.ds, &mut newton.ds);
            std::mem::swap(&mut saved.dz, &mut newton.dz);
            std::mem::swap(&mut saved.g_dx, &mut newton.g_dx);
            alpha = STEP_FRACTION * alpha_a;
        }
        if !(alpha > MIN_STEP && alpha.is_finite()) || (alpha < STALLED && reduced.is_some()) {
            return fallback(reduced);
        }
        for (o, d) in x.iter_mut().zip(&newton.dx) {
            *o += alpha * d;
        }
        s.add_scaled(alpha, &newton.ds);
        z.add_scaled(alpha, &newton.dz);
        // G x follows x: G (x + α Δx) = G x + α G Δx.
        gx.add_scaled(alpha, &newton.g_dx);
    }
    fallback(reduced)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nesterov_todd_scaling_maps_z_and_s_to_the_same_point() {
        let s = [2.0, 0.5, -1.0];
        let z = [1.5, -0.3, 0.7];
        let c = SocScaling::of(s, z).unwrap();
        let wz = mat3_vec(&c.w, z);
        let ws = mat3_vec(&c.w_inv, s);
        for (a, b) in wz.iter().zip(&ws) {
            assert!((a - b).abs() < 1e-12, "{wz:?} vs {ws:?}");
        }
        let identity = mat3_mul(&c.w, &c.w_inv);
        for (r, row) in identity.iter().enumerate() {
            for (k, v) in row.iter().enumerate() {
                let want = if r == k { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 1e-12, "{identity:?}");
            }
        }
        let l = [1.2, 0.3, -0.4];
        let d = [0.7, -0.2, 0.9];
        let back = soc_product(l, soc_divide(l, d));
        for (a, b) in back.iter().zip(&d) {
            assert!((a - b).abs() < 1e-12);
        }
        // The step to the boundary of SOC(3) from (1, 0, 0) along (0, 1, 0) is 1.
        assert!((soc_step([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]) - 1.0).abs() < 1e-12);
        assert!(soc_step([1.0, 0.0, 0.0], [1.0, 0.5, 0.0]).is_infinite());
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn the_banded_factor_with_a_border_solves_a_dense_reference() {
        // A random symmetric positive definite matrix with half-bandwidth 2 and a border of 2.
        let (nb, w, ng) = (7, 2, 2);
        let n = nb + ng;
        let mut normal = Normal::new(nb, w, ng);
        let mut dense = vec![vec![0.0; n]; n];
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) as f64) / (1u64 << 31) as f64 - 0.5
        };
        for i in 0..n {
            for j in i..n {
                let banded = j < nb && j - i <= w;
                let border = j >= nb;
                if banded || border {
                    let v = if i == j { 4.0 + next() } else { next() };
                    let pos = normal.position(i, j).unwrap();
                    normal.values[pos] += v;
                    dense[i][j] += v;
                    if i != j {
                        dense[j][i] += v;
                    }
                }
            }
        }
        let r: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        assert!(normal.factor());
        let mut x = r.clone();
        normal.solve(&mut x);
        for i in 0..n {
            let hx: f64 = (0..n).map(|j| dense[i][j] * x[j]).sum();
            assert!((hx - r[i]).abs() < 1e-10, "row {i}: {hx} vs {}", r[i]);
        }
    }
}
