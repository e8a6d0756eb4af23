//! The run directory: its lock, atomic writes, and the resume state.
//!
//! ```text
//! RUN/config.yaml          the config as given (and spec.bd, the spec)
//! RUN/metrics.jsonl        one line per update
//! RUN/archive.jsonl        `qsd score`'s format, one record per agent per archive point
//! RUN/ckpt/aJ_sSTEP.safetensors   the checkpoints the archive references
//! RUN/state/state.json     the resume point (written last, atomically)
//! RUN/state/state-K.safetensors   every agent's parameters, optimizer moments and counters at it, by name
//! RUN/spec.ir              the spec's canonical form, for `--resume` to compare
//! RUN/lock                 the writer's pid; an OS lock while a run is active
//! ```
//!
//! Taking the directory (fresh or resumed, without touching what qsd did
//! not write) is [`prepare_fresh`] / [`prepare_resume`].

use super::backbone::{Backbone, OptimizerState};
use super::nn::save_tensors;
use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::path::{Path, PathBuf};

pub mod exact;
pub mod experience;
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
    pub tensors: String,
    pub agents: Vec<AgentState>,
    /// The files under `state/` that the backbones wrote with
    /// `Backbone::save_experience` for this resume point (TD3: replay
    /// buffers); none for PPO.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub experience: Vec<String>,
    /// The population method's scalars (`PopulationMethod::save`; its
    /// tensors are in the tensors file).
    #[serde(default, skip_serializing_if = "serde_json::Map::is_empty")]
    pub method: serde_json::Map<String, serde_json::Value>,
    /// PBT's next exploitation step as a resume point of an earlier qsd
    /// wrote it (before the methods kept their own state); read, never
    /// written.
    #[serde(default, rename = "next_exploit", skip_serializing)]
    pub legacy_next_exploit: Option<u64>,
    /// Env steps the archive evaluations played, counted for the archive
    /// methods (`edo-cs`, `qd-pg`), whose evaluations are their
    /// generations' scoring; absent (0) for the others.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub eval_steps: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

impl State {
    /// The method's scalars, with an earlier resume point's
    /// `next_exploit` (PBT's) where the state has none of its own.
    pub fn method_scalars(&self) -> serde_json::Map<String, serde_json::Value> {
        let mut m = self.method.clone();
        if let (true, Some(n)) = (m.is_empty(), self.legacy_next_exploit) {
            m.insert("next_exploit".into(), n.into());
        }
        m
    }
}

/// Where agent `j` writes its experience for the resume point at
/// `iteration`: a file-name prefix under `RUN/state/`.
pub fn experience_prefix(dir: &Path, iteration: u64, j: usize) -> PathBuf {
    dir.join("state").join(format!("exp-{iteration}-a{j}"))
}

pub fn state_path(dir: &Path) -> PathBuf {
    dir.join("state").join("state.json")
}

/// Saves every agent's tensors and then `state.json` (both atomically), and
/// removes the previous tensors file.
pub fn save_state(dir: &Path, agents: &[Box<dyn Backbone>], state: State) -> Result<(), String> {
    let mut tensors: Vec<(String, Tensor)> = Vec::new();
    for (j, a) in agents.iter().enumerate() {
        tensors.extend(state_tensors(j, a.as_ref())?);
    }
    tensors.extend(exact::tensors(&state.agents)?);
    let experience = save_experience(dir, state.iteration, agents, 0)?;
    save_state_tensors(dir, tensors, state, experience)
}

/// Agents `first`, `first + 1`, … (`agents`) write their experience for the
/// resume point at `iteration` (`Backbone::save_experience`: TD3's replay
/// buffers); returns the file names, for `state.json`.
pub fn save_experience(
    dir: &Path,
    iteration: u64,
    agents: &[Box<dyn Backbone>],
    first: usize,
) -> Result<Vec<String>, String> {
    let sdir = dir.join("state");
    std::fs::create_dir_all(&sdir).map_err(|e| format!("{}: {e}", sdir.display()))?;
    let mut names = Vec::new();
    for (i, a) in agents.iter().enumerate() {
        let files = a.save_experience(&experience_prefix(dir, iteration, first + i))?;
        names.extend(
            files
                .iter()
                .filter_map(|f| f.file_name())
                .map(|f| f.to_string_lossy().into_owned()),
        );
    }
    Ok(names)
}

