//! The run directory: its lock, atomic writes, and the resume state.
//!
//! ```text
//! RUN/config.yaml          the config as given (and spec.bd, the spec)
//! RUN/metrics.jsonl        one line per update
//! RUN/archive.jsonl        `qsd score`'s format, one record per agent per archive point
//! RUN/ckpt/aJ_sSTEP.safetensors   the checkpoints the archive references
//! RUN/state/state.json     the resume point (written last, atomically)
//! RUN/state/state-K.safetensors   every agent's parameters and optimizer moments at it, by name
//! RUN/spec.ir              the spec's canonical form, for `--resume` to compare
//! RUN/lock                 the writer's pid; an OS lock while a run is active
//! ```
//!
//! Taking the directory (fresh or resumed, without touching what qsd did
//! not write) is [`prepare_fresh`] / [`prepare_resume`].

use super::backbone::{Backbone, OptimizerState};
use super::nets::{load_tensors, save_tensors};
use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::path::{Path, PathBuf};

mod lock;
mod prepare;
mod spec_id;

pub use lock::Lock;
pub use prepare::{
    clean_temp_files, expand_home, fresh_path, prepare_fresh, prepare_resume, Prepared,
};
pub use spec_id::{canonical as canonical_spec, differences as spec_differences};

/// Per-agent state besides the tensors, by name.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct AgentState {
    /// The hyperparameters PBT perturbs (`Backbone::hyper`).
    pub hyper: BTreeMap<String, f64>,
    /// Steps taken per optimizer.
    pub optimizer_steps: BTreeMap<String, u64>,
    /// The monitor's window: (return, final BD) of recent episodes.
    pub window: VecDeque<(f64, Vec<f64>)>,
}

