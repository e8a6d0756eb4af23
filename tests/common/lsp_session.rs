//! Generated `qsd lsp` sessions for the fuzz campaign's `lsp` kind: the
//! bytes an editor (or a broken one) would write to the server's stdin.
//!
//! A session initializes, opens a mutated spec (now and then one of
//! several MB), then sends a random sequence of rapid full-text changes
//! (more mutations of it), requests of every kind at random positions (some
//! far past the end), cancellations, ranged changes the server must refuse,
//! closes and reopens, and framed garbage (bytes that are not UTF-8 or not
//! JSON, ids of every form, a negative or missing `Content-Length`); then
//! `shutdown` and `exit`. Reproducible from its seed.

use super::mutate::{mutate, Kind, Rng};
use serde_json::{json, Value};

const URI: &str = "file:///fuzz.bd";

const POSITIONED: &[&str] = &[
    "textDocument/hover",
    "textDocument/completion",
    "textDocument/definition",
    "textDocument/references",
    "textDocument/prepareRename",
    "textDocument/rename",
    "textDocument/signatureHelp",
];

const WHOLE: &[&str] = &[
    "textDocument/documentSymbol",
    "textDocument/formatting",
    "textDocument/inlayHint",
    "textDocument/semanticTokens/full",
    "textDocument/codeAction",
];

fn frame(body: &[u8]) -> Vec<u8> {
    let mut out = format!("Content-Length: {}\r\n\r\n", body.len()).into_bytes();
    out.extend_from_slice(body);
    out
}

fn message(v: Value) -> Vec<u8> {
    frame(v.to_string().as_bytes())
}

/// A position: mostly inside the text, sometimes past its end.
fn position(rng: &mut Rng, lines: usize) -> Value {
    let (line, character) = match rng.below(10) {
        0 => (lines + rng.below(1 << 20), rng.below(100)),
        1 => (rng.below(lines + 1), (1usize << 31) + rng.below(1000)),
        _ => (rng.below(lines.max(1)), rng.below(80)),
    };
    json!({"line": line, "character": character})
}

/// A document: a mutated spec, now and then repeated to several MB.
fn document(seed: &[u8], rng: &mut Rng) -> String {
    let text = String::from_utf8_lossy(&mutate(Kind::Spec, seed, rng)).into_owned();
    if rng.chance(0.025) {
        let target = (2 + rng.below(4)) << 20;
        let piece = if rng.chance(0.5) {
            "\n".to_string()
        } else {
            format!("{text}\n")
        };
        return piece.repeat(target / piece.len().max(1) + 1);
    }
    text
}

fn garbage(rng: &mut Rng) -> Vec<u8> {
    match rng.below(8) {
        0 => frame(
            &(0..rng.below(64))
                .map(|_| rng.next() as u8)
                .collect::<Vec<_>>(),
        ),
        1 => frame(b"{\"jsonrpc\": \"2.0\", \"id\": 1, \"method\": \"x\xff\"}"),
        2 => frame(b"{not json"),
        3 => b"Content-Length: -5\r\n\r\n{\"id\": 1}".to_vec(),
        4 => b"X-Other: 1\r\n\r\n".to_vec(),
        5 => {
            let ids = [
                json!(1u64 << 31),
                json!(1u64 << 40),
                json!(-1),
                json!(1.5),
                json!("s"),
                json!(null),
                json!(true),
                json!([1]),
            ];
            let id = ids[rng.below(ids.len())].clone();
            let method = ["exit", "shutdown", "textDocument/hover", "nope"][rng.below(4)];
            message(json!({"jsonrpc": "2.0", "id": id, "method": method, "params": {}}))
        }
        6 => message(json!({"jsonrpc": "2.0", "method": "textDocument/didChange",
            "params": {"textDocument": {"uri": URI, "version": 0}, "contentChanges": [{"text": 5}]}})),
        _ => frame(b"[1, 2]"),
    }
}

/// The bytes of one session built from `seed` (a spec).
pub fn session(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut out = Vec::new();
    if rng.chance(0.1) {
        out.extend(garbage(rng));
    }
    out.extend(message(
        json!({"jsonrpc": "2.0", "id": 0, "method": "initialize",
        "params": {"capabilities": {}, "processId": null, "rootUri": null}}),
    ));
    out.extend(message(
        json!({"jsonrpc": "2.0", "method": "initialized", "params": {}}),
    ));
    let mut text = document(seed, rng);
    out.extend(message(
        json!({"jsonrpc": "2.0", "method": "textDocument/didOpen",
        "params": {"textDocument": {"uri": URI, "languageId": "bd", "version": 1, "text": text}}}),
    ));
    let mut id = 1u64;
    let mut version = 1;
    for _ in 0..10 + rng.below(40) {
        let lines = text.lines().count() + 1;
        let step = match rng.below(20) {
            0..=5 => {
                version += 1;
                // After a document of several MB, back to a small one (the
                // session file stays small).
                text = if rng.chance(0.3) || text.len() > 1 << 20 {
                    document(seed, rng)
                } else {
                    String::from_utf8_lossy(&mutate(Kind::Spec, text.as_bytes(), rng)).into_owned()
                };
                json!({"method": "textDocument/didChange", "params": {"textDocument": {"uri": URI, "version": version},
                    "contentChanges": [{"text": text}]}})
            }
            6..=11 => {
                id += 1;
                let method = POSITIONED[rng.below(POSITIONED.len())];
                let new_name = ["x", "len", "bd", "new_name"][rng.below(4)];
                json!({"id": id, "method": method, "params": {"textDocument": {"uri": URI},
                    "position": position(rng, lines), "newName": new_name,
                    "context": {"includeDeclaration": true}}})
            }
            12..=14 => {
                id += 1;
                let method = WHOLE[rng.below(WHOLE.len())];
                let (start, end) = (position(rng, lines), position(rng, lines));
                json!({"id": id, "method": method, "params": {"textDocument": {"uri": URI},
                    "options": {"tabSize": 4, "insertSpaces": true}, "range": {"start": start, "end": end},
                    "context": {"diagnostics": []}}})
            }
            15 => {
                json!({"method": "$/cancelRequest", "params": {"id": id.saturating_sub(rng.below(3) as u64)}})
            }
            16 => {
                json!({"method": "textDocument/didChange", "params": {"textDocument": {"uri": URI, "version": version},
                "contentChanges": [{"range": {"start": position(rng, lines), "end": position(rng, lines)}, "text": "x"}]}})
            }
            17 => {
                out.extend(message(
                    json!({"jsonrpc": "2.0", "method": "textDocument/didClose",
                    "params": {"textDocument": {"uri": URI}}}),
                ));
                json!({"method": "textDocument/didOpen", "params": {"textDocument": {"uri": URI,
                    "languageId": "bd", "version": version, "text": text}}})
            }
            _ => {
                out.extend(garbage(rng));
                continue;
            }
        };
        let mut m = step;
        m["jsonrpc"] = "2.0".into();
        out.extend(message(m));
    }
    out.extend(message(
        json!({"jsonrpc": "2.0", "id": id + 1, "method": "shutdown"}),
    ));
    out.extend(message(json!({"jsonrpc": "2.0", "method": "exit"})));
    out
}
