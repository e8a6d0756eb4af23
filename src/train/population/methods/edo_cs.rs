//! EDO-CS (`method: edo-cs`; Wang, Xue and Qian, "Evolutionary Diversity
//! Optimization with Clustering-based Selection for Reinforcement
//! Learning", 2021): evolution strategies on the policy parameters for
//! quality, and a selection that keeps diversity — the candidates are
//! clustered in BD space and only the best of each cluster survives as a
//! parent. docs/training.md ("EDO-CS") lists the choices its paper leaves
//! open and what this file does for each.
//!
//! One generation is one round. The population is K groups of `N / K`
//! workers: slot 0 plays its group's parent θ, the others θ + σε (ε drawn
//! from the seeded stream `[EDO_CS_NOISE, generation, agent]`). The agents
//! do not learn ([`PopulationMethod::learns`]); every round is an archive
//! point, whose exact evaluation (quality, BD) scores the generation. Then,
//! in the next round's [`PopulationMethod::end_round`]:
//!
//! 1. each group's ES step θ' = θ + α/(mσ) Σᵢ Fᵢ εᵢ over its m
//!    perturbations, Fᵢ = w · rank(qualityᵢ) + (1 − w) · rank(noveltyᵢ)
//!    (centred ranks; novelty: mean BD distance to the k nearest of the
//!    survivors and this generation);
//! 2. w, the quality weight, adapts as NSRA-ES's: up by δ when the best
//!    quality improved, down by δ after `patience` generations without;
//! 3. selection: the survivors and this generation's evaluated workers
//!    (parents and perturbations) are clustered into K clusters (k-means on
//!    their BDs) and the best of each cluster is kept; each group's next
//!    parent is a survivor, moved by its ES step when it was this
//!    generation's parent, as it is otherwise.
//!
//! Every evaluated policy also goes into the QD archive (`qd:`), whose
//! metrics are in `metrics.jsonl`; the loop's `archive.jsonl` records every
//! worker as for the other methods.
//!
//! Across MPI ranks each rank plays and evaluates its own block of
//! workers (the loop's split), and every rank runs the whole generation
//! step from the all-gathered evaluations: a worker's parameters follow
//! from its group's parent and its seeded noise, and every rank holds
//! every parent, so the ES steps, the clustering and the next parents are
//! the same on every rank, bit for bit, and each rank loads only its own
//! workers. The parents cross ranks only when none is held: at a new run's
//! first generation and after a resume.

use super::qd_archive::{kmeans, Archive, Elite, Scored};
use super::{After, PopulationMethod, Saved};
use crate::seeded::{normal, rng_for, stream};
use crate::train::backbone::Backbone;
use crate::train::config::EdoCsConfig;
use crate::train::population::ranks::{parameters_copy, Ranks};
use crate::train::TrainError;
use candle_core::Tensor;
use std::collections::HashMap;

/// The resume point's tensor names: survivor `i`'s parameter `name` is
/// `edo_cs.s{i}.{name}`.
const TENSOR_PREFIX: &str = "edo_cs.s";

type Params = Vec<(String, Tensor)>;

/// A policy kept by selection: its evaluation and its parameters.
#[derive(Clone)]
struct Survivor {
    quality: f64,
    bd: Vec<f64>,
    params: Params,
}

pub struct EdoCs {
    s: EdoCsConfig,
    seed: u64,
    /// Workers per group: the parent and its perturbations.
    per: usize,
    generation: u64,
    /// The step of the last round, which the archive point evaluates.
    step: u64,
    /// The archive point's evaluation of the workers, every agent's.
    pending: Option<Vec<(f64, Vec<f64>)>>,
    survivors: Vec<Survivor>,
    /// Each group's parent, as its slot-0 worker holds it, on every rank;
    /// empty until read from those workers (a new run's first generation,
    /// a resume: the resume point has them in the agents).
    parents: Vec<Params>,
    weight: f64,
    best: Option<f64>,
    stale: usize,
    qd: Archive,
}

fn internal(e: impl std::fmt::Display) -> TrainError {
    TrainError::Internal(format!("edo-cs: {e}"))
}