impl AgentState {
    /// `agent`'s scalars and the monitor's `window` for it.
    pub fn of(agent: &dyn Backbone, window: VecDeque<(f64, Vec<f64>)>) -> AgentState {
        AgentState {
            hyper: agent
                .hyper()
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            optimizer_steps: agent.optimizer_state().steps.into_iter().collect(),
            window,
        }
    }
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
pub fn save_state(
    dir: &Path,
    agents: &[Box<dyn Backbone>],
    mut state: State,
) -> Result<(), String> {
    let sdir = dir.join("state");
    std::fs::create_dir_all(&sdir).map_err(|e| format!("{}: {e}", sdir.display()))?;
    let name = format!("state-{}.safetensors", state.iteration);
    let mut tensors: Vec<(String, Tensor)> = Vec::new();
    for (j, a) in agents.iter().enumerate() {
        for (n, t) in a.parameters() {
            tensors.push((format!("a{j}.{n}"), t));
        }
        for (n, t) in a.optimizer_state().moments {
            tensors.push((format!("a{j}.opt.{n}"), t));
        }
    }
    let path = sdir.join(&name);
    save_tensors(&path, &tensors).map_err(|e| format!("{}: {e}", path.display()))?;
    for (j, a) in agents
        .iter()
        .enumerate()
        .filter(|(_, a)| a.keeps_experience())
    {
        a.save_experience(&sdir.join(experience_file(&name, j)))?;
    }
    let old = std::fs::read_to_string(state_path(dir))
        .ok()
        .and_then(|s| serde_json::from_str::<State>(&s).ok())
        .map(|s| s.tensors);
    state.tensors = name.clone();
    let json = serde_json::to_vec_pretty(&state).map_err(|e| e.to_string())?;
    crate::score::write_atomic(&state_path(dir), &json).map_err(|e| e.to_string())?;
    if let Some(old) = old.filter(|o| *o != name) {
        let _ = std::fs::remove_file(sdir.join(&old));
        for j in 0..agents.len() {
            let _ = std::fs::remove_file(sdir.join(experience_file(&old, j)));
        }
    }
    Ok(())
}

/// Agent `j`'s experience file beside the resume tensors `tensors`
/// (`state-K.safetensors` → `replay-K-aJ.safetensors`): written before
/// `state.json` names `tensors`, so a kill in between leaves the previous
/// resume point and its files whole.
pub fn experience_file(tensors: &str, j: usize) -> String {
    let k = tensors
        .strip_prefix("state-")
        .and_then(|t| t.strip_suffix(".safetensors"))
        .unwrap_or(tensors);
    format!("replay-{k}-a{j}.safetensors")
}

/// Reads the resume point and restores every agent's tensors from it.
pub fn load_state(dir: &Path, agents: &mut [Box<dyn Backbone>]) -> Result<State, String> {
    let p = state_path(dir);
    let text = std::fs::read_to_string(&p).map_err(|e| {
        format!(
            "{}: {e} (the run has no checkpoint yet; start it again without --resume)",
            p.display()
        )
    })?;
    let state: State = serde_json::from_str(&text).map_err(|e| {
        // Before the backbone seam the optimizer state went by position.
        let hint = if text.contains("\"adam_t\"") {
            " (a resume state of an earlier qsd, whose optimizer moments went by position; \
             it cannot be resumed: start the run again in another directory — this one's \
             archive and checkpoints stay readable)"
        } else {
            ""
        };
        format!("{}: {e}{hint}", p.display())
    })?;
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
    for (j, (a, s)) in agents.iter_mut().zip(&state.agents).enumerate() {
        let (params, opt) = agent_tensors(&map, j, s);
        a.load(&params, Some(&opt))
            .map_err(|e| format!("{}: agent {j}: {e}", tp.display()))?;
        for (name, v) in &s.hyper {
            a.set_hyper(name, *v)
                .map_err(|e| format!("{}: agent {j}: {e}", p.display()))?;
        }
        if a.keeps_experience() {
            let ep = dir.join("state").join(experience_file(&state.tensors, j));
            a.load_experience(&ep)?;
        }
    }
    Ok(state)
}

/// Agent `j`'s parameters (`aJ.NAME`) and optimizer state (`aJ.opt.NAME`,
/// step counts from `s`) out of a resume state's tensors.
fn agent_tensors(
    map: &HashMap<String, Tensor>,
    j: usize,
    s: &AgentState,
) -> (HashMap<String, Tensor>, OptimizerState) {
    let prefix = format!("a{j}.");
    let mut params = HashMap::new();
    let mut opt = OptimizerState {
        steps: s
            .optimizer_steps
            .iter()
            .map(|(k, v)| (k.clone(), *v))
            .collect(),
        moments: Vec::new(),
    };
    for (k, t) in map {
        let Some(name) = k.strip_prefix(&prefix) else {
            continue;
        };
        match name.strip_prefix("opt.") {
            Some(m) => opt.moments.push((m.to_string(), t.clone())),
            None => {
                params.insert(name.to_string(), t.clone());
            }
        }
    }
    (params, opt)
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

/// Writes one agent's checkpoint (its parameters by name) for the archive.
pub fn save_checkpoint(path: &Path, parameters: &[(String, Tensor)]) -> Result<(), String> {
    save_tensors(path, parameters).map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A resume state from before the seam (positional Adam moments) is
    /// refused with a message that says why and what still works.
    #[test]
    fn a_positional_resume_state_is_refused_with_a_reason() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(d.path().join("state")).unwrap();
        std::fs::write(
            state_path(d.path()),
            r#"{"iteration":2,"steps":256,"next_archive":512,"next_exploit":256,
               "tensors":"state-2.safetensors",
               "agents":[{"lr":0.001,"entropy_coef":0.01,"adam_t":8,"window":[]}]}"#,
        )
        .unwrap();
        let e = load_state(d.path(), &mut []).unwrap_err();
        assert!(
            e.contains("state.json")
                && e.contains("earlier qsd")
                && e.contains("checkpoints stay readable"),
            "{e}"
        );
    }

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
