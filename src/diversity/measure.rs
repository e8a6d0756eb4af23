//! The diversity measures f(B) of the paper's appendix C.2 and their closed-form
//! gradients ∂f/∂B.
//!
//! Every measure sees the BD entries through per-entry weights: the difference
//! of two BD vectors is `d_k = w_k (a_k - b_k)` before any norm or kernel, which
//! is the same as scaling BD entry k by `w_k` before measuring.
//!
//! Non-differentiable points (a zero difference for every norm, a tie between
//! entries for `linf`) use the **minimum-norm subgradient**: 0 at a zero
//! difference (so two identical policies, the normal state at the start of
//! training, give no NaN and no push in an arbitrary direction), and for `linf`
//! the average of the tied entries' one-sided gradients. This is also exactly
//! what a central finite difference computes there, since norms are even.

use super::linalg;
use super::matrix::{Matrix, ShapeError};
use serde::{Deserialize, Serialize};

/// A vector norm over the weighted BD difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Norm {
    L1,
    L2,
    Linf,
    /// `||d||_2^2`: the paper's public code trains on the sum of squared L2
    /// distances (not a norm, but a smooth distance).
    #[serde(rename = "l2_squared")]
    L2Squared,
    /// `||d||_2 / sqrt(L)`, the root-mean-square entry difference: the
    /// public code's evaluation distance.
    Rms,
}

impl Norm {
    pub fn name(self) -> &'static str {
        match self {
            Norm::L1 => "l1",
            Norm::L2 => "l2",
            Norm::Linf => "linf",
            Norm::L2Squared => "l2_squared",
            Norm::Rms => "rms",
        }
    }

    /// `||d||`.
    pub fn eval(self, d: &[f64]) -> f64 {
        match self {
            Norm::L1 => d.iter().map(|v| v.abs()).sum(),
            Norm::L2 => d.iter().map(|v| v * v).sum::<f64>().sqrt(),
            Norm::Linf => d.iter().fold(0.0, |m, v| m.max(v.abs())),
            Norm::L2Squared => d.iter().map(|v| v * v).sum(),
            Norm::Rms => Norm::L2.eval(d) / (d.len().max(1) as f64).sqrt(),
        }
    }

    /// Writes the minimum-norm (sub)gradient of `||d||` w.r.t. `d` into `out`.
    pub fn grad(self, d: &[f64], out: &mut [f64]) {
        match self {
            Norm::L1 => {
                for (o, v) in out.iter_mut().zip(d) {
                    *o = sign(*v);
                }
            }
            Norm::L2 | Norm::Rms => {
                // ||d||_2 / c has gradient d / (c ||d||_2), c = 1 or sqrt(L).
                let n = Norm::L2.eval(d);
                let c = match self {
                    Norm::Rms => (d.len().max(1) as f64).sqrt(),
                    _ => 1.0,
                };
                for (o, v) in out.iter_mut().zip(d) {
                    *o = if n > 0.0 { v / (c * n) } else { 0.0 };
                }
            }
            Norm::L2Squared => {
                for (o, v) in out.iter_mut().zip(d) {
                    *o = 2.0 * v;
                }
            }
            Norm::Linf => {
                let m = self.eval(d);
                let ties = d.iter().filter(|v| v.abs() == m).count() as f64;
                for (o, v) in out.iter_mut().zip(d) {
                    *o = if m > 0.0 && v.abs() == m {
                        sign(*v) / ties
                    } else {
                        0.0
                    };
                }
            }
        }
    }
}

/// sign with sign(0) = 0 (the minimum-norm subgradient of |x| at 0).
fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// A similarity kernel `k(a, b)` with `k(a, a) = 1`, for the DPP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kernel {
    /// `exp(-||w⊙(a-b)||_norm / bandwidth)`; eq. 27 is `norm = l1, bandwidth = 2`.
    Laplacian { norm: Norm, bandwidth: f64 },
    /// `exp(-||w⊙(a-b)||_2^2 / (2 bandwidth^2))`.
    Rbf { bandwidth: f64 },
}

impl Kernel {
    /// `k` for the weighted difference `d`, and its gradient w.r.t. `d` in `out`.
    fn eval_grad(&self, d: &[f64], out: &mut [f64]) -> f64 {
        match *self {
            Kernel::Laplacian { norm, bandwidth } => {
                let k = (-norm.eval(d) / bandwidth).exp();
                norm.grad(d, out);
                out.iter_mut().for_each(|g| *g *= -k / bandwidth);
                k
            }
            Kernel::Rbf { bandwidth } => {
                let h2 = bandwidth * bandwidth;
                let k = (-d.iter().map(|v| v * v).sum::<f64>() / (2.0 * h2)).exp();
                for (o, v) in out.iter_mut().zip(d) {
                    *o = -k * v / h2;
                }
                k
            }
        }
    }
}

