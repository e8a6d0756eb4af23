//! Hostile-but-fair inputs for the fuzz targets (`tests/fuzz.rs`) and the
//! campaign's generator (`examples/fuzz_gen.rs`, which includes this file):
//! seeds from `tests/fuzz_corpus/<kind>/`, mutated with a seeded RNG so that
//! every input is reproducible from `(kind, seed)`.
//!
//! Text kinds get byte- and token-level mutations (tokens chosen per kind:
//! the grammar's keywords, YAML indicators, JSON punctuation, extreme
//! numbers). NPZ seeds are rebuilt member by member with valid CRCs, so the
//! mutations reach the `.npy` headers and data instead of stopping at the
//! zip checksum; a few are left as raw byte flips to test that too.
#![allow(dead_code)]

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The input kinds, one corpus directory each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Spec,
    Train,
    Diversity,
    Archive,
    Jsonl,
    Npz,
}

impl Kind {
    pub const ALL: [Kind; 6] = [
        Kind::Spec,
        Kind::Train,
        Kind::Diversity,
        Kind::Archive,
        Kind::Jsonl,
        Kind::Npz,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Spec => "spec",
            Kind::Train => "train",
            Kind::Diversity => "diversity",
            Kind::Archive => "archive",
            Kind::Jsonl => "jsonl",
            Kind::Npz => "npz",
        }
    }

    pub fn from_name(name: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The file extension its inputs are written with.
    pub fn ext(self) -> &'static str {
        match self {
            Kind::Spec => "bd",
            Kind::Train | Kind::Diversity => "yaml",
            Kind::Archive | Kind::Jsonl => "jsonl",
            Kind::Npz => "npz",
        }
    }

    fn tokens(self) -> &'static [&'static str] {
        match self {
            Kind::Spec => SPEC_TOKENS,
            Kind::Train | Kind::Diversity => YAML_TOKENS,
            Kind::Archive | Kind::Jsonl => JSON_TOKENS,
            Kind::Npz => NPY_TOKENS,
        }
    }
}

/// The spec grammar's keywords, operators and brackets (also the
/// robustness test's splice tokens).
pub const SPEC_TOKENS: &[&str] = &[
    "(",
    ")",
    "[",
    "]",
    "{",
    "}",
    ",",
    "..",
    "^",
    "-",
    "+",
    "*",
    "/",
    "==",
    "<",
    "not ",
    " and ",
    " or ",
    "if ",
    " then ",
    " else ",
    " where ",
    " has ",
    " in ",
    "scale ",
    "bd ",
    "let ",
    "const ",
    "env ",
    "streams ",
    "mean(",
    "sum(",
    "prev(",
    "discounted(",
    "softmax(",
    "norm(",
    "len",
    "t",
    "x",
    "action",
    "obs",
    "reward",
    "0",
    "1e308",
    "1e999",
    "2^1024",
    "1e200 * 1e200",
    "99999999999999999999999",
    "vector(1000000000)",
    "vector(10000)",
    "[j in 0..1000000000]",
    "[j in 0..3]",
    "#",
    "\n",
    "é",
    "\u{0}",
    "\u{FFFD}",
    "\t",
];

const YAML_TOKENS: &[&str] = &[
    ": ",
    "- ",
    "[",
    "]",
    "{",
    "}",
    ",",
    "\n",
    "\n  ",
    "\n    ",
    "---\n",
    "...\n",
    "&a ",
    "*a",
    "!!str ",
    "!!binary ",
    "? ",
    "|\n",
    ">\n",
    "\"",
    "'",
    "#",
    "\t",
    "\u{feff}",
    "~",
    "null",
    "true",
    "-1",
    "0",
    "1e999",
    ".nan",
    ".inf",
    "4294967296",
    "9223372036854775807",
    "18446744073709551616",
    "population: ",
    "num_envs: ",
    "threads: ",
    "update_epochs: ",
    "rollout_steps: ",
    "minibatch_size: ",
    "hidden: ",
    "frame: ",
    "measure: ",
    "weights: ",
    "kernel: ",
    "bandwidth: ",
    "diversity: ",
    "bd: ",
    "env: ",
    "id: ",
    "dpp",
    "rbf",
    "<<: *a",
];