/// Agent `j`'s tensors as the resume state names them: parameters
/// `aJ.NAME`, optimizer moments `aJ.opt.NAME`, the backbone's counters
/// `aJ.counter.NAME` (f64, exact). A parameter's name never starts with
/// `opt.` or `counter.`.
pub fn state_tensors(j: usize, agent: &dyn Backbone) -> Result<Vec<(String, Tensor)>, String> {
    let mut out: Vec<(String, Tensor)> = agent
        .parameters()
        .into_iter()
        .map(|(n, t)| (format!("a{j}.{n}"), t))
        .collect();
    let opt = agent.optimizer_state();
    let counters = opt
        .counter_tensors(&format!("a{j}.{COUNTER}"))
        .map_err(|e| format!("agent {j}'s counters: {e}"))?;
    for (n, t) in opt.moments {
        out.push((format!("a{j}.opt.{n}"), t));
    }
    out.extend(counters);
    Ok(out)
}

/// The prefix of a counter's name in the resume state, after `aJ.`.
const COUNTER: &str = "counter.";

/// [`save_state`] from tensors already named by [`state_tensors`] (rank 0
/// of a run across ranks, which gathered them) and the experience files the
/// agents wrote ([`save_experience`]).
pub fn save_state_tensors(
    dir: &Path,
    tensors: Vec<(String, Tensor)>,
    mut state: State,
    experience: Vec<String>,
) -> Result<(), String> {
    let sdir = dir.join("state");
    std::fs::create_dir_all(&sdir).map_err(|e| format!("{}: {e}", sdir.display()))?;
    let name = format!("state-{}.safetensors", state.iteration);
    let path = sdir.join(&name);
    save_tensors(&path, &tensors).map_err(|e| format!("{}: {e}", path.display()))?;
    // Experience files (written before) and tensors first, state.json last:
    // a kill in between leaves the previous resume point whole.
    let old = std::fs::read_to_string(state_path(dir))
        .ok()
        .and_then(|s| serde_json::from_str::<State>(&s).ok());
    state.tensors = name.clone();
    state.experience = experience;
    let json = serde_json::to_vec_pretty(&state).map_err(|e| e.to_string())?;
    crate::score::write_atomic(&state_path(dir), &json).map_err(|e| e.to_string())?;
    if let Some(old) = old {
        let stale = std::iter::once(old.tensors).filter(|o| *o != name).chain(
            old.experience
                .into_iter()
                .filter(|f| !state.experience.contains(f)),
        );
        for f in stale {
            let _ = std::fs::remove_file(sdir.join(f));
        }
    }
    Ok(())
}

/// Reads the resume point and restores every agent's tensors from it.
pub fn load_state(dir: &Path, agents: &mut [Box<dyn Backbone>]) -> Result<State, String> {
    let (mut state, bytes) = read_state(dir)?;
    if state.agents.len() != agents.len() {
        return Err(format!(
            "{}: {} agents, the config has {}",
            state_path(dir).display(),
            state.agents.len(),
            agents.len()
        ));
    }
    let tp = dir.join("state").join(&state.tensors);
    let map = tensors_from_bytes(&bytes).map_err(|e| format!("{}: {e}", tp.display()))?;
    exact::apply(&map, &mut state.agents).map_err(|e| format!("{}: {e}", tp.display()))?;
    restore(dir, &state, &map, agents, 0).map_err(|e| format!("{}: {e}", tp.display()))?;
    Ok(state)
}

/// The resume point: `state.json` and the bytes of the tensors file it names.
pub fn read_state(dir: &Path) -> Result<(State, Vec<u8>), String> {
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
    let tp = dir.join("state").join(&state.tensors);
    let bytes = std::fs::read(&tp).map_err(|e| format!("{}: {e}", tp.display()))?;
    Ok((state, bytes))
}

/// A resume state's tensors file, read from its bytes.
pub fn tensors_from_bytes(bytes: &[u8]) -> Result<HashMap<String, Tensor>, String> {
    candle_core::safetensors::load_buffer(bytes, &candle_core::Device::Cpu)
        .map_err(|e| e.to_string())
}

/// Restores agents `first`, `first + 1`, … (`agents`) from a resume state's
/// tensors `map`, and their experience from the files under `dir`'s
/// `state/` (the run directory, or on a rank other than 0 a temporary one
/// that holds the files rank 0 sent it).
pub fn restore(
    dir: &Path,
    state: &State,
    map: &HashMap<String, Tensor>,
    agents: &mut [Box<dyn Backbone>],
    first: usize,
) -> Result<(), String> {
    for (i, a) in agents.iter_mut().enumerate() {
        let j = first + i;
        let s = state
            .agents
            .get(j)
            .ok_or_else(|| format!("agent {j} is not in the resume state"))?;
        let (params, opt) = agent_tensors(map, j, s).map_err(|e| format!("agent {j}: {e}"))?;
        a.load(&params, Some(&opt))
            .map_err(|e| format!("agent {j}: {e}"))?;
        for (name, v) in &s.hyper {
            a.set_hyper(name, *v)
                .map_err(|e| format!("agent {j}: {e}"))?;
        }
        a.load_experience(&experience_prefix(dir, state.iteration, j))?;
    }
    Ok(())
}