/// ε for agent `j` in `generation`: one standard normal per entry of each
/// tensor of `like`, in order.
fn noise(like: &Params, seed: u64, generation: u64, j: usize) -> Result<Vec<Tensor>, TrainError> {
    let mut rng = rng_for(seed, &[stream::EDO_CS_NOISE, generation, j as u64]);
    like.iter()
        .map(|(_, t)| {
            let v: Vec<f32> = (0..t.elem_count())
                .map(|_| normal(&mut rng) as f32)
                .collect();
            Tensor::from_vec(v, t.shape(), t.device())
                .and_then(|n| n.to_dtype(t.dtype()))
                .map_err(internal)
        })
        .collect()
}

/// `base + Σ coef · ε` per tensor.
fn moved(base: &Params, steps: &[(f64, Vec<Tensor>)]) -> Result<Params, TrainError> {
    base.iter()
        .enumerate()
        .map(|(i, (k, t))| {
            let mut out = t.clone();
            for (coef, eps) in steps {
                out = (out + eps[i].affine(*coef, 0.0)?)?;
            }
            Ok((k.clone(), out))
        })
        .collect::<Result<_, candle_core::Error>>()
        .map_err(internal)
}

fn load(agent: &mut dyn Backbone, p: &Params) -> Result<(), TrainError> {
    let map: HashMap<String, Tensor> = p.iter().cloned().collect();
    agent.load(&map, None).map_err(internal)
}

/// Centred ranks in [−0.5, 0.5] (ties by index), as OpenAI-ES shapes its
/// fitness; 0 for a single value.
pub fn centred_ranks(v: &[f64]) -> Vec<f64> {
    let m = v.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| v[a].total_cmp(&v[b]).then(a.cmp(&b)));
    let mut out = vec![0.0; m];
    for (r, &i) in order.iter().enumerate() {
        out[i] = match m > 1 {
            true => r as f64 / (m - 1) as f64 - 0.5,
            false => 0.0,
        };
    }
    out
}