const JSON_TOKENS: &[&str] = &[
    "{",
    "}",
    "[",
    "]",
    ",",
    ":",
    "\"",
    "\n",
    "\\u0000",
    "\\ud800",
    "1e999",
    "NaN",
    "-0",
    "null",
    "true",
    "0",
    "-1",
    "9223372036854775807",
    "1e308",
    "\"bd\"",
    "\"agent\"",
    "\"step\"",
    "\"quality\"",
    "\"bd_names\"",
    "\"action\"",
    "\"reward\"",
    "\"obs\"",
    "\"checkpoint\"",
    "é",
    "\u{feff}",
];

const NPY_TOKENS: &[&str] = &[
    "(0,)",
    "(1,)",
    "(2147483648,)",
    "(4611686018427387904,)",
    "(-1,)",
    "(3, 0)",
    "()",
    "'<f4'",
    "'<f8'",
    "'>f8'",
    "'|b1'",
    "'<i8'",
    "'<i4'",
    "'|u1'",
    "'<U3'",
    "'|O'",
    "True",
    "False",
    "{",
    "}",
];

/// SplitMix64: small, seedable, and the same everywhere.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9e37_79b9_7f4a_7c15)
    }
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in `0..n` (`n` ≥ 1).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    pub fn chance(&mut self, p: f64) -> bool {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }
}

/// The corpus directory of a kind.
pub fn corpus_dir(kind: Kind) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_corpus")
        .join(kind.name())
}

/// The corpus of a kind: (file name, bytes), sorted by name.
pub fn corpus(kind: Kind) -> Vec<(String, Vec<u8>)> {
    let dir = corpus_dir(kind);
    let mut out: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == kind.ext()))
        .map(|p| {
            let name = p.file_name().expect("name").to_string_lossy().into_owned();
            (name, std::fs::read(&p).expect("readable seed"))
        })
        .collect();
    out.sort();
    assert!(!out.is_empty(), "{}: no seeds", dir.display());
    out
}

/// Largest text input the mutations grow a seed to.
const MAX_TEXT: usize = 256 << 10;

/// A mutated copy of `seed` (1 to 8 mutations; sometimes none, so the seeds
/// themselves are run too).
pub fn mutate(kind: Kind, seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    if kind == Kind::Npz && !rng.chance(0.1) {
        if let Some(rebuilt) = mutate_npz(seed, rng) {
            return rebuilt;
        }
    }
    let mut s = seed.to_vec();
    if rng.chance(0.05) {
        return s;
    }
    for _ in 0..1 + rng.below(8) {
        mutate_bytes(kind, &mut s, rng);
    }
    s
}

fn mutate_bytes(kind: Kind, s: &mut Vec<u8>, rng: &mut Rng) {
    let n = s.len();
    match rng.below(7) {
        0 => s.insert(rng.below(n + 1), rng.next() as u8),
        1 | 2 => {
            let tokens = kind.tokens();
            let tok = tokens[rng.below(tokens.len())].as_bytes();
            let at = rng.below(n + 1);
            s.splice(at..at, tok.iter().copied());
        }
        3 => {
            let at = rng.below(n.max(1));
            let end = (at + 1 + rng.below(32)).min(n);
            s.drain(at.min(n)..end);
        }
        4 if n > 1 => {
            let (a, b) = (rng.below(n), rng.below(n));
            s.swap(a, b);
        }
        5 if n > 0 && n < MAX_TEXT => {
            // Repeat a range: long lines, many items, deep nesting.
            let at = rng.below(n);
            let len = 1 + rng.below(64.min(n - at));
            let piece = s[at..at + len].to_vec();
            let most = if rng.chance(0.1) { 4096 } else { 16 };
            let times = 1 + rng.below(most);
            for _ in 0..times.min((MAX_TEXT - n) / len + 1) {
                s.splice(at..at, piece.iter().copied());
            }
        }
        _ => replace_number(s, rng),
    }
}

