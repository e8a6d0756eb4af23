//! The `diversity:` YAML section (docs/diversity.md) and its errors.
//!
//! serde does the parsing with `deny_unknown_fields`, so serde_yaml reports
//! every unknown key and bad value with a line and column. Reading the file,
//! its limits and turning serde_yaml's messages into located plain data
//! ([`Problem`], with a "did you mean") are [`crate::yaml`]'s, shared with the
//! training config.
//!
//! Checks that need the BD names (weights) run in [`DiversityConfig::build`],
//! after serde; their location is found by looking the key up in the source
//! text ([`LoadedConfig::build`]).

use super::measure::{Kernel, Measure, MeasureKind, Norm};
use crate::yaml::{self, did_you_mean, find_key, find_key_from, locate, ConfigError, Problem};
use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// The `diversity:` section as written.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a mapping like `measure: mean_pairwise`"
)]
pub struct DiversityConfig {
    pub measure: MeasureName,
    /// For `mean_pairwise` (default `l2`, eq. 26).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub norm: Option<Norm>,
    /// For `dpp` (default `laplacian` over `l1`, bandwidth 2: eq. 27).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernel: Option<KernelConfig>,
    /// Per-BD weights by name: `name` (every entry of a vector BD) or
    /// `name[i]` (one entry, overriding `name`). Unlisted entries weigh 1.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub weights: BTreeMap<String, Weight>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MeasureName {
    MeanPairwise,
    Dpp,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a mapping like `{ kind: laplacian, norm: l1, bandwidth: 2 }`"
)]
pub struct KernelConfig {
    pub kind: KernelKind,
    /// Laplacian only (default `l1`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub norm: Option<Norm>,
    /// Default 2 for the Laplacian (eq. 27) and 1 for the RBF.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bandwidth: Option<Positive>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    Laplacian,
    Rbf,
}

/// A finite number > 0 (checked while parsing, so the error has a location).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Positive(pub f64);

impl<'de> Deserialize<'de> for Positive {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = f64::deserialize(d)?;
        if v.is_finite() && v > 0.0 {
            Ok(Positive(v))
        } else {
            Err(serde::de::Error::custom(format!(
                "bandwidth must be a finite number > 0, got {v}"
            )))
        }
    }
}

/// A finite number >= 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Weight(pub f64);

impl<'de> Deserialize<'de> for Weight {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = f64::deserialize(d)?;
        if v.is_finite() && v >= 0.0 {
            Ok(Weight(v))
        } else {
            Err(serde::de::Error::custom(format!(
                "a weight must be a finite number >= 0, got {v}"
            )))
        }
    }
}

/// A problem found in a config that parsed, while building its measure.
#[derive(Debug, Clone, PartialEq)]
pub enum BuildError {
    UnknownBd {
        name: String,
        suggestion: Option<String>,
        known: Vec<String>,
    },
    /// A key that does not apply to the chosen measure or kernel; `key` is its
    /// path, for locating it.
    Misplaced {
        key: Vec<&'static str>,
        message: String,
    },
}

impl fmt::Display for BuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BuildError::UnknownBd {
                name,
                suggestion,
                known,
            } => {
                let p = Problem::UnknownBd {
                    name: name.clone(),
                    suggestion: suggestion.clone(),
                    known: known.clone(),
                };
                p.fmt(f)
            }
            BuildError::Misplaced { message, .. } => f.write_str(message),
        }
    }
}

impl std::error::Error for BuildError {}

