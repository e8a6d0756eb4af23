//! Run setup shared by the trainer (`population`) and `policy`: the checked
//! spec, the env probe and its schema, the horizon, the encoder, the exact
//! evaluator, the step-row layout and the networks' shapes; and the run
//! directory (fresh or resumed, through `rundir::prepare_*`).

use super::backbone::Dims;
use super::config::Loaded;
use super::experience::ActorError;
use super::rows::RowLayout;
use super::rundir::{self, Prepared};
use super::TrainError;
use crate::compile::{Encoder, Evaluator};
use crate::diag::{self, Style};
use crate::env::{self, Env};
use crate::ir::Program;
use std::path::Path;

/// A `.bd` spec that checked without errors.
pub struct Spec {
    /// Its path as errors name it.
    pub file: String,
    pub bytes: Vec<u8>,
    /// The text the diagnostics point into.
    pub source: String,
    pub program: Program,
}

impl Spec {
    /// Checks `bytes`; errors come back rendered against `file`.
    pub fn check(file: &str, bytes: Vec<u8>) -> Result<Spec, TrainError> {
        let checked = crate::lang::check_bytes(&bytes);
        match (&checked.program, checked.has_errors()) {
            (Some(p), false) => Ok(Spec {
                file: file.to_string(),
                program: p.clone(),
                source: checked.source.clone(),
                bytes,
            }),
            _ => {
                let errors = checked.diagnostics.iter().filter(|d| d.is_error());
                Err(TrainError::Spec(diag::render_all(
                    errors,
                    file,
                    &checked.source,
                    Style::PLAIN,
                )))
            }
        }
    }

    /// The BD entries' names (L of them).
    pub fn bd_names(&self) -> Vec<String> {
        self.program.entry_names()
    }
}

/// The encoder and the networks' shapes for a run of `loaded` on the env
/// `probe`: what both training and an archived policy need.
pub fn shapes(loaded: &Loaded, program: &Program, probe: &dyn Env) -> (Encoder, Dims) {
    let cfg = &loaded.config;
    let horizon = cfg.env.max_episode_steps.map_or(1000, |c| c.0);
    let encoder = Encoder::new(program.clone(), horizon);
    let dims = Dims::for_run(probe, &encoder, program.entry_names().len());
    (encoder, dims)
}

/// What a training run needs before its first step.
pub struct Setup<'a> {
    pub loaded: &'a Loaded,
    pub spec: Spec,
    pub bd_names: Vec<String>,
    pub measure: crate::diversity::Measure,
    pub encoder: Encoder,
    pub evaluator: Evaluator,
    pub layout: RowLayout,
    pub dims: Dims,
    env_opts: env::EnvOptions,
    /// Where envs come from when not from the registry (`qsd.train(env_fn=…)`).
    custom: Option<env::CustomEnvs>,
}

impl<'a> Setup<'a> {
    /// Reads and checks the spec, probes the env, checks that the two agree,
    /// and builds the measure, the encoder and the shapes.
    pub fn prepare(loaded: &'a Loaded) -> Result<Setup<'a>, TrainError> {
        Self::prepare_with(loaded, None)
    }

    /// [`Setup::prepare`] with envs from `custom` instead of the registry
    /// when given: then `env.id` is a label, and only the env option
    /// `max_episode_steps` applies (the source's envs honour it).
    pub fn prepare_with(
        loaded: &'a Loaded,
        custom: Option<env::CustomEnvs>,
    ) -> Result<Setup<'a>, TrainError> {
        let bd_path = loaded.bd_path();
        let bd_file = bd_path.display().to_string();
        let bytes = crate::lang::read_spec(&bd_path).map_err(|e| {
            let at = loaded.place(&["bd"]);
            TrainError::Io(format!("{at}: cannot read the BD spec `{bd_file}`: {e}"))
        })?;
        let spec = Spec::check(&bd_file, bytes)?;
        let env_opts = loaded.config.env.options();
        if let Some(c) = &custom {
            env_opts
                .only(&c.0.label(), &["max_episode_steps"])
                .map_err(|e| TrainError::Config(loaded.error_at(&["env"], e.to_string())))?;
        }
        let probe = make_env(loaded, &env_opts, custom.as_ref(), &spec)?;
        check_schema(loaded, &spec, probe.as_ref())?;
        let bd_names = spec.bd_names();
        let measure = loaded.measure(&bd_names).map_err(TrainError::Config)?;
        loaded
            .check_obs_width(probe.observation_space().size())
            .map_err(TrainError::Config)?;
        if loaded.config.backbone == super::config::Backbone::Td3 {
            let id = &loaded.config.env.id;
            super::backbone::td3::config::check_action_space(&probe.action_space(), id)
                .map_err(|m| TrainError::Config(loaded.error_at(&["backbone"], m)))?;
        }
        let (encoder, dims) = shapes(loaded, &spec.program, probe.as_ref());
        let layout = RowLayout::new(&probe.schema());
        if layout.width != encoder.row_width() {
            return Err(TrainError::Internal(
                "the encoder's step row does not match the schema".into(),
            ));
        }
        Ok(Setup {
            loaded,
            evaluator: Evaluator::new(spec.program.clone()),
            spec,
            bd_names,
            measure,
            encoder,
            layout,
            dims,
            env_opts,
            custom,
        })
    }

