//! `qsd cross-eval RUN --spec SPEC --out DIR`: the paper's cross-evaluation
//! (appendix B.2, "CE"). Every archived checkpoint of a run is played again,
//! exactly as `qsd rollout --policy CKPT --episodes K --seed S` plays it (the
//! same loop, `play`), and its episodes are evaluated under another spec by
//! the exact evaluator, as `qsd eval` does. The result is a run directory
//! `qsd score` reads: the new archive, the run's `config.yaml` and
//! `metrics.jsonl` (the training is the same, so "#step" is too), the new
//! spec as `spec.bd`, and a `cross-eval.json` marker, which labels the
//! method "METHOD CE" in the tables.

use super::play::{self, Fail, Source};
use crate::compile::{Batch, Evaluator};
use crate::env::{self, EnvOptions};
use crate::score::{self, ArchiveWriter, Record, CROSS_EVAL_MARKER};
use crate::train::nn::rng_for;
use crate::train::policy::{MakeEnv, Policy};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run directory whose archived checkpoints are re-evaluated.
    pub run: PathBuf,
    /// The spec to evaluate them under (e.g. bd_specs/random_actions.bd).
    #[arg(long)]
    pub spec: PathBuf,
    /// The new run directory (must not exist yet).
    #[arg(long)]
    pub out: PathBuf,
    /// Episodes per checkpoint [default: the run's `archive.eval_episodes`, else 4].
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Seed of each checkpoint's first reset and of its action sampling, as
    /// `qsd rollout --seed`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Play each policy's most likely action instead of sampling, as
    /// `qsd rollout --greedy`.
    #[arg(long)]
    pub greedy: bool,
    /// Envs from this source instead of the registry (`qsd.cross_eval(…,
    /// env_fn=…)` for a run of `qsd.train(env_fn=…)`), made for the new
    /// spec's schema.
    #[arg(skip)]
    pub envs: Option<env::CustomEnvs>,
}

pub fn run(args: Args) -> ExitCode {
    super::play::exit(cross_eval(&args))
}

/// The command's work: its summary line, or the failure (the Python
/// binding's `qsd.cross_eval` calls this).
pub(crate) fn cross_eval(args: &Args) -> Result<String, Fail> {
    let archive =
        score::read(&args.run.join("archive.jsonl")).map_err(|e| (e.exit_code(), e.to_string()))?;
    let config = args.run.join("config.yaml");
    let config_src =
        std::fs::read_to_string(&config).map_err(|e| (2, format!("{}: {e}", config.display())))?;
    let episodes = match args.episodes {
        Some(0) => return Err((2, "--episodes must be at least 1".into())),
        Some(k) => k,
        None => eval_episodes(&config_src).unwrap_or(4),
    };
    let spec_src = std::fs::read_to_string(&args.spec)
        .map_err(|e| (2, format!("cannot read `{}`: {e}", args.spec.display())))?;
    let checked = crate::lang::check_source(&spec_src);
    let failed = checked.has_errors();
    let program = match (checked.program, failed) {
        (Some(p), false) => p,
        _ => {
            let f = args.spec.display();
            return Err((
                1,
                format!("{f}: invalid spec; run `qsd check {f}` for details"),
            ));
        }
    };
    if args.out.exists() {
        return Err((
            2,
            format!(
                "{} exists; cross-evaluation writes a new run directory",
                args.out.display()
            ),
        ));
    }
    let evaluator = Evaluator::new(program);
    let bd_names = evaluator.program().entry_names();
    // Into a temporary sibling, renamed at the end: an interrupted run
    // leaves no half-written directory under the name `qsd score` reads.
    let parent = args
        .out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| (2, format!("{}: {e}", parent.display())))?;
    let tmp = tempfile::Builder::new()
        .prefix(crate::fsio::TMP_PREFIX)
        .tempdir_in(parent)
        .map_err(|e| (2, format!("{}: {e}", parent.display())))?;
    let mut writer = ArchiveWriter::open(&tmp.path().join("archive.jsonl"), &bd_names)
        .map_err(|e| (e.exit_code(), e.to_string()))?;
    for (k, r) in archive.records.iter().enumerate() {
        let Some(ck) = &r.checkpoint else {
            return Err((
                1,
                format!(
                    "{}: record {} has no checkpoint to play",
                    args.run.display(),
                    k + 1
                ),
            ));
        };
        // Absolute, so the new archive's references do not depend on where
        // it is read from (its run directory is not the checkpoints').
        let ck_path = std::fs::canonicalize(args.run.join(ck)).map_err(|e| {
            (
                2,
                format!(
                    "{}: {e} (record {} of its archive)",
                    args.run.join(ck).display(),
                    k + 1
                ),
            )
        })?;
        let (quality, bd) = evaluate_checkpoint(&ck_path, &evaluator, &spec_src, episodes, args)?;
        let record = Record {
            agent: r.agent,
            step: r.step,
            quality,
            bd,
            checkpoint: Some(ck_path.display().to_string()),
        };
        writer
            .append(&record)
            .map_err(|e| (1, format!("{}: {e}", ck_path.display())))?;
    }
    writer.sync().map_err(|e| (2, e.to_string()))?;
    finish_dir(tmp.path(), args, &config_src, &spec_src, episodes)?;
    let dir = tmp.keep();
    std::fs::rename(&dir, &args.out).map_err(|e| (2, format!("{}: {e}", args.out.display())))?;
    Ok(format!(
        "{} checkpoints of {} re-evaluated under {} ({episodes} episodes each) -> {}",
        archive.records.len(),
        args.run.display(),
        args.spec.display(),
        args.out.display()
    ))
}

