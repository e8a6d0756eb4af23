//! DvD (Parker-Holder et al., NeurIPS 2020) as a population step
//! (`method: dvd`): each round every agent's behavioural embedding is its
//! policy on one shared batch of probe states (`Backbone::embed`), drawn
//! seeded from the states the population visited in the previous round;
//! the diversity is log det K of the squared-exponential kernel matrix
//! over the N embeddings; ∂ log det K / ∂e_j is computed here in f64 from
//! the detached embeddings, and each backbone adds
//! `−factor · <∂ log det K / ∂e_j, e_j(θ)>` to its policy loss, so agent
//! j's gradient is exactly `−factor · ∂ log det K / ∂θ_j` through its own
//! policy (docs/training.md says what the DvD paper leaves open).
//!
//! Why log det and not det: det K of N agents is a product of N
//! eigenvalues in (0, N], so it and its gradient vanish exponentially as
//! the population grows or as any two agents come close, and its scale
//! changes with N; log det is the same objective's logarithm (same
//! maximizer), additive over eigenvalues, and its gradient K⁻¹ does not
//! vanish. Its one hazard, an exploding K⁻¹ when K is nearly singular, is
//! kept away by the median-heuristic length scale (two agents a median
//! distance apart have k = e^{−1/2}, whatever the scale of the actions) and
//! a small jitter on the diagonal.

use super::ranks::Ranks;
use crate::train::backbone::Backbone;
use crate::train::config::Dvd;
use crate::train::nets::Result as NetResult;
use crate::train::TrainError;
use candle_core::{Device, Tensor};
use rand::Rng;

/// Added to K's diagonal: keeps the Cholesky factor of a population with
/// two identical policies finite (K is then singular).
const JITTER: f64 = 1e-6;

/// RNG stream label of the probe picks (`seeded::rng_for`).
const PICK_STREAM: u64 = 12;

/// The name of the probe batch in the resume state's tensors.
pub const PROBES_TENSOR: &str = "dvd.probes";

/// The DvD state a run carries from round to round: its settings and the
/// probe states for the next round.
pub struct DvdState {
    pub settings: Dvd,
    seed: u64,
    /// Observation width.
    width: usize,
    /// Probe observations, row-major (empty before the first round).
    probes: Vec<f32>,
}

/// One round's DvD inputs: the probes, log det K, and per agent (all N)
/// ∂ log det K / ∂e_j in `Backbone::embed`'s layout.
pub struct DvdRound {
    pub probes: Vec<f32>,
    pub n: usize,
    pub log_det: f64,
    pub grads: Vec<Vec<f32>>,
}

impl DvdState {
    pub fn new(settings: Dvd, seed: u64, width: usize) -> DvdState {
        DvdState {
            settings,
            seed,
            width,
            probes: Vec::new(),
        }
    }

    /// Probe states held.
    pub fn rows(&self) -> usize {
        self.probes.len() / self.width.max(1)
    }

    /// Which of agent `j`'s states in round `iteration` (`steps` vector
    /// steps of `envs` envs, index `t · envs + k`) join the next probe
    /// batch: ⌈probe_states / N⌉ drawn uniformly with replacement from its
    /// own stream, sorted. The agents' picks together (in agent order, cut
    /// to `probe_states`) are the batch, so every agent's recent experience
    /// is in it.
    pub fn picks(
        &self,
        j: usize,
        n: usize,
        iteration: u64,
        steps: usize,
        envs: usize,
    ) -> Vec<usize> {
        let total = (steps * envs) as u64;
        let m = self.settings.probe_states.div_ceil(n.max(1));
        let mut rng = crate::seeded::rng_for(self.seed, &[PICK_STREAM, j as u64, iteration]);
        let mut picks: Vec<usize> = (0..m).map(|_| (rng.next_u64() % total) as usize).collect();
        picks.sort_unstable();
        picks
    }

    /// The next probe batch from every agent's picked observations (all
    /// N, in agent order; f64 as exchanged, exact for f32).
    pub fn set_probes(&mut self, gathered: &[Vec<f64>]) {
        let cap = self.settings.probe_states * self.width;
        self.probes = gathered
            .iter()
            .flatten()
            .map(|&x| x as f32)
            .take(cap)
            .collect();
    }