    /// A new env of the config's id and options (or of the custom source);
    /// with [`Setup::make_batch`] the one place training creates envs.
    pub fn make_env(&self) -> Result<Box<dyn Env>, TrainError> {
        make_env(
            self.loaded,
            &self.env_opts,
            self.custom.as_ref(),
            &self.spec,
        )
    }

    /// An agent's `n` training envs, stepped together.
    pub fn make_batch(&self, n: usize) -> Result<Box<dyn env::EnvBatch>, TrainError> {
        match &self.custom {
            Some(c) => {
                c.0.make_batch(n, &self.spec.program.schema)
                    .map_err(|e| TrainError::Env(e.to_string()))
            }
            None => {
                let envs = (0..n)
                    .map(|_| self.make_env())
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(Box::new(env::Each(envs)))
            }
        }
    }

    /// A stepping error as the run reports it (BD errors rendered against the spec).
    pub fn actor_error(&self, e: ActorError) -> TrainError {
        match e {
            ActorError::Env(m) => TrainError::Env(m),
            ActorError::Bd(err) => TrainError::Bd(format!(
                "a training episode's BD could not be computed; training stops (fix the spec or guard the expression)\n{}",
                err.render(&self.spec.file, &self.spec.source, Style::PLAIN)
            )),
        }
    }
}

fn make_env(
    loaded: &Loaded,
    opts: &env::EnvOptions,
    custom: Option<&env::CustomEnvs>,
    spec: &Spec,
) -> Result<Box<dyn Env>, TrainError> {
    match custom {
        Some(c) => {
            c.0.make(&spec.program.schema)
                .map_err(|e| TrainError::Env(e.to_string()))
        }
        None => env::make(&loaded.config.env.id, opts)
            .map_err(|e| TrainError::Config(loaded.error_at(&["env", "id"], e.to_string()))),
    }
}

/// The spec must be for the env the config trains on.
fn check_schema(loaded: &Loaded, spec: &Spec, probe: &dyn Env) -> Result<(), TrainError> {
    let (program, file) = (&spec.program, &spec.file);
    let schema = probe.schema();
    let cfg = &loaded.config;
    if program.schema.name != schema.name && program.schema.name != "<inline>" {
        return Err(TrainError::Config(loaded.error_at(
            &["bd"],
            format!(
                "the spec {file} is for env `{}`, the config trains on `{}` (schema `{}`)",
                program.schema.name, cfg.env.id, schema.name
            ),
        )));
    }
    if program.schema != schema && program.schema.name != "<inline>" {
        return Err(TrainError::Spec(format!(
            "{file}: its `{}` schema differs from the env's",
            schema.name
        )));
    }
    Ok(())
}

/// The run directory, locked for the life of the run: `resume`'s (the same
/// config and canonical spec), or `out_dir/name` for a fresh run (refused
/// when it holds a run, unless `overwrite` moves that run aside).
pub fn open_run_dir(
    loaded: &Loaded,
    spec: &Spec,
    resume: Option<&Path>,
    overwrite: bool,
) -> Result<Prepared, TrainError> {
    match resume {
        Some(d) => rundir::prepare_resume(d, loaded, &spec.bytes, &spec.program),
        None => {
            let dir = rundir::fresh_path(loaded)?;
            rundir::prepare_fresh(&dir, overwrite, loaded, &spec.bytes, &spec.program)
        }
    }
}