/// Which diversity function.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MeasureKind {
    /// Eq. 26: `2/(N(N-1)) Σ_{i<j} ||w⊙(b_i - b_j)||`.
    MeanPairwise { norm: Norm },
    /// Eq. 27: `det K`, `K_ij = k(b_i, b_j)`.
    Dpp { kernel: Kernel },
}

/// A diversity measure over N x L BD matrices, with its gradient.
///
/// Populations of fewer than 2 policies have diversity 0 and gradient 0 for
/// every measure (for the DPP this overrides `det [1] = 1`: one policy is not
/// diverse, and a score must not reward an interval for holding one).
#[derive(Debug, Clone, PartialEq)]
pub struct Measure {
    kind: MeasureKind,
    weights: Vec<f64>,
    names: Vec<String>,
}

impl Measure {
    /// A measure over `weights.len()` BD entries; use [`DiversityConfig::build`]
    /// to get one from YAML with weights by name.
    ///
    /// [`DiversityConfig::build`]: super::DiversityConfig::build
    pub fn new(kind: MeasureKind, weights: Vec<f64>) -> Measure {
        let names = (0..weights.len()).map(|k| format!("bd{k}")).collect();
        Measure {
            kind,
            weights,
            names,
        }
    }

    pub(crate) fn with_names(kind: MeasureKind, weights: Vec<f64>, names: Vec<String>) -> Measure {
        Measure {
            kind,
            weights,
            names,
        }
    }

    pub fn kind(&self) -> MeasureKind {
        self.kind
    }

    /// The per-entry weights, in BD entry order.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The BD entry names the measure was built for.
    pub fn bd_names(&self) -> &[String] {
        &self.names
    }

    /// Number of BD entries (columns) the measure expects.
    pub fn dim(&self) -> usize {
        self.weights.len()
    }

    /// Checks that `b` has [`Measure::dim`] columns.
    pub fn check(&self, b: &Matrix) -> Result<(), ShapeError> {
        if b.cols() != self.dim() && b.rows() > 0 {
            return Err(ShapeError::Columns {
                got: b.cols(),
                expected: self.dim(),
            });
        }
        Ok(())
    }

    /// Div(B).
    ///
    /// # Panics
    /// If `b` does not have [`Measure::dim`] columns (a programming error; use
    /// [`Measure::check`] or [`Measure::try_value_and_grad`] on untrusted input).
    pub fn value(&self, b: &Matrix) -> f64 {
        self.eval(b, false).0
    }

    /// ∂Div/∂B, an N x L matrix. Panics like [`Measure::value`].
    pub fn grad(&self, b: &Matrix) -> Matrix {
        self.eval(b, true).1
    }

    /// Both at once (the DPP shares its LU). Panics like [`Measure::value`].
    pub fn value_and_grad(&self, b: &Matrix) -> (f64, Matrix) {
        self.eval(b, true)
    }

    pub fn try_value_and_grad(&self, b: &Matrix) -> Result<(f64, Matrix), ShapeError> {
        self.check(b)?;
        Ok(self.eval(b, true))
    }

