//! The population across processes (`crate::comm`; `mpirun -n K qsd train`,
//! docs/scale.md): which agents this rank plays, and the exchanges that cross
//! agents. Each population-level signal is one collective whose rows are in
//! agent order, so every rank holds the same monitor, computes the same Div,
//! ∂f/∂B̂ and λ_j, draws the same PBT pairs, and the run directory that rank 0
//! writes does not depend on K. On one process every exchange is the identity.

mod steps;

use super::methods::tensors_under;
use super::{Evaluation, TrainError};
use crate::comm::{tensors, Comm, CommError, Split};
use crate::train::backbone::{loss_name, Actor, Backbone, Losses, OptimizerState};
use crate::train::experience::{Episode, Step, Timing};
use crate::train::rundir::{self, experience, AgentState, State};
use candle_core::Tensor;
use std::cell::Cell;
use std::collections::{BTreeMap, HashMap};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// This rank's place in the population.
pub struct Ranks<'c> {
    pub comm: &'c Comm,
    pub split: Split,
    /// The agents this rank steps and updates.
    pub mine: Range<usize>,
    /// A spare backbone that holds another rank's best agent for guidance.
    shell: std::cell::RefCell<Option<Box<dyn Backbone>>>,
    /// (bytes, seconds) in exchanges at the last metrics line.
    reported: Cell<(u64, f64)>,
}

/// Errors every rank sees alike (K > N, different inputs) are `Ranks`;
/// a failed exchange is internal.
fn comm_error(e: CommError) -> TrainError {
    match e {
        CommError::Mpi(m) => TrainError::Internal(format!("MPI: {m}")),
        e => TrainError::Ranks(e.to_string()),
    }
}

fn json_error(e: serde_json::Error) -> TrainError {
    TrainError::Internal(format!("a message between ranks: {e}"))
}

/// Every agent's archive evaluation (quality, BD), in agent order.
pub type Evals = Vec<(f64, Vec<f64>)>;

/// What one agent's round gave, as the other ranks need it.
pub struct RoundRow {
    pub episodes: Vec<Episode>,
    pub timing: Timing,
    /// DvD's picks for the next probe batch (observations, f64 exact for
    /// f32): they ride on this all-gather rather than one of their own.
    /// Empty for the other methods.
    pub probes: Vec<f64>,
}

