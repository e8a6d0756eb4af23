//! `qsd train CONFIG.yaml [--resume RUN_DIR | --overwrite | --check]`: train a population (docs/training.md).

use crate::train::{self, Options};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The training config (YAML; docs/training.md).
    pub config: PathBuf,
    /// Continue the run in RUN_DIR from its last checkpoint (after a crash or kill).
    #[arg(long, value_name = "RUN_DIR")]
    pub resume: Option<PathBuf>,
    /// Start over in a directory that holds a run: the old run is moved to
    /// `NAME.old-N/` (nothing is deleted).
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Validate the config, its `.bd` spec, the env and the diversity measure,
    /// and exit (0 valid, 1 invalid, 2 unreadable) without training or
    /// touching the run directory.
    #[arg(long, conflicts_with = "resume")]
    pub check: bool,
}

pub fn run(args: Args) -> ExitCode {
    // candle's CPU kernels parallelize over RAYON_NUM_THREADS (default: every
    // core); the trainer parallelizes over agents instead, and these small
    // nets run fastest on one thread each (the measurements).
    // Set before any thread exists, so the write cannot race.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    // Under `mpirun`: one rank of several (or a clear error in a binary
    // built without the `mpi` feature); a plain start is one process.
    let comm = match crate::comm::Comm::from_env() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let loaded = match train::load(&args.config) {
        Ok(l) => l,
        Err(e) => return fail(&comm, &e.to_string(), e.exit_code(), false),
    };
    // Said before anything runs (and by `--check`): a budget that leaves
    // the method without its diversity signal trains, but not as asked.
    if comm.is_root() {
        for w in train::budget::warnings(&loaded.config) {
            eprintln!("warning: {}: {w}", loaded.file);
        }
    }
    let opts = Options {
        resume: args.resume.clone(),
        overwrite: args.overwrite,
        stop_after: None,
        progress: !args.quiet && std::io::stderr().is_terminal(),
        check_only: args.check,
        envs: None,
        interrupt: None,
    };
    match train::train_on(&loaded, &opts, &comm) {
        Ok(_) if !comm.is_root() => ExitCode::SUCCESS,
        Ok(s) if args.check => {
            let c = &loaded.config;
            println!(
                "{}: ok — {} × {} envs of `{}`, spec `{}`, {}; nothing trained",
                loaded.file,
                s.returns.len(),
                c.env.num_envs.0,
                c.env.id,
                loaded.bd_path().display(),
                s.method.name()
            );
            ExitCode::SUCCESS
        }
        Ok(s) => {
            use std::io::Write;
            let mut out = std::io::stdout().lock();
            let best = s.returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let mean = s.returns.iter().sum::<f64>() / s.returns.len().max(1) as f64;
            // A closed stdout (`| head`) must not turn a finished run into a panic.
            let total = loaded.config.total_steps.0 as u64;
            // Rounds are whole (docs/training.md, "Budget warnings").
            let past = match s.steps > total {
                true => format!(" ({} past total_steps {total})", s.steps - total),
                false => String::new(),
            };
            // An archive method's evaluations are its generations' scoring.
            let eval = match s.eval_env_steps {
                0 => String::new(),
                k => format!(" (with {k} evaluation env steps)"),
            };
            let _ = writeln!(
                out,
                "{}: {} ({} agents), {} steps/agent{past} in {} updates, {:.1}s, {:.0} env steps/s{eval}",
                s.run_dir.display(),
                s.method.name(),
                s.returns.len(),
                s.steps,
                s.updates,
                s.seconds,
                s.env_steps_per_s
            );
            let _ = writeln!(
                out,
                "  running R: mean {mean:.3}, best {best:.3}; Div {}; {} archive records",
                s.div.map_or("-".into(), |d| format!("{d:.4}")),
                s.archive_records
            );
            let _ = writeln!(
                out,
                "  score it: qsd score {0}/archive.jsonl --diversity {0}/config.yaml --plot {0}/qsd.svg",
                s.run_dir.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            let shared = matches!(e, train::TrainError::Ranks(_));
            fail(&comm, &e.to_string(), e.exit_code(), shared)
        }
    }
}

/// The end of a run on an error. One process prints it. Of several ranks, an
/// error they all share (`shared`: K > N, inputs that differ) is printed by
/// rank 0 and every rank exits; any other error is printed with its rank and
/// ends the whole job through `MPI_Abort`, so that no rank waits for this one
/// in an exchange.
fn fail(comm: &crate::comm::Comm, msg: &str, code: u8, shared: bool) -> ExitCode {
    if comm.size() == 1 || shared {
        if comm.is_root() {
            eprintln!("error: {msg}");
        }
        return ExitCode::from(code);
    }
    eprintln!("error (rank {} of {}): {msg}", comm.rank(), comm.size());
    comm.abort(i32::from(code))
}