/// Plays one checkpoint as `qsd rollout --policy` would and returns (mean
/// return, mean BD over its episodes) under the new spec.
fn evaluate_checkpoint(
    ck: &Path,
    evaluator: &Evaluator,
    spec_src: &str,
    episodes: usize,
    args: &Args,
) -> Result<(f64, Vec<f64>), Fail> {
    let schema = &evaluator.program().schema;
    let (policy, mut e) = match &args.envs {
        None => {
            let policy = Policy::load(ck).map_err(|m| (2, m))?;
            let opts = policy.env_options(&EnvOptions::default());
            let e = env::make(policy.env_id(), &opts).map_err(|x| (1, x.to_string()))?;
            (policy, e)
        }
        Some(source) => {
            let make: MakeEnv = &|_, _| source.0.make(schema).map_err(|x| x.to_string());
            Policy::load_with(ck, make).map_err(|m| (1, m))?
        }
    };
    let env_schema = e.schema();
    if schema.name != env_schema.name && schema.name != "<inline>" {
        return Err((
            1,
            format!(
                "{} is for env `{}`, the run trained on `{}`",
                args.spec.display(),
                schema.name,
                policy.env_id()
            ),
        ));
    }
    let mut source = Source::Policy(Box::new((
        policy,
        rng_for(args.seed, &[crate::seeded::stream::PLAY]),
    )));
    let played = play::play(
        e.as_mut(),
        &mut source,
        args.seed,
        usize::MAX,
        episodes,
        args.greedy,
    )?;
    let rows = evaluator
        .evaluate(&Batch::from_traj(&played.set, schema))
        .map_err(|x| {
            let style = crate::diag::Style {
                color: false,
                width: 100,
            };
            let report = x.render(&args.spec.display().to_string(), spec_src, style);
            (
                1,
                format!("{report}while evaluating the episodes of {}", ck.display()),
            )
        })?;
    let n = rows.len().max(1) as f64;
    let l = evaluator.program().entry_names().len();
    // As `qsd eval` computes its mean row.
    let bd = (0..l)
        .map(|j| rows.iter().map(|r| r[j]).sum::<f64>() / n)
        .collect();
    let quality = played.returns.iter().sum::<f64>() / played.returns.len() as f64;
    Ok((quality, bd))
}

/// `archive.eval_episodes` of a run's config, if it says.
fn eval_episodes(config_src: &str) -> Option<usize> {
    let v: serde_yaml::Value = serde_yaml::from_str(config_src).ok()?;
    v.get("archive")?
        .get("eval_episodes")?
        .as_u64()
        .map(|k| k as usize)
}

/// Everything but the archive: the config, the metrics, the spec, the marker.
fn finish_dir(
    dir: &Path,
    args: &Args,
    config_src: &str,
    spec_src: &str,
    episodes: usize,
) -> Result<(), Fail> {
    let io = |p: &Path, e: std::io::Error| (2u8, format!("{}: {e}", p.display()));
    let put = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        crate::fsio::write_atomic(&p, bytes).map_err(|e| io(&p, e))
    };
    put("config.yaml", config_src.as_bytes())?;
    put("spec.bd", spec_src.as_bytes())?;
    let metrics = args.run.join("metrics.jsonl");
    if let Ok(m) = std::fs::read(&metrics) {
        put("metrics.jsonl", &m)?;
    }
    let marker = serde_json::json!({
        "source_run": args.run.display().to_string(),
        "spec": args.spec.display().to_string(),
        "episodes": episodes,
        "seed": args.seed,
        "greedy": args.greedy,
    });
    put(CROSS_EVAL_MARKER, format!("{marker:#}\n").as_bytes())
}