/// Mean distance from `x` to its `k` nearest in `others`.
pub fn novelty(x: &[f64], others: &[&[f64]], k: usize) -> f64 {
    let mut d: Vec<f64> = others
        .iter()
        .map(|o| {
            o.iter()
                .zip(x)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let k = k.min(d.len());
    match k {
        0 => 0.0,
        _ => d[..k].iter().sum::<f64>() / k as f64,
    }
}

/// Clustering-based selection: the best (highest quality; first on ties)
/// of each of `k` k-means clusters of the candidates' BDs, in cluster
/// order. Returns the candidates' indices.
pub fn select(
    quality: &[f64],
    bds: &[Vec<f64>],
    k: usize,
    rng: &mut rand::rngs::ChaCha8Rng,
) -> Vec<usize> {
    let clusters = kmeans(bds, k, rng);
    let mut best: Vec<Option<usize>> = vec![None; clusters.centroids.len()];
    for (i, &c) in clusters.labels.iter().enumerate() {
        if best[c].is_none_or(|b| quality[i] > quality[b]) {
            best[c] = Some(i);
        }
    }
    best.into_iter().flatten().collect()
}

impl EdoCs {
    pub fn new(s: EdoCsConfig, seed: u64, population: usize, qd: Archive) -> EdoCs {
        EdoCs {
            per: population / s.clusters.max(1),
            weight: s.initial_weight,
            s,
            seed,
            generation: 0,
            step: 0,
            pending: None,
            survivors: Vec::new(),
            parents: Vec::new(),
            best: None,
            stale: 0,
            qd,
        }
    }

    fn groups(&self) -> usize {
        self.s.clusters
    }

    /// Worker `j`'s parameters this generation: its group's parent (slot
    /// 0) or the parent plus σ times its noise.
    fn worker(&self, j: usize) -> Result<Params, TrainError> {
        let parent = self
            .parents
            .get(j / self.per)
            .ok_or_else(|| internal(format!("no parent for worker {j}")))?;
        match j % self.per {
            0 => Ok(parent.clone()),
            _ => {
                let eps = noise(parent, self.seed, self.generation, j)?;
                moved(parent, &[(self.s.sigma, eps)])
            }
        }
    }

    /// Loads this generation's workers into this rank's agents (`agents`
    /// are workers `first`, `first + 1`, …).
    fn load_workers(
        &self,
        agents: &mut [Box<dyn Backbone>],
        first: usize,
    ) -> Result<(), TrainError> {
        agents
            .iter_mut()
            .enumerate()
            .try_for_each(|(i, agent)| load(agent.as_mut(), &self.worker(first + i)?))
    }

    /// Reads each group's parent from its slot-0 worker, wherever that
    /// worker is played.
    fn read_parents(
        &mut self,
        agents: &[Box<dyn Backbone>],
        ranks: &Ranks,
    ) -> Result<(), TrainError> {
        let slots: Vec<usize> = (0..self.groups()).map(|g| g * self.per).collect();
        let first = ranks.mine.start;
        self.parents =
            ranks.share_tensors(&slots, |j| parameters_copy(agents[j - first].as_ref()))?;
        Ok(())
    }

    /// The quality weight after a generation whose best quality is `best`.
    fn adapt_weight(&mut self, best: f64) {
        let d = self.s.weight_delta;
        if self.best.is_none_or(|b| best > b) {
            self.best = Some(best);
            self.weight = (self.weight + d).min(1.0);
            self.stale = 0;
        } else {
            self.stale += 1;
            if self.stale >= self.s.patience {
                self.weight = (self.weight - d).max(0.0);
                self.stale = 0;
            }
        }
    }

    /// Group `g`'s ES step from its perturbations' evaluations: the
    /// (coefficient, ε) pairs that move its parent.
    fn es_step(
        &self,
        g: usize,
        parent: &Params,
        evals: &[(f64, Vec<f64>)],
    ) -> Result<Vec<(f64, Vec<Tensor>)>, TrainError> {
        let js: Vec<usize> = (g * self.per + 1..(g + 1) * self.per).collect();
        let others: Vec<&[f64]> = self.survivors.iter().map(|s| &s.bd[..]).collect();
        let nov: Vec<f64> = js
            .iter()
            .map(|&j| {
                let mut refs = others.clone();
                refs.extend(
                    evals
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| *i != j)
                        .map(|(_, e)| &e.1[..]),
                );
                novelty(&evals[j].1, &refs, self.s.novelty_neighbours)
            })
            .collect();
        let q: Vec<f64> = js.iter().map(|&j| evals[j].0).collect();
        let (rq, rn) = (centred_ranks(&q), centred_ranks(&nov));
        let scale = self.s.step_size / (js.len() as f64 * self.s.sigma);
        js.iter()
            .enumerate()
            .map(|(i, &j)| {
                let f = self.weight * rq[i] + (1.0 - self.weight) * rn[i];
                Ok((scale * f, noise(parent, self.seed, self.generation, j)?))
            })
            .collect()
    }

    /// One generation: selection, the kept parents' ES steps, the weight,
    /// the next workers (this rank's `agents`, workers `first`, …).
    fn generation_step(
        &mut self,
        agents: &mut [Box<dyn Backbone>],
        first: usize,
        evals: &[(f64, Vec<f64>)],
    ) -> Result<(), TrainError> {
        let old = self.survivors.len();
        // The candidates: the survivors and every evaluated worker.
        let (q, b): (Vec<f64>, Vec<Vec<f64>>) = self
            .survivors
            .iter()
            .map(|c| (c.quality, c.bd.clone()))
            .chain(evals.iter().cloned())
            .unzip();
        let mut rng = rng_for(self.seed, &[stream::EDO_CS_SELECT, self.generation]);
        let kept = select(&q, &b, self.groups(), &mut rng);
        // Only the kept workers' parameters are made; a kept parent
        // carries its ES step into the next generation.
        let mut next = Vec::with_capacity(kept.len());
        let mut survivors = Vec::with_capacity(kept.len());
        for &i in &kept {
            let (params, moves) = match i.checked_sub(old) {
                None => (self.survivors[i].params.clone(), None),
                Some(j) => {
                    let params = self.worker(j)?;
                    let step = match j % self.per {
                        0 => Some(moved(
                            &params,
                            &self.es_step(j / self.per, &params, evals)?,
                        )?),
                        _ => None,
                    };
                    (params, step)
                }
            };
            next.push(moves.unwrap_or_else(|| params.clone()));
            survivors.push(Survivor {
                quality: q[i],
                bd: b[i].clone(),
                params,
            });
        }
        let best = evals.iter().map(|e| e.0).fold(f64::NEG_INFINITY, f64::max);
        self.adapt_weight(best);
        self.survivors = survivors;
        self.parents = (0..self.groups())
            .map(|g| next[g % next.len()].clone())
            .collect();
        self.generation += 1;
        self.load_workers(agents, first)
    }
}

impl PopulationMethod for EdoCs {
    fn learns(&self) -> bool {
        false
    }

    fn end_round(&mut self, round: &mut After) -> Result<(), TrainError> {
        self.step = round.steps;
        if self.parents.is_empty() {
            // Generation 0: each group's parent is its slot-0 agent's own
            // initial weights; after a resume, the parent it was loaded with.
            self.read_parents(round.agents, round.ranks)?;
        }
        let first = round.ranks.mine.start;
        match self.pending.take() {
            Some(evals) => self.generation_step(round.agents, first, &evals),
            None => self.load_workers(round.agents, first),
        }
    }

    fn archived(&mut self, evals: &[(f64, Vec<f64>)]) {
        for (j, (quality, bd)) in evals.iter().enumerate() {
            self.qd.insert(Elite {
                quality: *quality,
                bd: bd.clone(),
                agent: j as u64,
                step: self.step,
            });
        }
        self.pending = Some(evals.to_vec());
    }

    fn report(&self, line: &mut serde_json::Map<String, serde_json::Value>) {
        line.insert("qd".into(), serde_json::json!(self.qd.metrics()));
        let survivors: Vec<(f64, &Vec<f64>)> =
            self.survivors.iter().map(|s| (s.quality, &s.bd)).collect();
        line.insert(
            "edo_cs".into(),
            serde_json::json!({"generation": self.generation, "weight": self.weight,
                               "survivors": survivors}),
        );
    }

    fn progress(&self) -> String {
        let m = self.qd.metrics();
        format!(
            "gen {} w {:.2} QD {:.1} cov {:.0}%",
            self.generation,
            self.weight,
            m.qd_score,
            100.0 * m.coverage
        )
    }

    fn save(&self) -> Result<Saved, TrainError> {
        // f64s as their bits (`Scored`): a resume must read them exactly.
        let survivors: Vec<Scored> = self
            .survivors
            .iter()
            .map(|s| Scored::of(s.quality, &s.bd))
            .collect();
        let pending: Option<Vec<Scored>> = self
            .pending
            .as_ref()
            .map(|p| p.iter().map(|(q, b)| Scored::of(*q, b)).collect());
        let scalars = serde_json::json!({
            "generation": self.generation, "step": self.step, "pending": pending,
            "survivors": survivors, "weight": self.weight.to_bits(),
            "best": self.best.map(f64::to_bits), "stale": self.stale, "qd": self.qd.to_json(),
        });
        let tensors = self
            .survivors
            .iter()
            .enumerate()
            .flat_map(|(i, s)| {
                s.params
                    .iter()
                    .map(move |(k, t)| (format!("{TENSOR_PREFIX}{i}.{k}"), t.clone()))
            })
            .collect();
        Saved::new(scalars, tensors)
    }

    fn restore(
        &mut self,
        scalars: &serde_json::Map<String, serde_json::Value>,
        tensors: &HashMap<String, Tensor>,
    ) -> Result<(), String> {
        #[derive(serde::Deserialize)]
        struct State {
            generation: u64,
            step: u64,
            pending: Option<Vec<Scored>>,
            survivors: Vec<Scored>,
            weight: u64,
            best: Option<u64>,
            stale: usize,
            qd: serde_json::Value,
        }
        let st: State = super::read_scalars(scalars, "edo-cs")?;
        self.qd.restore(&st.qd)?;
        self.survivors = st
            .survivors
            .into_iter()
            .enumerate()
            .map(|(i, scored)| {
                let (quality, bd) = scored.value();
                let prefix = format!("{TENSOR_PREFIX}{i}.");
                let params: Params = super::tensors_under(tensors, &prefix);
                match params.is_empty() {
                    true => Err(format!("survivor {i}'s parameters ({prefix}*) are missing")),
                    false => Ok(Survivor {
                        quality,
                        bd,
                        params,
                    }),
                }
            })
            .collect::<Result<_, _>>()?;
        let pending = st.pending.map(|p| p.iter().map(Scored::value).collect());
        (self.generation, self.step, self.pending) = (st.generation, st.step, pending);
        self.weight = f64::from_bits(st.weight);
        (self.best, self.stale) = (st.best.map(f64::from_bits), st.stale);
        Ok(())
    }
}

#[cfg(test)]
#[path = "edo_cs_tests.rs"]
mod tests;
