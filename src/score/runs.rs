//! Run directories as `qsd score` reads them: the archive, what the run was
//! (method, env, spec, seed, from `config.yaml` and `spec.bd`) and the
//! population's mean quality over training (from `metrics.jsonl`).
//!
//! The config is read as plain YAML, not through the trainer's schema, so a
//! run written by an older or newer trainer (other sections, other backbones)
//! still scores: only `method`, `env.id` and `seed` are looked at.

use super::archive::{self, Archive, ArchiveError};
use std::path::{Path, PathBuf};

/// The marker file `qsd cross-eval` writes into the run directories it makes;
/// it names the run the checkpoints come from.
pub const CROSS_EVAL_MARKER: &str = "cross-eval.json";

/// One training run, as scored.
#[derive(Debug, Clone)]
pub struct Run {
    pub dir: PathBuf,
    /// `config.yaml`'s `method` (`qsd-pbt` when absent, the trainer's
    /// default), with " CE" appended for a cross-evaluated run.
    pub method: String,
    pub env_id: String,
    /// The spec's text (`spec.bd`), to tell runs of different specs apart;
    /// `None` for a run directory without one (then the BD names decide).
    pub spec: Option<String>,
    pub seed: Option<u64>,
    pub archive: Archive,
    /// The population's mean running quality per update, or why there is none.
    pub quality: Result<Vec<QualityPoint>, String>,
    /// An archive method's QD metrics (QD score, coverage, max fitness,
    /// elites) from the last `metrics.jsonl` line that has them; `None`
    /// for a run without a QD archive.
    pub qd: Option<serde_json::Value>,
}

/// One `metrics.jsonl` line, reduced to what "#step" needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QualityPoint {
    /// Env steps per agent done.
    pub step: u64,
    /// The mean over agents of the monitor's running return.
    pub mean_quality: f64,
    /// Every agent had finished an episode: no `R` entry is the monitor's
    /// exact 0 of an agent that has none yet.
    pub all_played: bool,
}

/// A run directory that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    #[error("{}: {message}", .path.display())]
    Invalid { path: PathBuf, message: String },
}

impl RunError {
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::Archive(e) => e.exit_code(),
            RunError::Invalid { .. } => 1,
        }
    }
}

/// Reads run directory `dir`: `archive.jsonl` and `config.yaml` are required,
/// `spec.bd` and `metrics.jsonl` optional.
pub fn read_run(dir: &Path) -> Result<Run, RunError> {
    let invalid = |path: PathBuf, message: String| RunError::Invalid { path, message };
    let archive = archive::read(&dir.join("archive.jsonl"))?;
    let cfg_path = dir.join("config.yaml");
    let src = std::fs::read_to_string(&cfg_path).map_err(|e| {
        invalid(
            cfg_path.clone(),
            format!("{e} (a run directory holds the config it was trained with)"),
        )
    })?;
    let yaml: serde_yaml::Value = serde_yaml::from_str(&src)
        .map_err(|e| invalid(cfg_path.clone(), format!("not YAML: {e}")))?;
    let env_id = yaml
        .get("env")
        .and_then(|e| e.get("id"))
        .and_then(serde_yaml::Value::as_str)
        .ok_or_else(|| invalid(cfg_path.clone(), "has no `env: { id: ... }`".into()))?
        .to_string();
    let mut method = match yaml.get("method") {
        None => "qsd-pbt".to_string(),
        Some(m) => m
            .as_str()
            .ok_or_else(|| invalid(cfg_path.clone(), "`method` must be a string".into()))?
            .to_string(),
    };
    if dir.join(CROSS_EVAL_MARKER).exists() {
        method.push_str(" CE");
    }
    let seed = yaml.get("seed").and_then(serde_yaml::Value::as_u64);
    let spec = std::fs::read_to_string(dir.join("spec.bd")).ok();
    let quality = read_quality(&dir.join("metrics.jsonl"));
    let qd = last_qd(&dir.join("metrics.jsonl"));
    Ok(Run {
        dir: dir.to_path_buf(),
        method,
        env_id,
        spec,
        seed,
        archive,
        quality,
        qd,
    })
}

/// The `qd` object of the last `metrics.jsonl` line with one (an archive
/// method writes its QD metrics into every line); `None` when there is
/// none or the file does not read (a torn last line is skipped).
pub fn last_qd(path: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines().rev().find_map(|line| {
        let v: serde_json::Value = serde_json::from_str(line).ok()?;
        v.get("qd").filter(|q| q.is_object()).cloned()
    })
}

/// The population's mean quality per `metrics.jsonl` line; an `Err` says why
/// "#step" cannot be read (the message names the file).
pub fn read_quality(path: &Path) -> Result<Vec<QualityPoint>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut points = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let at = |m: &str| format!("{}:{}: {m}", path.display(), k + 1);
        let v: serde_json::Value = match serde_json::from_str(line) {
            Ok(v) => v,
            // A run killed mid-write leaves a torn last line: the rest counts.
            Err(_) if k + 1 == text.lines().count() => break,
            Err(e) => return Err(at(&format!("not JSON: {e}"))),
        };
        let step = v
            .get("step")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| at("has no `step`"))?;
        let r: Vec<f64> = v
            .get("R")
            .and_then(serde_json::Value::as_array)
            .ok_or_else(|| at("has no `R` (the agents' running returns)"))?
            .iter()
            .map(|x| x.as_f64().ok_or_else(|| at("`R` holds a non-number")))
            .collect::<Result<_, _>>()?;
        if r.is_empty() {
            return Err(at("`R` is empty"));
        }
        points.push(QualityPoint {
            step,
            mean_quality: r.iter().sum::<f64>() / r.len() as f64,
            all_played: r.iter().all(|&x| x != 0.0),
        });
    }
    Ok(points)
}

/// "#step": the env steps per agent at the first update where the
/// population's mean quality reaches `threshold`; `None` when it never does.
/// A threshold ≤ 0 (every return negative) would be "reached" by the
/// monitor's 0 before any episode ends, so there only lines where every
/// agent has finished an episode count; above 0 such lines cannot reach it
/// and every line counts, as before.
pub fn steps_to_reach(points: &[QualityPoint], threshold: f64) -> Option<u64> {
    points
        .iter()
        .filter(|p| threshold > 0.0 || p.all_played)
        .find(|p| p.mean_quality >= threshold)
        .map(|p| p.step)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_crossing_counts_not_the_last() {
        let p = |step, q| QualityPoint {
            step,
            mean_quality: q,
            all_played: true,
        };
        let pts = [p(100, 1.0), p(200, 9.0), p(300, 5.0), p(400, 9.5)];
        assert_eq!(steps_to_reach(&pts, 9.0), Some(200));
        assert_eq!(steps_to_reach(&pts, 9.6), None);
    }

    #[test]
    fn a_negative_threshold_is_not_reached_before_every_agent_has_played() {
        // Pendulum's first line: no episode yet, the monitor's 0 for both.
        let unplayed = QualityPoint {
            step: 400,
            mean_quality: 0.0,
            all_played: false,
        };
        let played = |step, q| QualityPoint {
            step,
            mean_quality: q,
            all_played: true,
        };
        let pts = [unplayed, played(800, -1230.0), played(1200, -1200.0)];
        assert_eq!(steps_to_reach(&pts, -1214.0), Some(1200));
        assert_eq!(steps_to_reach(&pts, 5.0), None);
    }
}
