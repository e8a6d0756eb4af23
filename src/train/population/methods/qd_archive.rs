//! A MAP-Elites archive over the spec's BDs, as pyribs and QDax keep one:
//! a grid of equal cells per BD entry (`GridArchive`) or the Voronoi cells
//! of k-means centroids (`CVTArchive`), both bounded by the spec's BD
//! ranges. A cell holds one elite — its quality, its exact BD and where its
//! policy is (the agent and step of the run directory's checkpoint
//! `ckpt/a{agent}_s{step}.safetensors`, which the loop writes for every
//! evaluated policy, so the archive keeps references, not weights). A
//! policy enters a cell only when the cell is empty or it beats the
//! incumbent's quality. The standard QD metrics: QD score (Σ over filled
//! cells of quality − offset), coverage (filled / cells), max fitness.
//!
//! k-means (the CVT's centroids, EDO-CS's clusters) is the short one in
//! this file: Lloyd's iterations from a seeded k-means++ start on at most a
//! few thousand points of a few dimensions; `linfa-clustering` would bring
//! ndarray and the linfa stack for that.

use crate::ir::Program;
use crate::seeded::{rng_for, stream, unit_f32};
use crate::train::config::{QdConfig, DEFAULT_GRID_CELLS};
use rand::rngs::ChaCha8Rng;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// The most cells an archive may have (its metrics run every round).
pub const MAX_CELLS: usize = 100_000;
/// The most cells of a CVT: its k-means over 10 samples per cell costs
/// samples × cells × BD entries per iteration: measured 10 s (Hopper, 4
/// entries) and 12 s (Walker2d, 7) at 2048 cells in a release build on 2
/// busy cores, 0.1 s at 256 (pyribs and QDax use compiled k-means for more).
pub const MAX_CVT_CELLS: usize = 2048;
/// Uniform samples per centroid for a CVT's k-means (pyribs' default
/// samples 100 000 points for 10 000 cells).
const CVT_SAMPLES_PER_CELL: usize = 10;
const KMEANS_ITERATIONS: usize = 50;

/// One elite: its quality, exact BD, and the checkpoint it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Elite {
    pub quality: f64,
    pub bd: Vec<f64>,
    pub agent: u64,
    pub step: u64,
}

/// How BD space is cut into cells.
#[derive(Debug, Clone, PartialEq)]
pub enum Cells {
    /// `dims[i]` equal cells over `bounds[i]` per BD entry (row-major).
    Grid {
        dims: Vec<usize>,
        bounds: Vec<(f64, f64)>,
    },
    /// The Voronoi cells of these centroids.
    Cvt { centroids: Vec<Vec<f64>> },
}

impl Cells {
    /// A CVT of `cells` centroids: k-means on uniform samples in `bounds`.
    pub fn cvt(cells: usize, bounds: &[(f64, f64)], rng: &mut ChaCha8Rng) -> Cells {
        let samples: Vec<Vec<f64>> = (0..cells * CVT_SAMPLES_PER_CELL)
            .map(|_| {
                bounds
                    .iter()
                    .map(|&(lo, hi)| lo + (hi - lo) * f64::from(unit_f32(rng)))
                    .collect()
            })
            .collect();
        Cells::Cvt {
            centroids: kmeans(&samples, cells, rng).centroids,
        }
    }

    pub fn len(&self) -> usize {
        match self {
            Cells::Grid { dims, .. } => dims.iter().product(),
            Cells::Cvt { centroids } => centroids.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cell of `bd`; a BD outside the bounds goes to the nearest edge
    /// cell (as pyribs' grid clips).
    pub fn index(&self, bd: &[f64]) -> usize {
        match self {
            Cells::Grid { dims, bounds } => {
                let mut at = 0;
                for ((&x, &n), &(lo, hi)) in bd.iter().zip(dims).zip(bounds) {
                    let f = ((x - lo) / (hi - lo) * n as f64).floor();
                    let i = if f.is_nan() {
                        0.0
                    } else {
                        f.clamp(0.0, n as f64 - 1.0)
                    };
                    at = at * n + i as usize;
                }
                at
            }
            Cells::Cvt { centroids } => nearest(centroids, bd),
        }
    }
}

/// The archive: cells and their elites.
#[derive(Debug, Clone)]
pub struct Archive {
    pub cells: Cells,
    pub elites: Vec<Option<Elite>>,
    /// Subtracted from every quality in the QD score (QDax's offset), so a
    /// negative return still adds to it when set below the worst return.
    pub offset: f64,
}

/// A quality and a BD as their f64 bits, for the resume point:
/// serde_json's default parser may read a decimal number one ULP off
/// (`train::rundir::exact`), and a resumed run must equal an uninterrupted one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scored(u64, Vec<u64>);

impl Scored {
    pub fn of(quality: f64, bd: &[f64]) -> Scored {
        Scored(quality.to_bits(), bd.iter().map(|x| x.to_bits()).collect())
    }

    pub fn value(&self) -> (f64, Vec<f64>) {
        (
            f64::from_bits(self.0),
            self.1.iter().map(|&b| f64::from_bits(b)).collect(),
        )
    }
}

/// The QD metrics of an archive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct QdMetrics {
    pub qd_score: f64,
    pub coverage: f64,
    pub max_fitness: Option<f64>,
    pub elites: usize,
}

impl Archive {
    pub fn new(cells: Cells, offset: f64) -> Archive {
        let n = cells.len();
        Archive {
            cells,
            elites: vec![None; n],
            offset,
        }
    }

