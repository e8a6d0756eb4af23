//! `method: dvd`'s section (`dvd:`): the DvD loss factor, the probe batch
//! and the kernel's length scale, with the QSD-PBT paper's defaults per
//! backbone (Table 9: TD3, factor 0.5 on 256 states; Table 10: PPO, 0.1 on
//! 512), and the checks that keep the section with its method.

use super::{Backbone, KeyProblem, Loaded, Method};
use crate::yaml;
use serde::{Deserialize, Serialize};

/// The most probe states: every agent embeds them every round, and the
/// batch is exchanged and kept in the resume state.
pub const MAX_PROBES: usize = 1 << 16;

/// `dvd:` as written; absent keys take the backbone's defaults
/// ([`DvdConfig::resolved`]).
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DvdConfig {
    /// Weight of −log det K in every agent's policy loss.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub factor: Option<f64>,
    /// States in the shared probe batch the embeddings are taken on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub probe_states: Option<usize>,
    /// ℓ of the squared-exponential kernel, per embedding entry (absent:
    /// the median heuristic, docs/training.md).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub length_scale: Option<f64>,
}

/// The DvD settings a run uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dvd {
    pub factor: f64,
    pub probe_states: usize,
    pub length_scale: Option<f64>,
}

impl DvdConfig {
    /// With the paper's defaults for `backbone` filled in.
    pub fn resolved(&self, backbone: Backbone) -> Dvd {
        let (factor, probes) = match backbone {
            Backbone::Td3 => (0.5, 256),
            Backbone::Ppo => (0.1, 512),
        };
        Dvd {
            factor: self.factor.unwrap_or(factor),
            probe_states: self.probe_states.unwrap_or(probes),
            length_scale: self.length_scale,
        }
    }
}

/// The section belongs to `method: dvd`, and its numbers are usable.
pub(super) fn problems(l: &Loaded) -> Vec<KeyProblem> {
    let c = &l.config;
    if c.method != Method::Dvd {
        if yaml::locate_key(&l.src, &["dvd"]).is_some() {
            return vec![(
                vec!["dvd"],
                format!(
                    "`dvd:` configures `method: dvd`, but this config trains with `method: {}`; \
                     remove the section or set `method: dvd`",
                    c.method.name()
                ),
            )];
        }
        return Vec::new();
    }
    let d = c.dvd.clone().unwrap_or_default();
    if let Some(f) = d.factor {
        if !(f.is_finite() && f >= 0.0) {
            return vec![(
                vec!["dvd", "factor"],
                format!(
                    "expected a finite number >= 0, got {f}; the DvD loss is −factor · log det K \
                     (Table 9: 0.5, Table 10: 0.1)"
                ),
            )];
        }
    }
    if let Some(p) = d.probe_states.filter(|&p| p > MAX_PROBES) {
        return vec![(
            vec!["dvd", "probe_states"],
            format!(
                "{p} probe states is more than the {MAX_PROBES} a round's embedding holds; \
                 the paper uses 256 (Table 9) and 512 (Table 10)"
            ),
        )];
    }
    if d.probe_states == Some(0) {
        return vec![(
            vec!["dvd", "probe_states"],
            "expected an integer >= 1, got 0; the embeddings are the policies' actions on this \
             many shared states (Table 9: 256, Table 10: 512)"
                .into(),
        )];
    }
    if let Some(s) = d.length_scale {
        if !(s.is_finite() && s > 0.0) {
            return vec![(
                vec!["dvd", "length_scale"],
                format!(
                    "expected a finite number > 0, got {s}; or leave it out for the median \
                     heuristic"
                ),
            )];
        }
    }
    Vec::new()
}