impl DiversityConfig {
    /// The measure for BD entries named `bd_names` (in the spec's order, vector
    /// BDs expanded as `name[i]`).
    pub fn build(&self, bd_names: &[String]) -> Result<Measure, BuildError> {
        let kind = match self.measure {
            MeasureName::MeanPairwise => {
                if self.kernel.is_some() {
                    return Err(BuildError::Misplaced {
                        key: vec!["kernel"],
                        message: "`kernel` applies only to `measure: dpp`".into(),
                    });
                }
                MeasureKind::MeanPairwise {
                    norm: self.norm.unwrap_or(Norm::L2),
                }
            }
            MeasureName::Dpp => {
                if self.norm.is_some() {
                    return Err(BuildError::Misplaced {
                        key: vec!["norm"],
                        message: "a top-level `norm` applies only to mean_pairwise; for dpp write \
                                  `kernel: { kind: laplacian, norm: ... }`"
                            .into(),
                    });
                }
                let k = self.kernel.clone().unwrap_or(KernelConfig {
                    kind: KernelKind::Laplacian,
                    norm: None,
                    bandwidth: None,
                });
                let kernel = match k.kind {
                    KernelKind::Laplacian => Kernel::Laplacian {
                        norm: k.norm.unwrap_or(Norm::L1),
                        bandwidth: k.bandwidth.map_or(2.0, |b| b.0),
                    },
                    KernelKind::Rbf => {
                        if k.norm.is_some() {
                            return Err(BuildError::Misplaced {
                                key: vec!["kernel", "norm"],
                                message:
                                    "the rbf kernel is always over squared l2; `norm` is only \
                                          for `kind: laplacian`"
                                        .into(),
                            });
                        }
                        Kernel::Rbf {
                            bandwidth: k.bandwidth.map_or(1.0, |b| b.0),
                        }
                    }
                };
                MeasureKind::Dpp { kernel }
            }
        };
        let base = |n: &str| -> String {
            match n.find('[') {
                Some(i) if n.ends_with(']') => n[..i].to_string(),
                _ => n.to_string(),
            }
        };
        for key in self.weights.keys() {
            if !bd_names.iter().any(|n| n == key || base(n) == *key) {
                let mut known: Vec<String> = bd_names.iter().map(|n| base(n)).collect();
                known.extend(bd_names.iter().cloned());
                known.sort();
                known.dedup();
                return Err(BuildError::UnknownBd {
                    name: key.clone(),
                    suggestion: did_you_mean(key, &known),
                    known,
                });
            }
        }
        let weights = bd_names
            .iter()
            .map(|n| {
                self.weights
                    .get(n)
                    .or_else(|| self.weights.get(&base(n)))
                    .map_or(1.0, |w| w.0)
            })
            .collect();
        Ok(Measure::with_names(kind, weights, bd_names.to_vec()))
    }
}

/// A parsed config with its source, so later errors can point into it.
#[derive(Debug, Clone)]
pub struct LoadedConfig {
    pub config: DiversityConfig,
    file: String,
    src: String,
    /// Whether the measure sat under a top-level `diversity:` key.
    wrapped: bool,
}

impl LoadedConfig {
    /// [`DiversityConfig::build`], with the error located in the file.
    pub fn build(&self, bd_names: &[String]) -> Result<Measure, ConfigError> {
        self.config.build(bd_names).map_err(|e| {
            let mut path: Vec<&str> = if self.wrapped {
                vec!["diversity"]
            } else {
                vec![]
            };
            let problem = match e {
                BuildError::UnknownBd {
                    name,
                    suggestion,
                    known,
                } => {
                    path.push("weights");
                    let at =
                        find_key(&self.src, &path).and_then(|o| find_key_from(&self.src, o, &name));
                    let problem = Problem::UnknownBd {
                        name,
                        suggestion,
                        known,
                    };
                    return ConfigError::Invalid {
                        file: self.file.clone(),
                        at: at.map(|o| locate(&self.src, o)),
                        problem: Box::new(problem),
                    };
                }
                BuildError::Misplaced { key, message } => {
                    path.extend(key);
                    Problem::Other { message }
                }
            };
            let at = find_key(&self.src, &path).map(|o| locate(&self.src, o));
            ConfigError::Invalid {
                file: self.file.clone(),
                at,
                problem: Box::new(problem),
            }
        })
    }
}

/// Reads a diversity config file: a bare measure mapping, or a training
/// config with a top-level `diversity:` key (its other keys are ignored).
pub fn load_file(path: &std::path::Path) -> Result<LoadedConfig, ConfigError> {
    let src = yaml::read(path)?;
    parse_str(&src, &path.display().to_string())
}

/// [`load_file`] on a string; `file` labels the errors.
pub fn parse_str(src: &str, file: &str) -> Result<LoadedConfig, ConfigError> {
    #[derive(Deserialize)]
    struct Wrapped {
        diversity: DiversityConfig,
    }
    let value: serde_yaml::Value = yaml::from_str(src, file)?;
    let wrapped = value
        .as_mapping()
        .is_some_and(|m| m.contains_key("diversity"));
    let config = if wrapped {
        yaml::from_str::<Wrapped>(src, file)?.diversity
    } else {
        yaml::from_str::<DiversityConfig>(src, file)?
    };
    Ok(LoadedConfig {
        config,
        file: file.to_string(),
        src: src.to_string(),
        wrapped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn weights_by_group_and_entry() {
        let c = parse_str(
            "measure: mean_pairwise\nweights: { torque: 2, \"torque[1]\": 3 }\n",
            "t",
        )
        .unwrap();
        let m = c
            .build(&names(&["game_time", "torque[0]", "torque[1]"]))
            .unwrap();
        assert_eq!(m.weights(), &[1.0, 2.0, 3.0]);
    }

    #[test]
    fn suggestions() {
        assert_eq!(
            did_you_mean("nrom", &names(&["measure", "norm"])).as_deref(),
            Some("norm")
        );
        assert_eq!(did_you_mean("zzzzzz", &names(&["measure", "norm"])), None);
    }
}
