//! The fuzz campaign's generator (`scripts/fuzz-campaign`): writes mutated
//! inputs of one kind, made by the same mutations as the fuzz tests
//! (`tests/common/mutate.rs`), so any input is reproducible from its seed.
//!
//! ```sh
//! cargo run --example fuzz_gen -- KIND COUNT OUT_DIR [FIRST_SEED]
//! cargo run --example fuzz_gen -- one KIND WHICH SEED OUT_FILE   # one test case
//! ```
//!
//! KIND is spec, train, diversity, archive, jsonl or npz. Input `i` uses seed
//! file `i mod n` and RNG seed `FIRST_SEED + i`. The files a kind needs beside
//! its inputs (the `.bd` specs trajectories and training configs name) are
//! copied into OUT_DIR.

#[path = "../tests/common/mutate.rs"]
mod mutate;

use mutate::{corpus, corpus_dir, mutate, Kind, Rng};
use std::path::Path;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("one") if args.len() == 5 => one(&args[1], &args[2], &args[3], &args[4]),
        Some(_) if args.len() >= 3 => many(&args[0], &args[1], &args[2], args.get(3)),
        _ => Err(
            "usage: fuzz_gen KIND COUNT OUT_DIR [FIRST_SEED] | one KIND WHICH SEED OUT_FILE".into(),
        ),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fuzz_gen: {e}");
            ExitCode::from(2)
        }
    }
}

fn kind(name: &str) -> Result<Kind, String> {
    Kind::from_name(name).ok_or_else(|| format!("unknown kind `{name}`"))
}

fn number(s: &str) -> Result<u64, String> {
    s.parse().map_err(|_| format!("`{s}` is not a number"))
}

fn one(k: &str, which: &str, seed: &str, out: &str) -> Result<(), String> {
    let k = kind(k)?;
    let seeds = corpus(k);
    let (_, bytes) = &seeds[number(which)? as usize % seeds.len()];
    let input = mutate(k, bytes, &mut Rng::new(number(seed)?));
    std::fs::write(out, input).map_err(|e| format!("{out}: {e}"))
}

fn many(k: &str, count: &str, out: &str, first: Option<&String>) -> Result<(), String> {
    let k = kind(k)?;
    let count = number(count)? as usize;
    let first = first.map(|s| number(s)).transpose()?.unwrap_or(0);
    let out = Path::new(out);
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    copy_companions(k, out)?;
    let seeds = corpus(k);
    for i in 0..count {
        let (name, bytes) = &seeds[i % seeds.len()];
        let input = mutate(k, bytes, &mut Rng::new(first + i as u64));
        // Trajectories keep their `<spec>__` prefix: it names the spec to evaluate with.
        let prefix = match name.split_once("__") {
            Some((spec, _)) => format!("{spec}__"),
            None => String::new(),
        };
        let path = out.join(format!("{prefix}{i:06}.{}", k.ext()));
        std::fs::write(&path, input).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}

/// Copies the corpus's `.bd` files (specs of trajectories, `bd:` of configs).
fn copy_companions(k: Kind, out: &Path) -> Result<(), String> {
    if k == Kind::Spec {
        return Ok(());
    }
    let dir = corpus_dir(k);
    let entries = std::fs::read_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for e in entries.flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "bd") {
            let to = out.join(p.file_name().expect("name"));
            std::fs::copy(&p, &to).map_err(|e| format!("{}: {e}", to.display()))?;
        }
    }
    Ok(())
}