    /// Inserts `e` into its cell if the cell is empty or `e`'s quality is
    /// strictly higher than the incumbent's; returns whether it entered. A
    /// non-finite quality or BD never enters.
    pub fn insert(&mut self, e: Elite) -> bool {
        if !e.quality.is_finite() || e.bd.iter().any(|x| !x.is_finite()) {
            return false;
        }
        let at = self.cells.index(&e.bd);
        let slot = &mut self.elites[at];
        if slot.as_ref().is_some_and(|old| old.quality >= e.quality) {
            return false;
        }
        *slot = Some(e);
        true
    }

    pub fn metrics(&self) -> QdMetrics {
        let filled: Vec<&Elite> = self.elites.iter().flatten().collect();
        QdMetrics {
            qd_score: filled.iter().map(|e| e.quality - self.offset).sum(),
            coverage: filled.len() as f64 / self.elites.len().max(1) as f64,
            max_fitness: filled.iter().map(|e| e.quality).reduce(f64::max),
            elites: filled.len(),
        }
    }

    /// The filled cells as (cell, elite), for the resume point; numbers as
    /// their bits ([`Scored`]).
    pub fn to_json(&self) -> serde_json::Value {
        let filled: Vec<(usize, Scored, u64, u64)> = self
            .elites
            .iter()
            .enumerate()
            .filter_map(|(i, e)| {
                e.as_ref()
                    .map(|e| (i, Scored::of(e.quality, &e.bd), e.agent, e.step))
            })
            .collect();
        serde_json::json!(filled)
    }

