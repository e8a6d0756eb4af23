//! The monitor: running averages of each agent's return and final BDs over
//! its last `monitor.window` training episodes (R_j and B̂_j).

use crate::train::experience::Episode;
use std::collections::VecDeque;

pub struct Monitor {
    pub windows: Vec<VecDeque<(f64, Vec<f64>)>>,
    cap: usize,
}

impl Monitor {
    pub fn new(agents: usize, cap: usize) -> Monitor {
        Monitor {
            windows: vec![VecDeque::new(); agents],
            cap,
        }
    }

    pub fn push(&mut self, j: usize, eps: &[Episode]) {
        for e in eps {
            let w = &mut self.windows[j];
            w.push_back((e.ret, e.bd.clone()));
            while w.len() > self.cap {
                w.pop_front();
            }
        }
    }

    /// Every agent has finished an episode.
    pub fn ready(&self) -> bool {
        self.windows.iter().all(|w| !w.is_empty())
    }

    /// R_j per agent (0 before its first episode).
    pub fn returns(&self) -> Vec<f64> {
        self.windows
            .iter()
            .map(|w| w.iter().map(|x| x.0).sum::<f64>() / w.len().max(1) as f64)
            .collect()
    }

    /// B̂_j per agent, `l` entries each.
    pub fn bds(&self, l: usize) -> Vec<Vec<f64>> {
        self.windows
            .iter()
            .map(|w| {
                let mut m = vec![0.0; l];
                for (_, b) in w {
                    for (x, y) in m.iter_mut().zip(b) {
                        *x += y / w.len() as f64;
                    }
                }
                m
            })
            .collect()
    }
}