impl<'c> Ranks<'c> {
    /// `n` agents over `comm`'s ranks; K > N is an error before training.
    pub fn new(comm: &'c Comm, n: usize) -> Result<Ranks<'c>, TrainError> {
        let split = Split::new(n, comm.size()).map_err(comm_error)?;
        let mine = split.agents(comm.rank());
        Ok(Ranks {
            comm,
            split,
            mine,
            shell: Default::default(),
            reported: Cell::new((0, 0.0)),
        })
    }

    /// Rank 0's run directory (and whether it resumes) on every rank; also
    /// the point where the others wait until rank 0 has opened it.
    pub fn share_run_dir(&self, dir: Option<(&Path, bool)>) -> Result<(PathBuf, bool), TrainError> {
        let msg = dir.map_or(
            serde_json::Value::Null,
            |(p, r)| serde_json::json!({"path": p.to_string_lossy(), "resumed": r}),
        );
        let got = self
            .comm
            .broadcast_bytes(0, msg.to_string().into_bytes())
            .map_err(comm_error)?;
        let v: serde_json::Value = serde_json::from_slice(&got).map_err(json_error)?;
        match (v["path"].as_str(), v["resumed"].as_bool()) {
            (Some(p), Some(r)) => Ok((PathBuf::from(p), r)),
            _ => Err(TrainError::Internal("rank 0 sent no run directory".into())),
        }
    }

    /// The resume point, read by rank 0 and broadcast; each rank restores its
    /// own agents (`local`) from it.
    /// Returns the state and its tensors (population-level ones, such as
    /// DvD's probes, are read from them by name).
    pub fn resume(
        &self,
        dir: &Path,
        local: &mut [Box<dyn Backbone>],
    ) -> Result<(State, HashMap<String, Tensor>), TrainError> {
        let (json, bytes) = match self.is_root() {
            true => {
                let (state, bytes) = rundir::read_state(dir).map_err(TrainError::Io)?;
                (serde_json::to_vec(&state).map_err(json_error)?, bytes)
            }
            false => (Vec::new(), Vec::new()),
        };
        let json = self.comm.broadcast_bytes(0, json).map_err(comm_error)?;
        let bytes = self.comm.broadcast_bytes(0, bytes).map_err(comm_error)?;
        let mut state: State = serde_json::from_slice(&json).map_err(json_error)?;
        let file = dir.join("state").join(&state.tensors);
        let at = |e: String| TrainError::Io(format!("{}: {e}", file.display()));
        if state.agents.len() != self.n() {
            return Err(at(format!(
                "{} agents, the config has {}",
                state.agents.len(),
                self.n()
            )));
        }
        let map = rundir::tensors_from_bytes(&bytes).map_err(at)?;
        rundir::exact::apply(&map, &mut state.agents).map_err(at)?;
        let received = self.send_experience(dir, &state)?;
        let from = received.as_ref().map_or(dir, |t| t.path());
        rundir::restore(from, &state, &map, local, self.mine.start).map_err(at)?;
        Ok((state, map))
    }

    /// (bytes, seconds) this rank spent in exchanges since the last call.
    pub fn exchanged_since_last(&self) -> (u64, f64) {
        let now = (
            self.comm.bytes_exchanged(),
            self.comm.time_in_exchanges().as_secs_f64(),
        );
        let before = self.reported.replace(now);
        (now.0 - before.0, now.1 - before.1)
    }

    /// Guidance's frozen copy of the best agent `b`, on the ranks that guide
    /// an agent with it (`coefs[j] > 0`, j ≠ b): a snapshot on `b`'s rank, a
    /// broadcast of its parameters into a spare backbone (`shell` builds
    /// one, once) elsewhere — only when some other rank needs it.
    pub fn guide(
        &self,
        b: usize,
        coefs: &[f64],
        local: &[Box<dyn Backbone>],
        shell: impl FnOnce() -> crate::train::nn::Result<Box<dyn Backbone>>,
    ) -> Result<Option<Box<dyn Actor>>, TrainError> {
        let err = |e: String| TrainError::Internal(format!("guidance: {e}"));
        let owner = self.split.owner(b);
        let wants = |r: usize| self.split.agents(r).any(|j| j != b && coefs[j] > 0.0);
        let here = wants(self.comm.rank());
        let elsewhere = (0..self.split.ranks()).any(|r| r != owner && wants(r));
        let mine = self.owns(b);
        let snapshot = match mine && here {
            true => Some(
                local[b - self.mine.start]
                    .snapshot()
                    .map_err(|e| err(e.to_string()))?,
            ),
            false => None,
        };
        if !elsewhere {
            return Ok(snapshot);
        }
        let bytes = match mine {
            true => tensors::to_bytes(&local[b - self.mine.start].parameters(), "").map_err(err)?,
            false => Vec::new(),
        };
        let got = self
            .comm
            .broadcast_bytes(owner, bytes)
            .map_err(comm_error)?;
        if mine || !here {
            return Ok(snapshot);
        }
        let (params, _) = tensors::from_bytes(&got).map_err(err)?;
        let mut slot = self.shell.borrow_mut();
        if slot.is_none() {
            *slot = Some(shell().map_err(|e| err(e.to_string()))?);
        }
        let spare = slot
            .as_mut()
            .ok_or_else(|| err("no spare backbone".into()))?;
        spare.load(&params, None).map_err(err)?;
        Ok(Some(spare.snapshot().map_err(|e| err(e.to_string()))?))
    }

    pub fn is_root(&self) -> bool {
        self.comm.is_root()
    }

    pub fn n(&self) -> usize {
        self.split.n()
    }

    /// Whether agent `j` is stepped here.
    pub fn owns(&self, j: usize) -> bool {
        self.mine.contains(&j)
    }

    /// The start-up check: every rank read the same config and spec.
    pub fn check_inputs(&self, config: &[u8], spec: &[u8]) -> Result<(), TrainError> {
        self.comm.check_same("config", config).map_err(comm_error)?;
        self.comm.check_same("BD spec", spec).map_err(comm_error)
    }

    /// Every agent's episodes and time split on every rank, in agent order
    /// (one all-gather): row = [env, inference, encoder, learn, episodes,
    /// then per episode its return, its BD's length and its entries, then
    /// DvD's probe picks].
    pub fn all_gather_round(&self, local: &[RoundRow]) -> Result<Vec<RoundRow>, TrainError> {
        let rows: Vec<Vec<f64>> = local
            .iter()
            .map(|r| {
                let t = &r.timing;
                let mut row = vec![t.env, t.inference, t.encoder, t.learn];
                row.push(r.episodes.len() as f64);
                for e in &r.episodes {
                    row.push(e.ret);
                    row.push(e.bd.len() as f64);
                    row.extend(&e.bd);
                }
                row.extend(&r.probes);
                row
            })
            .collect();
        let all = self
            .comm
            .all_gather_rows(&self.split, &rows)
            .map_err(comm_error)?;
        all.into_iter()
            .map(|row| {
                let bad = || TrainError::Internal("a gathered round row is torn".into());
                let head = row.get(..5).ok_or_else(bad)?;
                let timing = Timing {
                    env: head[0],
                    inference: head[1],
                    encoder: head[2],
                    learn: head[3],
                };
                let count = head[4] as usize;
                let mut body = &row[5..];
                let mut episodes = Vec::with_capacity(count);
                for _ in 0..count {
                    let (&ret, rest) = body.split_first().ok_or_else(bad)?;
                    let (&len, rest) = rest.split_first().ok_or_else(bad)?;
                    let bd = rest.get(..len as usize).ok_or_else(bad)?;
                    episodes.push(Episode {
                        ret,
                        bd: bd.to_vec(),
                    });
                    body = &rest[len as usize..];
                }
                Ok(RoundRow {
                    episodes,
                    timing,
                    probes: body.to_vec(),
                })
            })
            .collect()
    }

    /// Every agent's row of numbers on every rank, in agent order (one
    /// all-gather; `local` are this rank's agents'): DvD's probe states and
    /// embeddings.
    pub fn all_gather(&self, local: &[Vec<f64>]) -> Result<Vec<Vec<f64>>, TrainError> {
        self.comm
            .all_gather_rows(&self.split, local)
            .map_err(comm_error)
    }

    /// Every agent's vector steps of the round on every rank, in agent
    /// order (one all-gather; `local` are this rank's agents'): QD-PG's
    /// shared learner learns from every offspring's play. On one process,
    /// `local` as it is.
    pub fn all_gather_steps(&self, local: Vec<Vec<Step>>) -> Result<Vec<Vec<Step>>, TrainError> {
        if self.split.ranks() == 1 {
            return Ok(local);
        }
        let rows: Vec<Vec<f64>> = local.iter().map(|s| steps::encode(s)).collect();
        let all = self
            .comm
            .all_gather_rows(&self.split, &rows)
            .map_err(comm_error)?;
        all.iter()
            .map(|r| steps::decode(r).map_err(TrainError::Internal))
            .collect()
    }

    /// Every agent's losses on rank 0 (`metrics.jsonl`), in agent order;
    /// `None` on the other ranks.
    pub fn gather_losses(&self, local: &[Losses]) -> Result<Option<Vec<Losses>>, TrainError> {
        let pairs: Vec<Vec<(&str, f64)>> = local.iter().map(|l| l.0.clone()).collect();
        let bytes = serde_json::to_vec(&pairs).map_err(json_error)?;
        let Some(parts) = self.comm.gather_bytes(bytes).map_err(comm_error)? else {
            return Ok(None);
        };
        let mut all = Vec::with_capacity(self.n());
        for p in parts {
            let rows: Vec<Vec<(String, f64)>> = serde_json::from_slice(&p).map_err(json_error)?;
            all.extend(
                rows.into_iter()
                    .map(|r| Losses(r.into_iter().map(|(k, v)| (loss_name(&k), v)).collect())),
            );
        }
        Ok(Some(all))
    }

    /// Every agent's archive evaluation (quality, BD) on every rank, and the
    /// env steps all of them played (an archive method's `eval_env_steps`
    /// count every agent's, whichever rank played it). Row = [steps,
    /// quality, BD…]; the steps are exact as f64 below 2⁵³.
    pub fn all_gather_evals(&self, local: &[Evaluation]) -> Result<(Evals, u64), TrainError> {
        let rows: Vec<Vec<f64>> = local
            .iter()
            .map(|(q, bd, steps)| {
                [*steps as f64, *q]
                    .into_iter()
                    .chain(bd.iter().copied())
                    .collect()
            })
            .collect();
        let all = self
            .comm
            .all_gather_rows(&self.split, &rows)
            .map_err(comm_error)?;
        if all.iter().any(|r| r.len() < 2) {
            return Err(TrainError::Internal(
                "a gathered evaluation row is torn".into(),
            ));
        }
        let played = all.iter().map(|r| r[0] as u64).sum();
        Ok((
            all.into_iter().map(|r| (r[1], r[2..].to_vec())).collect(),
            played,
        ))
    }

    /// Per agent of `js`, in `js` order, named tensors that the agent's
    /// own rank makes (`mine(j)`, called for this rank's agents only), on
    /// every rank: EDO-CS's group parents, from which every rank derives
    /// every worker; QD-PG's offspring actors, which every rank's archive
    /// keeps. With several ranks, each rank that owns some of `js`
    /// broadcasts theirs in one message; each list comes back sorted by
    /// name.
    pub fn share_tensors(
        &self,
        js: &[usize],
        mine: impl Fn(usize) -> Result<Vec<(String, Tensor)>, TrainError>,
    ) -> Result<Vec<Vec<(String, Tensor)>>, TrainError> {
        let err = |e: String| TrainError::Internal(format!("sharing tensors: {e}"));
        let mut got: HashMap<usize, Vec<(String, Tensor)>> = HashMap::new();
        for &j in js.iter().filter(|&&j| self.owns(j)) {
            let mut named = mine(j)?;
            named.sort_by(|a, b| a.0.cmp(&b.0));
            got.insert(j, named);
        }
        // On one process every agent is here.
        let senders = match self.split.ranks() {
            1 => 0..0,
            k => 0..k,
        };
        for r in senders {
            let theirs: Vec<usize> = js
                .iter()
                .copied()
                .filter(|&j| self.split.owner(j) == r)
                .collect();
            if theirs.is_empty() {
                continue;
            }
            let bytes = match r == self.comm.rank() {
                true => {
                    let named: Vec<(String, Tensor)> = theirs
                        .iter()
                        .flat_map(|j| {
                            got[j]
                                .iter()
                                .map(move |(k, t)| (format!("a{j}.{k}"), t.clone()))
                        })
                        .collect();
                    tensors::to_bytes(&named, "").map_err(err)?
                }
                false => Vec::new(),
            };
            let bytes = self.comm.broadcast_bytes(r, bytes).map_err(comm_error)?;
            if r != self.comm.rank() {
                let (map, _) = tensors::from_bytes(&bytes).map_err(err)?;
                for j in theirs {
                    got.insert(j, tensors_under(&map, &format!("a{j}.")));
                }
            }
        }
        js.iter()
            .map(|j| {
                got.get(j)
                    .cloned()
                    .ok_or_else(|| err(format!("agent {j}'s were not sent")))
            })
            .collect()
    }

    /// Every agent's tensors and scalars on rank 0 (checkpoints and the
    /// resume state), named as in the resume state (`aJ.NAME`, `aJ.opt.NAME`),
    /// with the experience files (TD3's replay buffers) of the agents on the
    /// other ranks, in the same message; `None` on the other ranks. `local`
    /// are this rank's agents; rank 0 writes its own agents' experience
    /// itself. `carried`: this rank's other resume tensors (its agents'
    /// envs mid-episode), gathered with them.
    pub fn gather_agents(
        &self,
        local: &[Box<dyn Backbone>],
        iteration: u64,
        carried: Vec<(String, Tensor)>,
    ) -> Result<Option<Gathered>, TrainError> {
        let mut named = carried;
        let mut scalars = Vec::new();
        for (a, j) in local.iter().zip(self.mine.clone()) {
            named.extend(rundir::state_tensors(j, a.as_ref()).map_err(TrainError::Internal)?);
            scalars.push(AgentState::of(a.as_ref(), Default::default()));
        }
        let mut files = Vec::new();
        if !self.is_root() {
            let (packed, names) = experience::pack_agents(local, self.mine.start, iteration)
                .map_err(TrainError::Io)?;
            named.extend(packed);
            files = names;
        }
        let note = serde_json::json!({"agents": scalars, "experience": files});
        let bytes = tensors::to_bytes(&named, &note.to_string()).map_err(TrainError::Internal)?;
        let Some(parts) = self.comm.gather_bytes(bytes).map_err(comm_error)? else {
            return Ok(None);
        };
        let mut out = Gathered::default();
        for p in parts {
            let (mut map, note) = tensors::from_bytes(&p).map_err(TrainError::Internal)?;
            #[derive(serde::Deserialize)]
            struct Note {
                agents: Vec<AgentState>,
                experience: Vec<String>,
            }
            let note: Note = serde_json::from_str(&note).map_err(json_error)?;
            let mut got: HashMap<String, Vec<u8>> = experience::take_files(&mut map)
                .map_err(TrainError::Internal)?
                .into_iter()
                .collect();
            for name in note.experience {
                let bytes = got.remove(&name).ok_or_else(|| {
                    TrainError::Internal(format!("the experience file {name} was not sent"))
                })?;
                out.experience.push((name, bytes));
            }
            out.tensors.extend(map);
            out.agents.extend(note.agents);
        }
        Ok(Some(out))
    }

    /// On `--resume` with several ranks: rank 0 reads the experience files
    /// of each other rank's agents and sends them to it (one message per
    /// rank), which puts them in a temporary directory's `state/`. Returns
    /// that directory on the ranks that got files; `None` on rank 0, on one
    /// process and when the state lists no files (PPO).
    fn send_experience(
        &self,
        dir: &Path,
        state: &State,
    ) -> Result<Option<tempfile::TempDir>, TrainError> {
        if state.experience.is_empty() || self.split.ranks() == 1 {
            return Ok(None);
        }
        let mut mine = None;
        for r in 1..self.split.ranks() {
            let payload = match self.is_root() {
                true => {
                    let names: Vec<String> = state
                        .experience
                        .iter()
                        .filter(|f| {
                            self.split
                                .agents(r)
                                .any(|j| experience::belongs_to(f, state.iteration, j))
                        })
                        .cloned()
                        .collect();
                    let files = experience::pack_files(&dir.join("state"), &names)
                        .map_err(TrainError::Io)?;
                    Some(tensors::to_bytes(&files, "").map_err(TrainError::Internal)?)
                }
                false => None,
            };
            let got = self
                .comm
                .transfer_bytes(0, r, payload)
                .map_err(comm_error)?;
            if let Some(bytes) = got.filter(|_| self.comm.rank() == r) {
                let (mut map, _) = tensors::from_bytes(&bytes).map_err(TrainError::Internal)?;
                let files = experience::take_files(&mut map).map_err(TrainError::Internal)?;
                let tmp = tempfile::tempdir()
                    .map_err(|e| TrainError::Io(format!("a temporary directory: {e}")))?;
                experience::write_files(tmp.path(), &files).map_err(TrainError::Io)?;
                mine = Some(tmp);
            }
        }
        Ok(mine)
    }

    /// PBT's copy of agent `top` into agent `bottom` (parameters, optimizer
    /// state, hyperparameters times `factors`, in `names` order): in place when
    /// one rank owns both, else one message from `top`'s rank to `bottom`'s.
    pub fn copy_agent(
        &self,
        local: &mut [Box<dyn Backbone>],
        top: usize,
        bottom: usize,
        factors: &[(&'static str, f64)],
    ) -> Result<(), String> {
        let (from, to) = (self.split.owner(top), self.split.owner(bottom));
        let me = self.comm.rank();
        if me != from && me != to {
            return Ok(());
        }
        let at = |j: usize| j - self.mine.start;
        let source = if me == from {
            let a = local[at(top)].as_ref();
            Some(Source::of(a))
        } else {
            None
        };
        let source = if from == to {
            source
        } else {
            let bytes = source.map(|s| s.to_bytes()).transpose()?;
            self.comm
                .transfer_bytes(from, to, bytes)
                .map_err(|e| e.to_string())?
                .map(|b| Source::from_bytes(&b))
                .transpose()?
        };
        let Some(src) = source.filter(|_| me == to) else {
            return Ok(());
        };
        let b = &mut local[at(bottom)];
        b.load(&src.params, Some(&src.opt))
            .map_err(|e| format!("PBT: agent {bottom} from agent {top}: {e}"))?;
        for (name, f) in factors {
            let v = src
                .hyper
                .get(*name)
                .ok_or_else(|| format!("PBT: agent {top} has no `{name}`"))?;
            b.set_hyper(name, v * f)?;
        }
        Ok(())
    }
}

/// Every agent's state gathered on rank 0.
#[derive(Default)]
pub struct Gathered {
    /// By resume-state name (`aJ.NAME`, `aJ.opt.NAME`).
    pub tensors: HashMap<String, Tensor>,
    /// In agent order (windows empty: the monitor has them).
    pub agents: Vec<AgentState>,
    /// The experience files of the agents on ranks other than 0 (name,
    /// bytes), in agent order.
    pub experience: Vec<(String, Vec<u8>)>,
}

impl Gathered {
    /// Agent `j`'s parameters, named as in its checkpoint.
    pub fn parameters(&self, j: usize) -> Vec<(String, Tensor)> {
        let prefix = format!("a{j}.");
        let mut out: Vec<(String, Tensor)> = self
            .tensors
            .iter()
            .filter_map(|(k, t)| {
                let name = k.strip_prefix(&prefix)?;
                (!name.starts_with("opt.")).then(|| (name.to_string(), t.clone()))
            })
            .collect();
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }
}

/// A copy of `agent`'s parameters, sorted by name: its own storage, so
/// loading the agent later does not change it (a parameter tensor shares
/// its variable's).
pub fn parameters_copy(agent: &dyn Backbone) -> Result<Vec<(String, Tensor)>, TrainError> {
    let mut p: Vec<(String, Tensor)> = agent
        .parameters()
        .into_iter()
        .map(|(k, t)| t.copy().map(|t| (k, t)))
        .collect::<Result<_, _>>()
        .map_err(|e| TrainError::Internal(format!("copying parameters: {e}")))?;
    p.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(p)
}

/// What PBT copies from a top agent.
struct Source {
    params: HashMap<String, Tensor>,
    opt: OptimizerState,
    hyper: BTreeMap<String, f64>,
}

impl Source {
    fn of(a: &dyn Backbone) -> Source {
        Source {
            params: a.parameters().into_iter().collect(),
            opt: a.optimizer_state(),
            hyper: a
                .hyper()
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
        }
    }

    /// Parameters as `p.NAME`, moments as `m.NAME`, counters as `c.NAME`;
    /// steps and hyperparameters in the note.
    fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let mut named: Vec<(String, Tensor)> = self
            .params
            .iter()
            .map(|(k, t)| (format!("p.{k}"), t.clone()))
            .collect();
        named.extend(
            self.opt
                .moments
                .iter()
                .map(|(k, t)| (format!("m.{k}"), t.clone())),
        );
        named.extend(self.opt.counter_tensors("c.").map_err(|e| e.to_string())?);
        let note = serde_json::json!({"steps": self.opt.steps, "hyper": self.hyper});
        tensors::to_bytes(&named, &note.to_string())
    }

    fn from_bytes(bytes: &[u8]) -> Result<Source, String> {
        let (map, note) = tensors::from_bytes(bytes)?;
        #[derive(serde::Deserialize)]
        struct Note {
            steps: Vec<(String, u64)>,
            hyper: BTreeMap<String, f64>,
        }
        let note: Note = serde_json::from_str(&note).map_err(|e| format!("PBT message: {e}"))?;
        let mut params = HashMap::new();
        let mut opt = OptimizerState {
            steps: note.steps,
            ..OptimizerState::default()
        };
        for (k, t) in map {
            if let Some(p) = k.strip_prefix("p.") {
                params.insert(p.to_string(), t);
            } else if let Some(m) = k.strip_prefix("m.") {
                opt.moments.push((m.to_string(), t));
            } else if let Some(c) = k.strip_prefix("c.") {
                opt.insert_counter(c, &t)?;
            }
        }
        opt.moments.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(Source {
            params,
            opt,
            hyper: note.hyper,
        })
    }
}