    /// Puts back what [`Archive::to_json`] wrote into an archive of the same
    /// cells.
    pub fn restore(&mut self, v: &serde_json::Value) -> Result<(), String> {
        let filled: Vec<(usize, Scored, u64, u64)> = serde_json::from_value(v.clone())
            .map_err(|e| format!("the QD archive does not read back: {e}"))?;
        self.elites = vec![None; self.cells.len()];
        for (i, scored, agent, step) in filled {
            let (quality, bd) = scored.value();
            let e = Elite {
                quality,
                bd,
                agent,
                step,
            };
            let slot = self.elites.get_mut(i).ok_or_else(|| {
                format!(
                    "the QD archive has a cell {i} of {}: the config's cells changed since",
                    self.cells.len()
                )
            })?;
            *slot = Some(e);
        }
        Ok(())
    }
}

/// Each BD entry's declared range in the checked spec (its value's
/// inferred interval: `[0, 1]` for a normalized BD, the clamp's bounds, …).
pub fn spec_bounds(program: &Program) -> Vec<(f64, f64)> {
    program
        .bds
        .iter()
        .flat_map(|bd| program.node(bd.value).range.iter().map(|i| (i.lo, i.hi)))
        .collect()
}

/// A problem with `qd:` against the spec, at a key path.
pub type ArchiveProblem = (Vec<&'static str>, String);

/// The archive `qd:` describes over BDs whose declared ranges are `spec`
/// (`qd.bounds` override them), empty; seeded for a CVT.
pub fn from_config(
    q: &QdConfig,
    spec: &[(f64, f64)],
    seed: u64,
) -> Result<Archive, ArchiveProblem> {
    let l = spec.len();
    let bounds: Vec<(f64, f64)> = match &q.bounds {
        Some(b) if b.len() != l => {
            return Err((
                vec!["qd", "bounds"],
                format!(
                    "{} bounds for the spec's {l} BD entries; give one `[lo, hi]` each",
                    b.len()
                ),
            ))
        }
        Some(b) => b.iter().map(|&[lo, hi]| (lo, hi)).collect(),
        None => spec.to_vec(),
    };
    if let Some(i) = bounds
        .iter()
        .position(|&(lo, hi)| !(lo.is_finite() && hi.is_finite() && lo < hi))
    {
        let (lo, hi) = bounds[i];
        return Err((
            vec!["qd"],
            format!(
                "BD entry {i}'s range is [{lo}, {hi}]: the archive's cells need a finite, \
                 non-empty range per entry; normalize or clamp the BD in the spec, or give \
                 `qd.bounds`"
            ),
        ));
    }
    let cells = match (&q.grid, q.cvt) {
        (Some(g), _) if g.len() != l => {
            return Err((
                vec!["qd", "grid"],
                format!(
                    "{} grid dimensions for the spec's {l} BD entries; give one cell count each",
                    g.len()
                ),
            ))
        }
        (Some(g), _) => Cells::Grid {
            dims: g.clone(),
            bounds,
        },
        (None, Some(n)) => Cells::cvt(n, &bounds, &mut rng_for(seed, &[stream::QD_CVT])),
        (None, None) => {
            let per = DEFAULT_GRID_CELLS;
            let total = (0..l).try_fold(1usize, |a, _| a.checked_mul(per));
            if total.is_none_or(|n| n > MAX_CELLS) {
                return Err((
                    vec!["qd"],
                    format!(
                        "{l} BD entries at {per} cells each is more than {MAX_CELLS} cells; give \
                         `qd.grid` with fewer cells per entry, or `qd.cvt`"
                    ),
                ));
            }
            Cells::Grid {
                dims: vec![per; l],
                bounds,
            }
        }
    };
    Ok(Archive::new(cells, q.offset.unwrap_or(0.0)))
}

/// k-means' result: centroids and each point's cluster.
pub struct Clusters {
    pub centroids: Vec<Vec<f64>>,
    pub labels: Vec<usize>,
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// The index of the point in `centers` nearest `x` (the first on ties).
pub fn nearest(centers: &[Vec<f64>], x: &[f64]) -> usize {
    let mut best = (0, f64::INFINITY);
    for (i, c) in centers.iter().enumerate() {
        let d = dist2(c, x);
        if d < best.1 {
            best = (i, d);
        }
    }
    best.0
}

/// k-means of `points` into `min(k, points)` clusters: a k-means++ start
/// drawn from `rng`, then Lloyd's iterations until no label changes (at
/// most `KMEANS_ITERATIONS`). A cluster left empty keeps its centroid.
pub fn kmeans(points: &[Vec<f64>], k: usize, rng: &mut ChaCha8Rng) -> Clusters {
    let k = k.min(points.len());
    let mut centroids: Vec<Vec<f64>> = Vec::with_capacity(k);
    if k == 0 {
        return Clusters {
            centroids,
            labels: vec![],
        };
    }
    centroids.push(points[(rng.next_u64() % points.len() as u64) as usize].clone());
    let mut d: Vec<f64> = points.iter().map(|p| dist2(p, &centroids[0])).collect();
    while centroids.len() < k {
        let total: f64 = d.iter().sum();
        let pick = match total > 0.0 {
            true => {
                let mut u = f64::from(unit_f32(rng)) * total;
                d.iter()
                    .position(|&w| {
                        u -= w;
                        u < 0.0
                    })
                    .unwrap_or(points.len() - 1)
            }
            // Every point is a centroid already: repeat one.
            false => centroids.len() % points.len(),
        };
        centroids.push(points[pick].clone());
        for (di, p) in d.iter_mut().zip(points) {
            *di = di.min(dist2(p, &points[pick]));
        }
    }
    let mut labels = vec![usize::MAX; points.len()];
    for _ in 0..KMEANS_ITERATIONS {
        let next: Vec<usize> = points.iter().map(|p| nearest(&centroids, p)).collect();
        if next == labels {
            break;
        }
        labels = next;
        for (c, centroid) in centroids.iter_mut().enumerate() {
            let members: Vec<&Vec<f64>> = points
                .iter()
                .zip(&labels)
                .filter(|(_, &l)| l == c)
                .map(|(p, _)| p)
                .collect();
            if members.is_empty() {
                continue;
            }
            for (i, x) in centroid.iter_mut().enumerate() {
                *x = members.iter().map(|m| m[i]).sum::<f64>() / members.len() as f64;
            }
        }
    }
    Clusters { centroids, labels }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn elite(quality: f64, bd: &[f64], agent: u64) -> Elite {
        Elite {
            quality,
            bd: bd.to_vec(),
            agent,
            step: 1,
        }
    }

    fn grid() -> Archive {
        Archive::new(
            Cells::Grid {
                dims: vec![4, 2],
                bounds: vec![(0.0, 1.0), (-1.0, 1.0)],
            },
            0.0,
        )
    }

    #[test]
    fn grid_cells_are_row_major_and_clip_at_the_bounds() {
        let a = grid();
        assert_eq!(a.cells.len(), 8);
        assert_eq!(a.cells.index(&[0.0, -1.0]), 0);
        assert_eq!(a.cells.index(&[0.3, 0.5]), 3);
        assert_eq!(a.cells.index(&[0.99, 0.99]), 7);
        // Outside: the nearest edge cell.
        assert_eq!(a.cells.index(&[7.0, 1.0]), 7);
        assert_eq!(a.cells.index(&[-3.0, -9.0]), 0);
    }

    #[test]
    fn a_policy_enters_a_cell_only_when_it_beats_the_incumbent() {
        let mut a = grid();
        assert!(a.insert(elite(1.0, &[0.1, 0.1], 0)));
        // Same cell, lower and equal quality: refused, incumbent kept.
        assert!(!a.insert(elite(0.5, &[0.2, 0.2], 1)));
        assert!(!a.insert(elite(1.0, &[0.2, 0.2], 2)));
        assert_eq!(
            a.elites[a.cells.index(&[0.1, 0.1])].as_ref().unwrap().agent,
            0
        );
        // Higher quality replaces it, with its own exact BD.
        assert!(a.insert(elite(2.0, &[0.2, 0.2], 3)));
        let e = a.elites[a.cells.index(&[0.1, 0.1])].as_ref().unwrap();
        assert_eq!((e.agent, e.bd.clone()), (3, vec![0.2, 0.2]));
        // Another cell fills independently; non-finite never enters.
        assert!(a.insert(elite(-1.0, &[0.9, -0.9], 4)));
        assert!(!a.insert(elite(f64::NAN, &[0.6, 0.6], 5)));
        assert!(!a.insert(elite(3.0, &[f64::INFINITY, 0.6], 6)));
        let m = a.metrics();
        assert_eq!(m.elites, 2);
        assert_eq!(m.qd_score, 1.0);
        assert_eq!(m.coverage, 0.25);
        assert_eq!(m.max_fitness, Some(2.0));
    }

    #[test]
    fn the_qd_score_subtracts_the_offset_and_the_archive_reads_back() {
        let mut a = grid();
        a.offset = -10.0;
        a.insert(elite(-1.0, &[0.9, -0.9], 4));
        a.insert(elite(2.0, &[0.1, 0.9], 5));
        assert_eq!(a.metrics().qd_score, 9.0 + 12.0);
        let mut b = grid();
        b.offset = -10.0;
        b.restore(&a.to_json()).unwrap();
        assert_eq!(b.elites, a.elites);
        let mut small = Archive::new(
            Cells::Grid {
                dims: vec![2],
                bounds: vec![(0.0, 1.0)],
            },
            0.0,
        );
        let err = small.restore(&a.to_json()).unwrap_err();
        assert!(err.contains("cells changed"), "{err}");
    }

    #[test]
    fn cvt_centroids_cover_the_bounds_and_cells_are_nearest_centroids() {
        let bounds = [(0.0, 1.0), (0.0, 2.0)];
        let cells = Cells::cvt(16, &bounds, &mut rng_for(7, &[1]));
        let Cells::Cvt { centroids } = &cells else {
            panic!("not a CVT")
        };
        assert_eq!(centroids.len(), 16);
        for c in centroids {
            assert!(
                (0.0..=1.0).contains(&c[0]) && (0.0..=2.0).contains(&c[1]),
                "{c:?}"
            );
        }
        // Seeded: the same centroids again.
        assert_eq!(cells, Cells::cvt(16, &bounds, &mut rng_for(7, &[1])));
        // Each corner's cell is the centroid nearest it (checked by brute force).
        for p in [[0.0, 0.0], [1.0, 2.0], [0.5, 1.0]] {
            let i = cells.index(&p);
            let d = |c: &Vec<f64>| dist2(c, &p);
            assert!(centroids.iter().all(|c| d(c) >= d(&centroids[i])));
        }
    }

    #[test]
    fn kmeans_separates_well_separated_blobs() {
        let mut pts = Vec::new();
        for (cx, cy) in [(0.0, 0.0), (10.0, 0.0), (0.0, 10.0)] {
            for i in 0..5 {
                pts.push(vec![cx + 0.1 * i as f64, cy - 0.1 * i as f64]);
            }
        }
        let c = kmeans(&pts, 3, &mut rng_for(3, &[0]));
        for blob in 0..3 {
            let l = c.labels[blob * 5];
            assert!(c.labels[blob * 5..blob * 5 + 5].iter().all(|&x| x == l));
        }
        let mut distinct = c.labels.clone();
        distinct.sort();
        distinct.dedup();
        assert_eq!(distinct.len(), 3);
        // k above the point count: one cluster per point.
        assert_eq!(
            kmeans(&pts[..2], 5, &mut rng_for(3, &[0])).centroids.len(),
            2
        );
    }
}