    fn eval(&self, b: &Matrix, want_grad: bool) -> (f64, Matrix) {
        if let Err(e) = self.check(b) {
            panic!("{e}");
        }
        let (n, l) = (b.rows(), self.dim());
        let mut g = Matrix::zeros(n, l);
        if n < 2 {
            return (0.0, g);
        }
        let mut d = vec![0.0; l];
        let mut dg = vec![0.0; l];
        let diff = |i: usize, j: usize, d: &mut [f64]| {
            let (bi, bj) = (b.row(i), b.row(j));
            for k in 0..l {
                d[k] = self.weights[k] * (bi[k] - bj[k]);
            }
        };
        // Adds `c · w ⊙ dg` to row i and subtracts it from row j: the chain rule
        // through d = w ⊙ (b_i - b_j).
        let scatter = |g: &mut Matrix, i: usize, j: usize, c: f64, dg: &[f64]| {
            for k in 0..l {
                let v = c * self.weights[k] * dg[k];
                g[(i, k)] += v;
                g[(j, k)] -= v;
            }
        };
        match self.kind {
            MeasureKind::MeanPairwise { norm } => {
                let c = 2.0 / (n as f64 * (n as f64 - 1.0));
                let mut sum = 0.0;
                for i in 0..n {
                    for j in i + 1..n {
                        diff(i, j, &mut d);
                        sum += norm.eval(&d);
                        if want_grad {
                            norm.grad(&d, &mut dg);
                            scatter(&mut g, i, j, c, &dg);
                        }
                    }
                }
                (c * sum, g)
            }
            MeasureKind::Dpp { kernel } => {
                let mut k = vec![0.0; n * n];
                // Kernel gradients of the upper triangle, kept for the chain rule.
                let mut kg = vec![0.0; if want_grad { n * n * l } else { 0 }];
                for i in 0..n {
                    k[i * n + i] = 1.0;
                    for j in i + 1..n {
                        diff(i, j, &mut d);
                        let v = kernel.eval_grad(&d, &mut dg);
                        k[i * n + j] = v;
                        k[j * n + i] = v;
                        if want_grad {
                            kg[(i * n + j) * l..(i * n + j + 1) * l].copy_from_slice(&dg);
                        }
                    }
                }
                if !want_grad {
                    return (linalg::det(&k, n), g);
                }
                // ∂det/∂K = cofactors C; K_ij and K_ji both depend on d_ij.
                let (det, c) = linalg::det_and_cofactors(&k, n);
                for i in 0..n {
                    for j in i + 1..n {
                        let coef = c[i * n + j] + c[j * n + i];
                        scatter(
                            &mut g,
                            i,
                            j,
                            coef,
                            &kg[(i * n + j) * l..(i * n + j + 1) * l],
                        );
                    }
                }
                (det, g)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(rows: &[&[f64]]) -> Matrix {
        Matrix::from_rows(rows).unwrap()
    }

    #[test]
    fn mean_pairwise_by_hand() {
        let b = m(&[&[0.0, 0.0], &[3.0, 4.0], &[0.0, 4.0]]);
        let l2 = Measure::new(MeasureKind::MeanPairwise { norm: Norm::L2 }, vec![1.0, 1.0]);
        assert!((l2.value(&b) - (5.0 + 4.0 + 3.0) / 3.0).abs() < 1e-15);
        let l1 = Measure::new(MeasureKind::MeanPairwise { norm: Norm::L1 }, vec![1.0, 1.0]);
        assert!((l1.value(&b) - (7.0 + 4.0 + 3.0) / 3.0).abs() < 1e-15);
        let linf = Measure::new(
            MeasureKind::MeanPairwise { norm: Norm::Linf },
            vec![1.0, 2.0],
        );
        assert!((linf.value(&b) - (8.0 + 8.0 + 3.0) / 3.0).abs() < 1e-15);
    }

    #[test]
    fn fewer_than_two_rows_is_zero() {
        let dpp = Measure::new(
            MeasureKind::Dpp {
                kernel: Kernel::Laplacian {
                    norm: Norm::L1,
                    bandwidth: 2.0,
                },
            },
            vec![1.0; 3],
        );
        let one = m(&[&[1.0, 2.0, 3.0]]);
        assert_eq!(dpp.value_and_grad(&one), (0.0, Matrix::zeros(1, 3)));
        assert_eq!(dpp.value(&Matrix::zeros(0, 3)), 0.0);
    }

    #[test]
    fn identical_rows_give_finite_gradients() {
        let b = m(&[&[0.5, 0.5], &[0.5, 0.5], &[0.1, 0.9]]);
        for norm in [Norm::L1, Norm::L2, Norm::Linf] {
            let mp = Measure::new(MeasureKind::MeanPairwise { norm }, vec![1.0, 1.0]);
            assert!(mp.grad(&b).as_slice().iter().all(|v| v.is_finite()));
            let dpp = Measure::new(
                MeasureKind::Dpp {
                    kernel: Kernel::Laplacian {
                        norm,
                        bandwidth: 2.0,
                    },
                },
                vec![1.0, 1.0],
            );
            let (v, g) = dpp.value_and_grad(&b);
            assert_eq!(v, 0.0);
            assert!(g.as_slice().iter().all(|v| v.is_finite()));
            // Two equal rows of K make every cofactor that multiplies a
            // non-zero kernel gradient vanish (each such minor keeps both equal
            // rows or both equal columns), and the duplicate pair's own kernel
            // gradient is the subgradient 0: the whole gradient is 0.
            assert!(g.as_slice().iter().all(|v| v.abs() < 1e-15), "{g:?}");
        }
    }

    #[test]
    fn linf_ties_split_the_gradient() {
        let mut out = [0.0; 3];
        Norm::Linf.grad(&[2.0, -2.0, 1.0], &mut out);
        assert_eq!(out, [0.5, -0.5, 0.0]);
        Norm::Linf.grad(&[0.0, 0.0, 0.0], &mut out);
        assert_eq!(out, [0.0; 3]);
    }
}