/// Agent `j`'s parameters (`aJ.NAME`) and optimizer state (`aJ.opt.NAME`,
/// `aJ.counter.NAME`, step counts from `s`) out of a resume state's tensors.
fn agent_tensors(
    map: &HashMap<String, Tensor>,
    j: usize,
    s: &AgentState,
) -> Result<(HashMap<String, Tensor>, OptimizerState), String> {
    let prefix = format!("a{j}.");
    let mut params = HashMap::new();
    let mut opt = OptimizerState {
        steps: s
            .optimizer_steps
            .iter()
            .map(|(k, v)| (k.clone(), *v))
            .collect(),
        ..OptimizerState::default()
    };
    for (k, t) in map {
        let Some(name) = k.strip_prefix(&prefix) else {
            continue;
        };
        if let Some(m) = name.strip_prefix("opt.") {
            opt.moments.push((m.to_string(), t.clone()));
        } else if let Some(c) = name.strip_prefix(COUNTER) {
            opt.insert_counter(c, t)?;
        } else {
            params.insert(name.to_string(), t.clone());
        }
    }
    Ok((params, opt))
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

#[cfg(test)]
mod experience_tests {
    use super::*;
    use crate::env::Action;
    use crate::train::backbone::ppo::Ppo;
    use crate::train::backbone::{ActSpace, Actor, Dims, Losses, Round};
    use crate::train::experience::Step;
    use crate::train::nn::rng_for;
    type Result<T> = crate::train::nn::Result<T>;
    type Fallible<T> = std::result::Result<T, String>;
    use rand::rngs::ChaCha8Rng;

    /// PPO with a stand-in for a replay buffer: `buffer` is written and read
    /// through the experience hooks.
    struct Buffered {
        ppo: Ppo,
        buffer: Vec<u8>,
    }

    impl Backbone for Buffered {
        fn round_steps(&self) -> usize {
            self.ppo.round_steps()
        }
        fn act(
            &mut self,
            o: &[f32],
            f: &[f32],
            n: usize,
            r: &mut ChaCha8Rng,
        ) -> Result<Vec<Action>> {
            self.ppo.act(o, f, n, r)
        }
        fn observe(
            &mut self,
            s: &Step,
            r: &Round<'_>,
            g: &mut ChaCha8Rng,
        ) -> Result<Option<Losses>> {
            self.ppo.observe(s, r, g)
        }
        fn actor(&self) -> &dyn Actor {
            self.ppo.actor()
        }
        fn snapshot(&self) -> Result<Box<dyn Actor>> {
            self.ppo.snapshot()
        }
        fn parameters(&self) -> Vec<(String, Tensor)> {
            self.ppo.parameters()
        }
        fn optimizer_state(&self) -> OptimizerState {
            self.ppo.optimizer_state()
        }
        fn load(
            &mut self,
            p: &HashMap<String, Tensor>,
            o: Option<&OptimizerState>,
        ) -> Fallible<()> {
            self.ppo.load(p, o)
        }
        fn hyper(&self) -> Vec<(&'static str, f64)> {
            self.ppo.hyper()
        }
        fn set_hyper(&mut self, n: &str, v: f64) -> Fallible<()> {
            self.ppo.set_hyper(n, v)
        }
        fn embed(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
            self.ppo.embed(obs, n)
        }
        fn divergence_hint(&self) -> &'static str {
            ""
        }
        fn save_experience(&self, prefix: &Path) -> Fallible<Vec<PathBuf>> {
            let p = prefix.with_extension("buf");
            crate::fsio::write_atomic(&p, &self.buffer).map_err(|e| e.to_string())?;
            Ok(vec![p])
        }
        fn load_experience(&mut self, prefix: &Path) -> Fallible<()> {
            let p = prefix.with_extension("buf");
            self.buffer = std::fs::read(&p).map_err(|e| format!("{}: {e}", p.display()))?;
            Ok(())
        }
    }

    fn agent_dims() -> Dims {
        Dims {
            obs: 2,
            feats: 0,
            bds: 1,
            space: ActSpace::Discrete(2),
        }
    }

    fn agent(byte: u8) -> Box<dyn Backbone> {
        let yaml = "env: { id: testbed/tunnel }\nbd: x.bd\ndiversity: { measure: mean_pairwise }\ntotal_steps: 100\n";
        let cfg = crate::train::config::parse(yaml, "c.yaml", ".".into())
            .unwrap()
            .config;
        let ppo = Ppo::new(&cfg, agent_dims(), 1, &mut rng_for(1, &[])).unwrap();
        Box::new(Buffered {
            ppo,
            buffer: vec![byte; 3],
        })
    }

    fn state(iteration: u64, agents: &[Box<dyn Backbone>]) -> State {
        State {
            iteration,
            steps: iteration * 10,
            next_archive: 0,
            tensors: String::new(),
            agents: agents
                .iter()
                .map(|a| AgentState::of(a.as_ref(), VecDeque::new()))
                .collect(),
            experience: vec![],
            method: Default::default(),
            legacy_next_exploit: None,
            eval_steps: 0,
        }
    }

    /// The backbone's counters go through the resume state by name and
    /// exactly (f64 tensors, not JSON text): a TD3 agent's fractional count
    /// of owed updates comes back bit for bit.
    #[test]
    fn counters_come_back_exactly_from_the_resume_state() {
        let yaml = "env: { id: testbed/torque }\nbd: x.bd\ndiversity: { measure: mean_pairwise }\n\
                    total_steps: 1000\nbackbone: td3\ntd3: { hidden: [4], learning_starts: 10 }\n";
        let cfg = crate::train::config::parse(yaml, "c.yaml", ".".into())
            .unwrap()
            .config;
        let dims = Dims {
            space: ActSpace::Continuous {
                low: vec![-1.0],
                high: vec![1.0],
            },
            ..agent_dims()
        };
        let td3 = |seed| {
            crate::train::backbone::build(
                &cfg,
                dims.clone(),
                1,
                Default::default(),
                &mut rng_for(seed, &[]),
            )
            .unwrap()
        };
        let mut a = td3(1);
        let params: HashMap<String, Tensor> = a
            .parameters()
            .into_iter()
            .map(|(n, t)| (n, t.copy().unwrap()))
            .collect();
        let mut opt = a.optimizer_state();
        let owed = 0.1 + 0.2;
        opt.counters.insert("owed_updates".into(), owed);
        opt.counters.insert("env_steps".into(), 12345.0);
        a.load(&params, Some(&opt)).unwrap();
        let d = tempfile::tempdir().unwrap();
        let agents = vec![a];
        save_state(d.path(), &agents, state(1, &agents)).unwrap();
        let mut fresh = vec![td3(2)];
        load_state(d.path(), &mut fresh).unwrap();
        let back = fresh[0].optimizer_state().counters;
        assert_eq!(back["owed_updates"].to_bits(), owed.to_bits());
        assert_eq!(back["env_steps"], 12345.0);
        // A resume state without them (an earlier qsd's) is refused with the reason.
        let sdir = d.path().join("state");
        let tensors = sdir.join("state-1.safetensors");
        let mut map = crate::train::nn::load_tensors(&tensors).unwrap();
        map.retain(|k, _| !k.starts_with("a0.counter."));
        let kept: Vec<(String, Tensor)> = map.into_iter().collect();
        save_tensors(&tensors, &kept).unwrap();
        let e = load_state(d.path(), &mut fresh).unwrap_err();
        assert!(
            e.contains("counter `env_steps`") && e.contains("earlier qsd"),
            "{e}"
        );
    }

    /// The experience files are listed in state.json, the previous resume
    /// point's are removed once the new one is written, a resume reads them
    /// back, and a missing one is an error that names it.
    #[test]
    fn experience_is_saved_listed_replaced_and_restored() {
        let d = tempfile::tempdir().unwrap();
        let agents = vec![agent(1), agent(2)];
        save_state(d.path(), &agents, state(1, &agents)).unwrap();
        let agents = vec![agent(3), agent(4)];
        save_state(d.path(), &agents, state(2, &agents)).unwrap();
        let mut names: Vec<String> = std::fs::read_dir(d.path().join("state"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names,
            [
                "exp-2-a0.buf",
                "exp-2-a1.buf",
                "state-2.safetensors",
                "state.json"
            ]
        );
        let mut fresh = vec![agent(0), agent(0)];
        let s = load_state(d.path(), &mut fresh).unwrap();
        assert_eq!(s.experience, ["exp-2-a0.buf", "exp-2-a1.buf"]);
        let bytes = |a: &dyn Backbone| {
            let p = d.path().join("probe");
            a.save_experience(&p).unwrap();
            std::fs::read(p.with_extension("buf")).unwrap()
        };
        assert_eq!(bytes(fresh[0].as_ref()), [3, 3, 3]);
        assert_eq!(bytes(fresh[1].as_ref()), [4, 4, 4]);
        std::fs::remove_file(d.path().join("state/exp-2-a1.buf")).unwrap();
        let e = load_state(d.path(), &mut fresh).err().unwrap();
        assert!(e.contains("exp-2-a1.buf"), "{e}");
    }
}
