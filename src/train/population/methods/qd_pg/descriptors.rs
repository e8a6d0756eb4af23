//! QD-PG's archive of state descriptors and the diversity reward scored
//! against it: a state's reward is the novelty of its descriptor, the mean
//! Euclidean distance to its k nearest stored descriptors (the paper's
//! r_D, a sum over the k nearest, divided by k). A descriptor is stored
//! only when it is farther than a threshold from every one stored, so the
//! archive spreads over descriptor space instead of piling up where the
//! policies already go; once full, the oldest is replaced.

use candle_core::{Device, Tensor};

pub struct Descriptors {
    width: usize,
    capacity: usize,
    threshold: f64,
    /// Row-major, `len × width`.
    data: Vec<f32>,
    /// Where the next descriptor goes once full (the oldest).
    next: usize,
}

fn distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| {
            let d = f64::from(x) - f64::from(y);
            d * d
        })
        .sum::<f64>()
        .sqrt()
}

impl Descriptors {
    pub fn new(width: usize, capacity: usize, threshold: f64) -> Descriptors {
        Descriptors {
            width,
            capacity,
            threshold,
            data: Vec::new(),
            next: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.data.len() / self.width.max(1)
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    fn rows(&self) -> impl Iterator<Item = &[f32]> {
        self.data.chunks(self.width.max(1))
    }

    /// Stores `d` if it is farther than the threshold from every stored
    /// descriptor; returns whether it did.
    pub fn insert(&mut self, d: &[f32]) -> bool {
        if d.len() != self.width || d.iter().any(|x| !x.is_finite()) {
            return false;
        }
        if self.rows().any(|r| distance(r, d) <= self.threshold) {
            return false;
        }
        if self.len() < self.capacity {
            self.data.extend_from_slice(d);
        } else {
            let at = self.next * self.width;
            self.data[at..at + self.width].copy_from_slice(d);
            self.next = (self.next + 1) % self.capacity;
        }
        true
    }

    /// The novelty of `d`: the mean distance to its `k` nearest stored
    /// descriptors (all of them when fewer are stored; 0 when none are).
    pub fn novelty(&self, d: &[f32], k: usize) -> f64 {
        let mut dist: Vec<f64> = self.rows().map(|r| distance(r, d)).collect();
        let k = k.min(dist.len());
        if k == 0 {
            return 0.0;
        }
        if k < dist.len() {
            dist.select_nth_unstable_by(k - 1, f64::total_cmp);
        }
        let mut nearest = dist[..k].to_vec();
        // Summed in order, so the value does not depend on the selection's
        // internal order.
        nearest.sort_by(f64::total_cmp);
        nearest.iter().sum::<f64>() / k as f64
    }

    /// The resume point's part: the stored rows (`[len, width]`) and the
    /// replacement cursor.
    pub fn save(&self) -> candle_core::Result<(Tensor, usize)> {
        let t = Tensor::from_vec(self.data.clone(), (self.len(), self.width), &Device::Cpu)?;
        Ok((t, self.next))
    }

    pub fn restore(&mut self, rows: &Tensor, next: usize) -> Result<(), String> {
        let dims = rows.dims();
        if dims.len() != 2 || dims[1] != self.width || dims[0] > self.capacity {
            return Err(format!(
                "the state descriptors have shape {dims:?}, expected at most {} rows of {}",
                self.capacity, self.width
            ));
        }
        self.data = rows
            .flatten_all()
            .and_then(|t| t.to_vec1())
            .map_err(|e| e.to_string())?;
        self.next = next;
        Ok(())
    }
}
