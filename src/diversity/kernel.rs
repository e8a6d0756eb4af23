//! DvD's diversity (Parker-Holder et al. 2020): log det of the
//! squared-exponential kernel matrix over N behavioural embeddings, and its
//! gradient with respect to each embedding in closed form, in f64
//! (`train::population::dvd` uses it; docs/training.md says why log det).

/// Added to K's diagonal: keeps the Cholesky factor of a population with
/// two identical policies finite (K is then singular).
pub const JITTER: f64 = 1e-6;

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// The kernel's bandwidth h = 2ℓ²·m in k(x, y) = exp(−‖x − y‖² / h) for
/// embeddings of m entries: ℓ per entry when given, else the median
/// heuristic m·ℓ² = median over pairs of ‖e_i − e_j‖² (held constant in
/// the gradient). `None` when that median is 0.
pub fn bandwidth(e: &[Vec<f64>], length_scale: Option<f64>) -> Option<f64> {
    let m = e.first().map_or(0, Vec::len) as f64;
    let ml2 = match length_scale {
        Some(l) => l * l * m,
        None => {
            let mut d: Vec<f64> = (0..e.len())
                .flat_map(|i| (i + 1..e.len()).map(move |j| (i, j)))
                .map(|(i, j)| sq_dist(&e[i], &e[j]))
                .collect();
            d.sort_by(f64::total_cmp);
            match d.len() {
                0 => return None,
                k if k % 2 == 1 => d[k / 2],
                k => 0.5 * (d[k / 2 - 1] + d[k / 2]),
            }
        }
    };
    (ml2.is_finite() && ml2 > 0.0).then_some(2.0 * ml2)
}

/// log det (K + εI) for K_ij = exp(−‖e_i − e_j‖² / h), and per agent
/// ∂/∂e_j = Σ_{i≠j} 2 (K+εI)⁻¹_ij K_ij · 2(e_i − e_j) / h (K is symmetric
/// and e_j enters row and column j). `None` when K is not positive
/// definite (a non-finite embedding).
pub fn log_det_and_grad<R: AsRef<[f64]>>(e: &[R], h: f64) -> Option<(f64, Vec<Vec<f64>>)> {
    let (log_det, k, inv) = kernel_and_inverse(e, h)?;
    let grads = (0..e.len()).map(|j| row_grad(e, &k, &inv, j, h)).collect();
    Some((log_det, grads))
}

/// ∂ log det K / ∂e_j alone, at embeddings `e` with agent j's replaced by
/// `own` (a backbone's current policy against the others' embeddings as
/// the round began). `None` as for [`log_det_and_grad`].
pub fn grad_of(e: &[Vec<f64>], j: usize, own: &[f64], h: f64) -> Option<Vec<f64>> {
    let rows: Vec<&[f64]> = e
        .iter()
        .enumerate()
        .map(|(i, r)| if i == j { own } else { r.as_slice() })
        .collect();
    let (_, k, inv) = kernel_and_inverse(&rows, h)?;
    Some(row_grad(&rows, &k, &inv, j, h))
}

/// (log det (K + εI), K + εI, its inverse), row-major.
fn kernel_and_inverse<R: AsRef<[f64]>>(e: &[R], h: f64) -> Option<(f64, Vec<f64>, Vec<f64>)> {
    let n = e.len();
    let mut k = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            k[i * n + j] = (-sq_dist(e[i].as_ref(), e[j].as_ref()) / h).exp();
        }
        k[i * n + i] += JITTER;
    }
    let (log_det, inv) = spd_log_det_inverse(&k, n)?;
    Some((log_det, k, inv))
}

fn row_grad<R: AsRef<[f64]>>(e: &[R], k: &[f64], inv: &[f64], j: usize, h: f64) -> Vec<f64> {
    let n = e.len();
    let ej = e[j].as_ref();
    let mut g = vec![0.0; ej.len()];
    for i in (0..n).filter(|&i| i != j) {
        let w = 4.0 * inv[i * n + j] * k[i * n + j] / h;
        for (gx, (xi, xj)) in g.iter_mut().zip(e[i].as_ref().iter().zip(ej)) {
            *gx += w * (xi - xj);
        }
    }
    g
}

