//! `qsd render RUN --agent J --step S --out EP.gif` (or `--checkpoint
//! PATH`): play one archived checkpoint as `qsd rollout --policy` does and
//! write the episode as an animated GIF, printing its BDs as the run's
//! evaluator computes them (docs/render.md).

use super::play::Fail;
use crate::env::{self, EnvOptions};
use crate::render::{self, Play, Rendered};
use crate::train::policy::Policy;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run directory whose archive names the checkpoint (with --agent and --step).
    pub run: Option<PathBuf>,
    /// The agent (training index) of the archived checkpoint.
    #[arg(long, requires = "step")]
    pub agent: Option<u64>,
    /// The step of the archived checkpoint.
    #[arg(long, requires = "agent")]
    pub step: Option<u64>,
    /// A checkpoint file instead (`RUN/ckpt/aJ_sSTEP.safetensors`).
    #[arg(long, conflicts_with_all = ["agent", "step"])]
    pub checkpoint: Option<PathBuf>,
    /// Seed of the first reset and of the action sampling, as `qsd rollout --seed`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episodes to play, one after the other in the animation.
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Stop after this many steps in all (the last episode may be cut short).
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// Play the policy's most likely action instead of sampling.
    #[arg(long)]
    pub greedy: bool,
    /// Keep every N-th frame (a long episode in a smaller file).
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Hundredths of a second each frame shows.
    #[arg(long, default_value_t = 4)]
    pub delay: u16,
    /// The animation to write (.gif).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace --out if it exists.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: Args) -> ExitCode {
    super::play::exit(render_cmd(&args))
}

fn render_cmd(args: &Args) -> Result<String, Fail> {
    check_out(&args.out, "gif", args.force)?;
    if args.episodes == 0 || args.every == 0 || args.max_steps == Some(0) {
        return Err((
            2,
            "--episodes, --every and --max-steps must be at least 1".into(),
        ));
    }
    let ck = checkpoint(args)?;
    let policy = Policy::load(&ck).map_err(|m| (2, m))?;
    let opts = policy.env_options(&EnvOptions::default());
    let mut env = env::make(policy.env_id(), &opts).map_err(|e| (1, e.to_string()))?;
    let how = Play {
        seed: args.seed,
        episodes: args.episodes,
        max_steps: args.max_steps.unwrap_or(usize::MAX),
        greedy: args.greedy,
        every: args.every,
    };
    let started = std::time::Instant::now();
    let r = render::episode(policy, env.as_mut(), &how)?;
    let bytes = write_gif(&args.out, &r, args.delay)?;
    let per_frame = started.elapsed().as_secs_f64() * 1e3 / r.frames.len().max(1) as f64;
    Ok(summary(&ck, &r, &args.out, bytes, per_frame))
}

/// Refuses an output path that cannot be written as asked: the wrong
/// extension, a missing directory, or an existing file without `--force`.
pub(crate) fn check_out(out: &Path, ext: &str, force: bool) -> Result<(), Fail> {
    let o = out.display();
    if out.extension().and_then(|e| e.to_str()) != Some(ext) {
        return Err((2, format!("--out {o} must name a .{ext} file")));
    }
    let dir = out.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(d) = dir.filter(|d| !d.is_dir()) {
        return Err((
            2,
            format!("--out {o}: the directory {} does not exist", d.display()),
        ));
    }
    if out.exists() && !force {
        return Err((2, format!("--out {o} exists; give --force to replace it")));
    }
    Ok(())
}

/// The checkpoint to play: `--checkpoint`, or the archive record of
/// `--agent` at `--step` in RUN.
fn checkpoint(args: &Args) -> Result<PathBuf, Fail> {
    match (&args.checkpoint, &args.run, args.agent.zip(args.step)) {
        (Some(ck), run, _) => {
            if let Some(run) = run {
                let owner = ck.parent().and_then(Path::parent);
                let same = owner.and_then(|o| o.canonicalize().ok()) == run.canonicalize().ok();
                if !same {
                    return Err((
                        2,
                        format!("{} is not a checkpoint of {}", ck.display(), run.display()),
                    ));
                }
            }
            Ok(ck.clone())
        }
        (None, Some(run), Some((agent, step))) => archived(run, agent, step),
        _ => Err((
            2,
            "give RUN --agent J --step S, or --checkpoint PATH".into(),
        )),
    }
}

/// The checkpoint of `agent` at `step` in `run`'s archive.
pub(crate) fn archived(run: &Path, agent: u64, step: u64) -> Result<PathBuf, Fail> {
    let path = run.join("archive.jsonl");
    let archive = crate::score::read(&path).map_err(|e| (e.exit_code(), e.to_string()))?;
    let mine: Vec<_> = archive
        .records
        .iter()
        .filter(|r| r.agent == agent)
        .collect();
    let Some(r) = mine.iter().find(|r| r.step == step) else {
        let steps: Vec<String> = mine.iter().map(|r| r.step.to_string()).collect();
        let has = match steps.is_empty() {
            true => format!("no record of agent {agent}"),
            false => format!("agent {agent} at steps {}", steps.join(", ")),
        };
        return Err((
            1,
            format!(
                "{}: step {step} of agent {agent} is not archived; it has {has}",
                path.display()
            ),
        ));
    };
    let ck = r.checkpoint.as_ref().ok_or_else(|| {
        (
            1,
            format!(
                "{}: agent {agent} at step {step} has no checkpoint",
                path.display()
            ),
        )
    })?;
    Ok(run.join(ck))
}

/// Writes the GIF through a temporary file and a rename; its size.
pub(crate) fn write_gif(out: &Path, r: &Rendered, delay: u16) -> Result<u64, Fail> {
    let mut bytes = Vec::new();
    render::encode::gif(&mut bytes, &r.frames, delay).map_err(|m| (1, m))?;
    crate::fsio::write_atomic(out, &bytes).map_err(|e| (2, format!("{}: {e}", out.display())))?;
    Ok(bytes.len() as u64)
}

fn summary(ck: &Path, r: &Rendered, out: &Path, bytes: u64, ms_per_frame: f64) -> String {
    let mut s = format!(
        "{}: {} episodes, {} steps\n",
        ck.display(),
        r.bds.len(),
        r.steps
    );
    for (k, (bd, ret)) in r.bds.iter().zip(&r.returns).enumerate() {
        s += &format!(
            "episode {k}: return {ret:.4}; BD {}\n",
            render::caption(&r.bd_names, bd)
        );
    }
    let f = r.frames.first();
    let (w, h) = f.map_or((0, 0), |f| (f.width, f.height));
    s + &format!(
        "-> {} ({} frames of {w}×{h}, {bytes} bytes, {ms_per_frame:.2} ms per frame)",
        out.display(),
        r.frames.len()
    )
}