    /// The probe batch as a resume-state tensor (`None` when empty).
    pub fn probes_tensor(&self) -> NetResult<Option<Tensor>> {
        if self.probes.is_empty() {
            return Ok(None);
        }
        Tensor::from_vec(self.probes.clone(), (self.rows(), self.width), &Device::Cpu).map(Some)
    }

    /// Restores the probe batch from a resume state's tensor.
    pub fn load_probes(&mut self, t: &Tensor) -> Result<(), String> {
        let dims = t.dims().to_vec();
        if dims.len() != 2 || dims[1] != self.width {
            return Err(format!(
                "`{PROBES_TENSOR}` has shape {dims:?}, expected [_, {}] (the observation width)",
                self.width
            ));
        }
        self.probes = t
            .flatten_all()
            .and_then(|x| x.to_vec1::<f32>())
            .map_err(|e| format!("`{PROBES_TENSOR}`: {e}"))?;
        Ok(())
    }

    /// Every agent's embedding on the probe batch, on every rank: this
    /// rank's agents embed, then one all-gather (`Ranks::all_gather`).
    pub fn embeddings(
        &self,
        local: &[Box<dyn Backbone>],
        ranks: &Ranks,
    ) -> Result<Vec<Vec<f64>>, TrainError> {
        let rows = self.rows();
        let mine = local
            .iter()
            .map(|a| {
                a.embed(&self.probes, rows)
                    .map(|e| e.into_iter().map(f64::from).collect::<Vec<f64>>())
            })
            .collect::<NetResult<Vec<_>>>()
            .map_err(|e| TrainError::Internal(format!("DvD embedding: {e}")))?;
        ranks.all_gather(&mine)
    }

    /// The next probe batch from this rank's agents' picked observations
    /// (`picked`, one row per agent), all-gathered.
    pub fn take_probes(&mut self, picked: Vec<Vec<f32>>, ranks: &Ranks) -> Result<(), TrainError> {
        let local: Vec<Vec<f64>> = picked
            .into_iter()
            .map(|r| r.into_iter().map(f64::from).collect())
            .collect();
        let all = ranks.all_gather(&local)?;
        self.set_probes(&all);
        Ok(())
    }

    /// This round's push (the probe batch moves into it): `None` before the
    /// first probes, or when the embeddings are all equal (the kernel has
    /// no scale).
    pub fn round(
        &mut self,
        local: &[Box<dyn Backbone>],
        ranks: &Ranks,
    ) -> Result<Option<DvdRound>, TrainError> {
        if self.probes.is_empty() {
            return Ok(None);
        }
        let embeddings = self.embeddings(local, ranks)?;
        let embeddings = &embeddings;
        let Some(h) = bandwidth(embeddings, self.settings.length_scale) else {
            return Ok(None);
        };
        let (log_det, grads) = log_det_and_grad(embeddings, h).ok_or_else(|| {
            TrainError::Diverged(
                "DvD's kernel matrix over the agents' embeddings is not positive definite \
                 (non-finite actions?); lower `dvd.factor` or set `dvd.length_scale`"
                    .into(),
            )
        })?;
        Ok(Some(DvdRound {
            n: self.rows(),
            probes: std::mem::take(&mut self.probes),
            log_det,
            grads: grads
                .into_iter()
                .map(|g| g.into_iter().map(|x| x as f32).collect())
                .collect(),
        }))
    }
}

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
pub fn log_det_and_grad(e: &[Vec<f64>], h: f64) -> Option<(f64, Vec<Vec<f64>>)> {
    let n = e.len();
    let mut k = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            k[i * n + j] = (-sq_dist(&e[i], &e[j]) / h).exp();
        }
        k[i * n + i] += JITTER;
    }
    let (log_det, inv) = spd_log_det_inverse(&k, n)?;
    let grads = (0..n)
        .map(|j| {
            let mut g = vec![0.0; e[j].len()];
            for i in (0..n).filter(|&i| i != j) {
                let w = 4.0 * inv[i * n + j] * (k[i * n + j]) / h;
                for (gx, (xi, xj)) in g.iter_mut().zip(e[i].iter().zip(&e[j])) {
                    *gx += w * (xi - xj);
                }
            }
            g
        })
        .collect();
    Some((log_det, grads))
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
    fn a_non_finite_embedding_is_refused() {
        let e = vec![vec![0.0], vec![f64::NAN]];
        assert!(log_det_and_grad(&e, 1.0).is_none());
    }
}
