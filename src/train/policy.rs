//! A trained policy back from the archive: a checkpoint `RUN/ckpt/aJ_sSTEP.safetensors`
//! with its run directory's `config.yaml` and `spec.bd` (which fix the
//! networks' shapes), ready to act — for `qsd rollout --policy`.

use super::backbone::{self, Backbone};
use super::config::{self, Loaded};
use super::nn::{load_tensors, rng_for};
use super::setup::{shapes, Spec};
use crate::env::{self, Action, Env, EnvOptions};
use crate::ir::Program;
use rand::rngs::ChaCha8Rng;
use std::path::{Path, PathBuf};

/// An archived agent and the run it comes from.
pub struct Policy {
    pub agent: Box<dyn Backbone>,
    /// The run's config (its `env` says what the policy was trained on).
    pub run: Loaded,
    pub run_dir: PathBuf,
    /// The run's checked spec.
    pub program: Program,
}

/// Makes the env a policy's shapes are read from, given the run's config
/// and checked spec.
pub type MakeEnv<'a> = &'a dyn Fn(&Loaded, &Program) -> Result<Box<dyn Env>, String>;

impl Policy {
    /// Loads `checkpoint`; the run directory is the folder above its `ckpt/`.
    pub fn load(checkpoint: &Path) -> Result<Policy, String> {
        let registry: MakeEnv = &|run, _| {
            let cfg = &run.config;
            env::make(&cfg.env.id, &cfg.env.options()).map_err(|e| e.to_string())
        };
        Ok(Policy::load_with(checkpoint, registry)?.0)
    }

    /// [`Policy::load`] on an env `make` gives (a Python env for a run of
    /// `qsd.train(env_fn=…)`): the policy and that env, to play.
    pub fn load_with(
        checkpoint: &Path,
        make: MakeEnv<'_>,
    ) -> Result<(Policy, Box<dyn Env>), String> {
        let ck = checkpoint.display();
        let run_dir = checkpoint
            .parent()
            .filter(|d| d.file_name().is_some_and(|n| n == "ckpt"))
            .and_then(Path::parent)
            .ok_or_else(|| {
                format!("{ck}: not a checkpoint of a run directory (expected RUN/ckpt/aJ_sSTEP.safetensors)")
            })?
            .to_path_buf();
        let read = |name: &str| {
            let p = run_dir.join(name);
            std::fs::read_to_string(&p).map_err(|e| {
                format!(
                    "{}: {e} (the checkpoint's run directory needs it)",
                    p.display()
                )
            })
        };
        let cfg_path = run_dir.join("config.yaml");
        let run = config::parse(
            &read("config.yaml")?,
            &cfg_path.display().to_string(),
            run_dir.clone(),
        )
        .map_err(|e| e.to_string())?;
        let spec_path = run_dir.join("spec.bd");
        let spec = Spec::check(
            &spec_path.display().to_string(),
            read("spec.bd")?.into_bytes(),
        )
        .map_err(|_| format!("{}: the run's spec has errors", spec_path.display()))?;
        let cfg = &run.config;
        let probe = make(&run, &spec.program)?;
        let (_, dims) = shapes(&run, &spec.program, probe.as_ref());
        let mut agent = backbone::build(
            cfg,
            dims,
            1,
            backbone::Needs::default(),
            &mut rng_for(0, &[]),
        )
        .map_err(|e| e.to_string())?;
        let tensors = load_tensors(checkpoint).map_err(|e| format!("{ck}: {e}"))?;
        agent
            .load(&tensors, None)
            .map_err(|e| format!("{ck}: {e} (a checkpoint of another run?)"))?;
        let policy = Policy {
            agent,
            run,
            run_dir,
            program: spec.program,
        };
        Ok((policy, probe))
    }

    /// The env id the policy was trained on.
    pub fn env_id(&self) -> &str {
        &self.run.config.env.id
    }

    /// The run's env options, with any option `over` sets taking its place.
    pub fn env_options(&self, over: &EnvOptions) -> EnvOptions {
        over.or(&self.run.config.env.options())
    }

    /// The action in `obs`: sampled from the policy, or its mode (`greedy`).
    pub fn act(&self, obs: &[f64], rng: &mut ChaCha8Rng, greedy: bool) -> Result<Action, String> {
        let o: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
        let mut actions = self
            .agent
            .actor()
            .act(&o, 1, rng, greedy)
            .map_err(|e| format!("policy: {e}"))?;
        actions.pop().ok_or_else(|| "policy: no action".to_string())
    }
}