/// Replaces a run of digits with an extreme number.
fn replace_number(s: &mut Vec<u8>, rng: &mut Rng) {
    let starts: Vec<usize> = (0..s.len())
        .filter(|&i| s[i].is_ascii_digit() && (i == 0 || !s[i - 1].is_ascii_digit()))
        .collect();
    if starts.is_empty() {
        return;
    }
    let at = starts[rng.below(starts.len())];
    let end = (at..s.len())
        .find(|&i| !s[i].is_ascii_digit())
        .unwrap_or(s.len());
    const EXTREME: &[&str] = &[
        "0",
        "1",
        "2",
        "255",
        "65536",
        "1000000",
        "4294967296",
        "9223372036854775807",
        "18446744073709551616",
        "1e308",
        "1e999",
        "-1",
        "0.5",
        "NaN",
    ];
    let with = EXTREME[rng.below(EXTREME.len())].as_bytes();
    s.splice(at..end, with.iter().copied());
}

/// An NPZ rebuilt from `seed`'s members with one structural mutation and
/// valid CRCs; `None` when the seed is not a readable zip.
fn mutate_npz(seed: &[u8], rng: &mut Rng) -> Option<Vec<u8>> {
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(seed)).ok()?;
    let mut members = Vec::new();
    for i in 0..zip.len() {
        let mut f = zip.by_index(i).ok()?;
        let mut bytes = Vec::new();
        f.read_to_end(&mut bytes).ok()?;
        members.push((f.name().to_string(), bytes));
    }
    if members.is_empty() {
        return None;
    }
    let k = rng.below(members.len());
    match rng.below(8) {
        0 => {
            members.remove(k);
        }
        1 => {
            let copy = members[k].clone();
            members.push(copy);
        }
        2 => {
            // A member whose data is far larger than any spec needs, deflated
            // to almost nothing: 16 MiB of zeros behind a valid header.
            let name = format!("big{}.npy", rng.below(100));
            let mut npy = npy_header("<f8", &format!("({},)", 2 << 20));
            npy.resize(npy.len() + (16 << 20), 0);
            members.push((name, npy));
        }
        3 => {
            let data = &mut members[k].1;
            let keep = rng.below(data.len() + 1);
            data.truncate(keep);
        }
        _ => {
            // Token and byte mutations inside the `.npy` header or data.
            let data = &mut members[k].1;
            let head = data.len().min(128);
            let mut part = data[..head].to_vec();
            for _ in 0..1 + rng.below(3) {
                mutate_bytes(Kind::Npz, &mut part, rng);
            }
            data.splice(..head, part);
        }
    }
    write_zip(&members, rng.chance(0.5))
}

/// A version-1.0 `.npy` header for `descr` and `shape`, padded to 64 bytes.
pub fn npy_header(descr: &str, shape: &str) -> Vec<u8> {
    let dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    let total = (10 + dict.len() + 1).div_ceil(64) * 64;
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&((total - 10) as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(total - 1, b' ');
    out.push(b'\n');
    out
}

/// A zip of `members` (stored or deflated), with correct CRCs.
pub fn write_zip(members: &[(String, Vec<u8>)], deflate: bool) -> Option<Vec<u8>> {
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let method = if deflate {
        zip::CompressionMethod::Deflated
    } else {
        zip::CompressionMethod::Stored
    };
    let opts = zip::write::FileOptions::default().compression_method(method);
    for (name, bytes) in members {
        w.start_file(name.as_str(), opts).ok()?;
        w.write_all(bytes).ok()?;
    }
    Some(w.finish().ok()?.into_inner())
}