/// log det A and A⁻¹ of a symmetric positive definite row-major `n × n`
/// matrix, by Cholesky (A = L Lᵀ, log det = 2 Σ log L_ii); `None` when a
/// pivot is not positive.
fn spd_log_det_inverse(a: &[f64], n: usize) -> Option<(f64, Vec<f64>)> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s = a[i * n + j] - (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum::<f64>();
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    let log_det = 2.0 * (0..n).map(|i| l[i * n + i].ln()).sum::<f64>();
    // Column c of A⁻¹: solve L y = e_c, then Lᵀ x = y.
    let mut inv = vec![0.0; n * n];
    for c in 0..n {
        let mut y = vec![0.0; n];
        for i in 0..n {
            let b = if i == c { 1.0 } else { 0.0 };
            y[i] = (b - (0..i).map(|k| l[i * n + k] * y[k]).sum::<f64>()) / l[i * n + i];
        }
        for i in (0..n).rev() {
            y[i] = (y[i] - (i + 1..n).map(|k| l[k * n + i] * y[k]).sum::<f64>()) / l[i * n + i];
        }
        for i in 0..n {
            inv[i * n + c] = y[i];
        }
    }
    Some((log_det, inv))
}

/// Mean pairwise Euclidean distance between the agents' embeddings: how
/// far apart the population's policies are on the probe states (tests,
/// docs).
pub fn mean_pairwise_distance(e: &[Vec<f64>]) -> f64 {
    let pairs: Vec<f64> = (0..e.len())
        .flat_map(|i| (i + 1..e.len()).map(move |j| (i, j)))
        .map(|(i, j)| sq_dist(&e[i], &e[j]).sqrt())
        .collect();
    pairs.iter().sum::<f64>() / pairs.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seeded::{normal, rng_for};

    fn random_embeddings(n: usize, m: usize, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = rng_for(seed, &[]);
        (0..n)
            .map(|_| (0..m).map(|_| 0.5 * normal(&mut rng)).collect())
            .collect()
    }

    /// The closed form against central finite differences of log det K
    /// itself (f64, h held fixed as in training).
    #[test]
    fn log_det_gradient_matches_central_differences() {
        for (n, m, seed) in [(2, 3, 1), (5, 7, 2), (8, 4, 3)] {
            let e = random_embeddings(n, m, seed);
            let h = bandwidth(&e, None).unwrap();
            let (_, g) = log_det_and_grad(&e, h).unwrap();
            let step = 1e-5;
            for j in 0..n {
                for x in 0..m {
                    let at = |d: f64| {
                        let mut p = e.clone();
                        p[j][x] += d;
                        log_det_and_grad(&p, h).unwrap().0
                    };
                    let fd = (at(step) - at(-step)) / (2.0 * step);
                    let err = (fd - g[j][x]).abs();
                    assert!(
                        err <= 1e-6 * (1.0 + fd.abs()),
                        "n {n} agent {j} entry {x}: closed {} fd {fd}",
                        g[j][x]
                    );
                }
            }
        }
    }

    #[test]
    fn log_det_is_that_of_the_kernel_matrix() {
        // Two agents: K = [[1+ε, k], [k, 1+ε]], log det = log((1+ε)² − k²).
        let e = vec![vec![0.0, 1.0], vec![1.0, 1.0]];
        let (ld, g) = log_det_and_grad(&e, 2.0).unwrap();
        let k = (-0.5f64).exp();
        assert!((ld - ((1.0 + JITTER).powi(2) - k * k).ln()).abs() < 1e-12);
        // Moving agent 1 away from agent 0 (along +x) raises log det.
        assert!(g[1][0] > 0.0 && g[0][0] < 0.0, "{g:?}");
    }

    #[test]
    fn the_median_heuristic_has_no_scale() {
        let e = random_embeddings(5, 6, 4);
        let scaled: Vec<Vec<f64>> = e
            .iter()
            .map(|r| r.iter().map(|x| 10.0 * x).collect())
            .collect();
        let a = log_det_and_grad(&e, bandwidth(&e, None).unwrap())
            .unwrap()
            .0;
        let b = log_det_and_grad(&scaled, bandwidth(&scaled, None).unwrap())
            .unwrap()
            .0;
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        let same = vec![vec![1.0, 2.0]; 3];
        assert_eq!(bandwidth(&same, None), None);
        assert_eq!(bandwidth(&same, Some(0.5)), Some(2.0 * 0.25 * 2.0));
    }

    #[test]
    fn one_agents_gradient_is_its_row_of_the_full_gradient() {
        let e = random_embeddings(4, 5, 6);
        let h = bandwidth(&e, None).unwrap();
        let (_, all) = log_det_and_grad(&e, h).unwrap();
        assert_eq!(grad_of(&e, 2, &e[2], h).unwrap(), all[2]);
        let own: Vec<f64> = e[2].iter().map(|x| x + 0.3).collect();
        let mut moved = e.clone();
        moved[2] = own.clone();
        assert_eq!(
            grad_of(&e, 2, &own, h).unwrap(),
            log_det_and_grad(&moved, h).unwrap().1[2]
        );
    }

    #[test]
    fn a_non_finite_embedding_is_refused() {
        let e = vec![vec![0.0], vec![f64::NAN]];
        assert!(log_det_and_grad(&e, 1.0).is_none());
    }
}
