//! The fuzz campaign's generator (`scripts/fuzz-campaign`): writes mutated
//! inputs of one kind, made by the same mutations as the fuzz tests
//! (`tests/common/mutate.rs`), so any input is reproducible from its seed.
//!
//! ```sh
//! cargo run --example fuzz_gen -- KIND COUNT OUT_DIR [FIRST_SEED]
//! cargo run --example fuzz_gen -- one KIND WHICH SEED OUT_FILE   # one test case
//! ```
//!
//! KIND is spec, train, diversity, archive, jsonl, npz or lsp (a session of
//! framed messages for `qsd lsp`'s stdin, `tests/common/lsp_session.rs`,
//! built from the spec seeds). Input `i` uses seed
//! file `i mod n` and RNG seed `FIRST_SEED + i`. The files a kind needs beside
//! its inputs (the `.bd` specs trajectories and training configs name) are
//! copied into OUT_DIR.

#[path = "../tests/common/lsp_session.rs"]
mod lsp_session;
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

/// What a kind's inputs are made of: the mutated seeds of a kind, or LSP
/// sessions built from the spec seeds.
#[derive(Clone, Copy)]
struct Gen {
    kind: Kind,
    lsp: bool,
}

impl Gen {
    fn input(self, seed: &[u8], rng: &mut Rng) -> Vec<u8> {
        if self.lsp {
            lsp_session::session(seed, rng)
        } else {
            mutate(self.kind, seed, rng)
        }
    }
    fn ext(self) -> &'static str {
        if self.lsp {
            "lsp"
        } else {
            self.kind.ext()
        }
    }
}

fn kind(name: &str) -> Result<Gen, String> {
    if name == "lsp" {
        return Ok(Gen {
            kind: Kind::Spec,
            lsp: true,
        });
    }
    let kind = Kind::from_name(name).ok_or_else(|| format!("unknown kind `{name}`"))?;
    Ok(Gen { kind, lsp: false })
}

fn number(s: &str) -> Result<u64, String> {
    s.parse().map_err(|_| format!("`{s}` is not a number"))
}

fn one(k: &str, which: &str, seed: &str, out: &str) -> Result<(), String> {
    let g = kind(k)?;
    let seeds = corpus(g.kind);
    let (_, bytes) = &seeds[number(which)? as usize % seeds.len()];
    let input = g.input(bytes, &mut Rng::new(number(seed)?));
    std::fs::write(out, input).map_err(|e| format!("{out}: {e}"))
}

fn many(k: &str, count: &str, out: &str, first: Option<&String>) -> Result<(), String> {
    let g = kind(k)?;
    let k = g.kind;
    let count = number(count)? as usize;
    let first = first.map(|s| number(s)).transpose()?.unwrap_or(0);
    let out = Path::new(out);
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    copy_companions(k, out)?;
    let seeds = corpus(k);
    for i in 0..count {
        let (name, bytes) = &seeds[i % seeds.len()];
        let input = g.input(bytes, &mut Rng::new(first + i as u64));
        // Trajectories keep their `<spec>__` prefix: it names the spec to evaluate with.
        let prefix = match name.split_once("__") {
            Some((spec, _)) => format!("{spec}__"),
            None => String::new(),
        };
        let path = out.join(format!("{prefix}{i:06}.{}", g.ext()));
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
