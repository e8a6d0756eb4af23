//! The run directory: its lock, atomic writes, and the resume state.
//!
//! ```text
//! RUN/config.yaml          the config as given (and spec.bd, the spec)
//! RUN/metrics.jsonl        one line per update
//! RUN/archive.jsonl        `qsd score`'s format, one record per agent per archive point
//! RUN/ckpt/aJ_sSTEP.safetensors   the checkpoints the archive references
//! RUN/state/state.json     the resume point (written last, atomically)
//! RUN/state/state-K.safetensors   every agent's parameters and Adam moments at it
//! RUN/spec.ir              the spec's canonical form, for `--resume` to compare
//! RUN/lock                 the writer's pid; an OS lock while a run is active
//! ```
//!
//! Taking the directory (fresh or resumed, without touching what qsd did
//! not write) is [`prepare_fresh`] / [`prepare_resume`].

use super::agent::Agent;
use super::nets::{load_tensors, save_tensors};
use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

mod lock;
mod prepare;
mod spec_id;

pub use lock::Lock;
pub use prepare::{
    clean_temp_files, expand_home, fresh_path, prepare_fresh, prepare_resume, Prepared,
};
pub use spec_id::{canonical as canonical_spec, differences as spec_differences};

/// Per-agent state besides the tensors.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct AgentState {
    pub lr: f64,
    pub entropy_coef: f64,
    pub adam_t: u64,
    /// The monitor's window: (return, final BD) of recent episodes.
    pub window: VecDeque<(f64, Vec<f64>)>,
}

/// `state/state.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct State {
    pub iteration: u64,
    /// Env steps per agent done.
    pub steps: u64,
    pub next_archive: u64,
    pub next_exploit: u64,
    pub tensors: String,
    pub agents: Vec<AgentState>,
}

pub fn state_path(dir: &Path) -> PathBuf {
    dir.join("state").join("state.json")
}

/// Saves every agent's tensors and then `state.json` (both atomically), and
/// removes the previous tensors file.
pub fn save_state(dir: &Path, agents: &[Agent], mut state: State) -> Result<(), String> {
    let sdir = dir.join("state");
    std::fs::create_dir_all(&sdir).map_err(|e| format!("{}: {e}", sdir.display()))?;
    let name = format!("state-{}.safetensors", state.iteration);
    let mut tensors: Vec<(String, Tensor)> = Vec::new();
    for (j, a) in agents.iter().enumerate() {
        for (n, v) in a.named_vars() {
            tensors.push((format!("a{j}.{n}"), v.as_tensor().clone()));
        }
        for (k, (m, v)) in a.opt.m.iter().zip(&a.opt.v).enumerate() {
            tensors.push((format!("a{j}.adam.m.{k}"), m.clone()));
            tensors.push((format!("a{j}.adam.v.{k}"), v.clone()));
        }
    }
    let path = sdir.join(&name);
    save_tensors(&path, &tensors).map_err(|e| format!("{}: {e}", path.display()))?;
    let old = std::fs::read_to_string(state_path(dir))
        .ok()
        .and_then(|s| serde_json::from_str::<State>(&s).ok())
        .map(|s| s.tensors);
    state.tensors = name.clone();
    let json = serde_json::to_vec_pretty(&state).map_err(|e| e.to_string())?;
    crate::score::write_atomic(&state_path(dir), &json).map_err(|e| e.to_string())?;
    if let Some(old) = old.filter(|o| *o != name) {
        let _ = std::fs::remove_file(sdir.join(old));
    }
    Ok(())
}

/// Reads the resume point and restores every agent's tensors from it.
pub fn load_state(dir: &Path, agents: &mut [Agent]) -> Result<State, String> {
    let p = state_path(dir);
    let text = std::fs::read_to_string(&p).map_err(|e| {
        format!(
            "{}: {e} (the run has no checkpoint yet; start it again without --resume)",
            p.display()
        )
    })?;
    let state: State = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
    if state.agents.len() != agents.len() {
        return Err(format!(
            "{}: {} agents, the config has {}",
            p.display(),
            state.agents.len(),
            agents.len()
        ));
    }
    let tp = dir.join("state").join(&state.tensors);
    let map = load_tensors(&tp).map_err(|e| format!("{}: {e}", tp.display()))?;
    let get = |k: &str| {
        map.get(k)
            .cloned()
            .ok_or_else(|| format!("{}: tensor `{k}` is missing", tp.display()))
    };
    for (j, (a, s)) in agents.iter_mut().zip(&state.agents).enumerate() {
        for (n, v) in a.named_vars() {
            let t = get(&format!("a{j}.{n}"))?;
            v.set(&t)
                .map_err(|e| format!("{}: `a{j}.{n}`: {e}", tp.display()))?;
        }
        for k in 0..a.opt.m.len() {
            a.opt.m[k] = get(&format!("a{j}.adam.m.{k}"))?;
            a.opt.v[k] = get(&format!("a{j}.adam.v.{k}"))?;
        }
        a.opt.t = s.adam_t;
        a.opt.lr = s.lr;
        a.entropy_coef = s.entropy_coef;
    }
    Ok(state)
}

/// Keeps only the lines of a JSONL file whose `step` is at most `max_step`
/// (header lines without a step are kept); atomically.
pub fn truncate_jsonl(path: &Path, max_step: u64) -> Result<(), String> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(());
    };
    let mut out = String::new();
    for line in text.lines() {
        if line.trim().is_empty() {
            continue;
        }
        let step = serde_json::from_str::<serde_json::Value>(line)
            .ok()
            .map(|v| v.get("step").and_then(|s| s.as_u64()));
        match step {
            // A torn last line (kill -9 mid-write) is dropped.
            None => continue,
            Some(Some(s)) if s > max_step => continue,
            _ => {}
        }
        out.push_str(line);
        out.push('\n');
    }
    crate::score::write_atomic(path, out.as_bytes()).map_err(|e| e.to_string())
}

/// Writes one agent's checkpoint (all its networks) for the archive.
pub fn save_checkpoint(path: &Path, agent: &Agent) -> Result<(), String> {
    let tensors: Vec<(String, Tensor)> = agent
        .named_vars()
        .into_iter()
        .map(|(n, v)| (n, v.as_tensor().clone()))
        .collect();
    save_tensors(path, &tensors).map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncation_keeps_headers_and_drops_torn_lines() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.jsonl");
        std::fs::write(
            &p,
            "{\"bd_names\":[\"x\"]}\n{\"step\":1}\n{\"step\":5}\n{\"ste",
        )
        .unwrap();
        truncate_jsonl(&p, 2).unwrap();
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "{\"bd_names\":[\"x\"]}\n{\"step\":1}\n"
        );
    }
}
