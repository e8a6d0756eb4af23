//! `qsd lsp` driven as an editor drives it: the binary spawned, JSON-RPC
//! over its stdin/stdout. Responses are snapshot-tested; diagnostics are
//! compared with `qsd check --format json`; bad input gets error responses
//! and the server keeps answering.

use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};

use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

/// Far above any answer's time: a reply that takes this long is a hang.
const HANG: Duration = Duration::from_secs(30);

struct Client {
    child: Child,
    stdin: ChildStdin,
    replies: Receiver<Value>,
    next_id: i64,
}

impl Client {
    fn spawn() -> Client {
        let mut child = Command::new(env!("CARGO_BIN_EXE_qsd"))
            .arg("lsp")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("qsd lsp starts");
        let stdin = child.stdin.take().expect("stdin");
        let mut out = BufReader::new(child.stdout.take().expect("stdout"));
        let (tx, replies) = channel();
        std::thread::spawn(move || {
            while let Some(v) = read_frame(&mut out) {
                if tx.send(v).is_err() {
                    break;
                }
            }
        });
        Client {
            child,
            stdin,
            replies,
            next_id: 1,
        }
    }

    fn send_raw(&mut self, body: &[u8]) {
        write!(self.stdin, "Content-Length: {}\r\n\r\n", body.len()).expect("write");
        self.stdin.write_all(body).expect("write");
        self.stdin.flush().expect("flush");
    }

    fn notify(&mut self, method: &str, params: Value) {
        let m = json!({"jsonrpc": "2.0", "method": method, "params": params});
        self.send_raw(m.to_string().as_bytes());
    }

    /// Sends a request and returns its response (notifications met on the way are dropped).
    fn request(&mut self, method: &str, params: Value) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        let m = json!({"jsonrpc": "2.0", "id": id, "method": method, "params": params});
        self.send_raw(m.to_string().as_bytes());
        self.reply_to(json!(id))
    }

    fn reply_to(&mut self, id: Value) -> Value {
        loop {
            let v = self.next();
            if v.get("id") == Some(&id) && v.get("method").is_none() {
                return v;
            }
        }
    }

    fn next(&mut self) -> Value {
        self.replies
            .recv_timeout(HANG)
            .expect("the server answers in time (no hang, no crash)")
    }

    /// The next `publishDiagnostics` notification.
    fn diagnostics(&mut self) -> Value {
        loop {
            let v = self.next();
            if v["method"] == "textDocument/publishDiagnostics" {
                return v["params"].clone();
            }
        }
    }

    fn initialize(&mut self) -> Value {
        let r = self.request(
            "initialize",
            json!({"capabilities": {}, "processId": null, "rootUri": null}),
        );
        self.notify("initialized", json!({}));
        r
    }

    fn open(&mut self, uri: &str, text: &str) -> Value {
        self.notify(
            "textDocument/didOpen",
            json!({"textDocument": {"uri": uri, "languageId": "bd", "version": 1, "text": text}}),
        );
        self.diagnostics()
    }

    fn at(&mut self, method: &str, uri: &str, line: u32, character: u32) -> Value {
        let mut params = json!({"textDocument": {"uri": uri}, "position": {"line": line, "character": character}});
        if method == "textDocument/references" {
            params["context"] = json!({"includeDeclaration": true});
        }
        self.request(method, params)
    }

    /// Shuts down and returns the exit status.
    fn shutdown(mut self) -> i32 {
        let r = self.request("shutdown", Value::Null);
        assert_eq!(r["result"], Value::Null);
        self.notify("exit", Value::Null);
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().expect("wait") {
                return status.code().expect("exit code");
            }
            assert!(start.elapsed() < HANG, "the server exits after `exit`");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

fn read_frame(r: &mut impl BufRead) -> Option<Value> {
    let mut len = None;
    loop {
        let mut line = String::new();
        if r.read_line(&mut line).ok()? == 0 {
            return None;
        }
        let line = line.trim_end();
        if line.is_empty() {
            break;
        }
        if let Some(v) = line.strip_prefix("Content-Length: ") {
            len = v.parse().ok();
        }
    }
    let mut body = vec![0; len?];
    r.read_exact(&mut body).ok()?;
    serde_json::from_slice(&body).ok()
}

/// A JSON value snapshot, pretty-printed.
fn snap(name: &str, v: &Value) {
    let text = serde_json::to_string_pretty(v).expect("JSON");
    insta::assert_snapshot!(name, text);
}

fn fixture(path: &str) -> String {
    std::fs::read_to_string(format!("{}/{path}", env!("CARGO_MANIFEST_DIR"))).expect("fixture")
}

/// (line, column, code, severity, message) of `qsd check --format json`.
fn check_json(path: &str) -> Vec<(u64, u64, String, String, String)> {
    let out = Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(["check", "--format", "json", path])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("qsd check");
    let v: Value = serde_json::from_slice(&out.stdout).expect("JSON");
    v["diagnostics"]
        .as_array()
        .expect("diagnostics")
        .iter()
        .map(|d| {
            (
                d["line"].as_u64().expect("line") - 1,
                d["column"].as_u64().expect("column") - 1,
                d["code"].as_str().expect("code").to_string(),
                d["severity"].as_str().expect("severity").to_lowercase(),
                d["message"].as_str().expect("message").to_string(),
            )
        })
        .collect()
}

const URI: &str = "file:///work/spec.bd";

#[test]
fn diagnostics_on_open_equal_qsd_checks() {
    let mut c = Client::spawn();
    let init = c.initialize();
    snap("initialize", &init["result"]);
    for fixture_path in [
        "tests/fixtures/diagnostics/unknown-name.bd",
        "tests/fixtures/diagnostics/type-mismatch.bd",
        "tests/fixtures/diagnostics/unused.bd",
        "tests/fixtures/diagnostics/syntax.bd",
    ] {
        let published = c.open(URI, &fixture(fixture_path));
        let got: Vec<_> = published["diagnostics"]
            .as_array()
            .expect("diagnostics")
            .iter()
            .map(|d| {
                let sev = match d["severity"].as_u64() {
                    Some(1) => "error",
                    Some(2) => "warning",
                    other => panic!("severity {other:?}"),
                };
                (
                    d["range"]["start"]["line"].as_u64().expect("line"),
                    d["range"]["start"]["character"]
                        .as_u64()
                        .expect("character"),
                    d["code"].as_str().expect("code").to_string(),
                    sev.to_string(),
                    d["message"].as_str().expect("message").to_string(),
                )
            })
            .collect();
        assert!(!got.is_empty(), "{fixture_path}: a spec with errors");
        assert_eq!(got, check_json(fixture_path), "{fixture_path}");
    }
    let published = c.open(URI, &fixture("tests/fixtures/diagnostics/unknown-name.bd"));
    snap("unknown_name_diagnostics", &published);
    assert_eq!(c.shutdown(), 0);
}

const SPEC: &str = "env atari\n\
                    const fps = 15\n\
                    let fire = count(action has FIRE)\n\
                    bd fire_rate = fps * fire / len scale 1 / 15\n\
                    bd up = mean(reward where action has UP)\n";

#[test]
fn hover_completion_definition_references_symbols() {
    let mut c = Client::spawn();
    c.initialize();
    let d = c.open(URI, SPEC);
    assert_eq!(d["diagnostics"], json!([]), "a clean spec");
    // Hover: a let at its use, a BD at its name, an aggregate's accumulator.
    snap(
        "hover_let_use",
        &c.at("textDocument/hover", URI, 3, 22)["result"],
    );
    snap("hover_bd", &c.at("textDocument/hover", URI, 3, 5)["result"]);
    snap(
        "hover_aggregate",
        &c.at("textDocument/hover", URI, 2, 12)["result"],
    );
    // Definition of the `let` from its use; references of it.
    snap(
        "definition_let",
        &c.at("textDocument/definition", URI, 3, 22)["result"],
    );
    snap(
        "references_let",
        &c.at("textDocument/references", URI, 2, 5)["result"],
    );
    snap(
        "symbols",
        &c.request(
            "textDocument/documentSymbol",
            json!({"textDocument": {"uri": URI}}),
        )["result"],
    );
    // Completion after `action has ` while the line is half typed (the spec does not parse).
    let typing = format!("{SPEC}bd left = count(action has ");
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": URI, "version": 2}, "contentChanges": [{"text": typing}]}),
    );
    let d = c.diagnostics();
    assert_eq!(d["diagnostics"][0]["code"], "bd::syntax");
    let items = c.at("textDocument/completion", URI, 5, 27)["result"].clone();
    let labels: Vec<&str> = items
        .as_array()
        .expect("items")
        .iter()
        .map(|i| i["label"].as_str().expect("label"))
        .collect();
    snap("completion_after_has", &json!(labels));
    assert_eq!(c.shutdown(), 0);
}

#[test]
fn formatting_and_quick_fixes() {
    let mut c = Client::spawn();
    c.initialize();
    c.open(URI, "env atari\nbd   x=count(action has FIRE)/lenn\n");
    let fmt = c.request(
        "textDocument/formatting",
        json!({"textDocument": {"uri": URI}, "options": {"tabSize": 4, "insertSpaces": true}}),
    );
    snap("formatting", &fmt["result"]);
    let actions = c.request(
        "textDocument/codeAction",
        json!({"textDocument": {"uri": URI}, "range": {"start": {"line": 1, "character": 0},
               "end": {"line": 1, "character": 40}}, "context": {"diagnostics": []}}),
    );
    let fix = &actions["result"][0];
    assert_eq!(fix["title"], "Replace with `len`");
    assert_eq!(fix["edit"]["changes"][URI][0]["newText"], "len");
    assert_eq!(c.shutdown(), 0);
}

#[test]
fn bad_input_gets_error_responses_and_the_server_goes_on() {
    let mut c = Client::spawn();
    // A request before `initialize`.
    let r = c.request("textDocument/hover", json!({}));
    assert_eq!(r["error"]["code"], -32002, "{r}");
    c.initialize();
    // Invalid UTF-8 and broken JSON: parse errors, id null.
    c.send_raw(b"{\"jsonrpc\": \"2.0\", \"id\": 99, \"method\": \"x\xff\"}");
    let r = c.next();
    assert_eq!(
        (r["error"]["code"].clone(), r["id"].clone()),
        (json!(-32700), Value::Null),
        "{r}"
    );
    c.send_raw(b"{not json");
    assert_eq!(c.next()["error"]["code"], -32700);
    // A body that is JSON but no message.
    c.send_raw(b"[1, 2]");
    assert_eq!(c.next()["error"]["code"], -32600);
    // Unknown method; bad parameters; a document not open.
    assert_eq!(
        c.request("qsd/frobnicate", json!({}))["error"]["code"],
        -32601
    );
    assert_eq!(
        c.request("textDocument/hover", json!({"nope": 1}))["error"]["code"],
        -32602
    );
    assert_eq!(
        c.at("textDocument/hover", "file:///not-open.bd", 0, 0)["error"]["code"],
        -32602
    );
    // Positions past the end.
    c.open(URI, SPEC);
    let r = c.at("textDocument/hover", URI, 400, 0);
    assert_eq!(r["error"]["code"], -32602, "{r}");
    assert!(r["error"]["message"]
        .as_str()
        .expect("message")
        .contains("past the end"));
    let r = c.at("textDocument/completion", URI, 0, 4000);
    assert!(
        r["result"].is_array(),
        "a character past the line's end is its end: {r}"
    );
    // A 10 MB document: answered (the front end refuses it with bd::limit), no hang.
    let big = format!(
        "{SPEC}{}",
        "# padding padding padding padding padding padding padding\n".repeat(180_000)
    );
    assert!(big.len() > 10_000_000);
    let start = Instant::now();
    let d = c.open("file:///big.bd", &big);
    assert_eq!(
        d["diagnostics"][0]["code"], "bd::limit",
        "{}",
        d["diagnostics"][0]
    );
    let r = c.at("textDocument/hover", "file:///big.bd", 150_000, 3);
    assert!(r.get("error").is_none(), "{r}");
    let params = json!({"textDocument": {"uri": "file:///big.bd"}, "options": {"tabSize": 4, "insertSpaces": true}});
    let r = c.request("textDocument/formatting", params);
    assert_eq!(r["error"]["code"], -32803, "formatting refuses it: {r}");
    assert!(start.elapsed() < HANG);
    // Still serving.
    assert!(c.at("textDocument/hover", URI, 3, 22)["result"]["contents"].is_object());
    assert_eq!(c.shutdown(), 0);
}

/// Mutated copies of the shipped specs (the robustness test's splices):
/// every request at several positions answers without an internal error.
#[test]
fn fuzzed_documents_never_crash_the_server() {
    let mut specs: Vec<String> =
        std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/bd_specs"))
            .expect("bd_specs")
            .map(|e| std::fs::read_to_string(e.expect("entry").path()).expect("spec"))
            .collect();
    specs.sort();
    const SPLICES: &[&str] = &[
        "(",
        ")",
        "[",
        "{",
        "}",
        ",",
        "..",
        "^",
        "-",
        "==",
        " has ",
        " in { ",
        " where ",
        "if ",
        "\u{e9}",
        "#",
        "\n",
        "bd",
        "let x = ",
        "mean(",
        "[j in 0..3]",
    ];
    let mut c = Client::spawn();
    c.initialize();
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = move |n: usize| {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng % n as u64) as usize
    };
    let mut n = 0;
    for spec in &specs {
        for _ in 0..6 {
            let mut text = spec.clone();
            for _ in 0..1 + next(4) {
                let mut at = next(text.len() + 1);
                while !text.is_char_boundary(at) {
                    at -= 1;
                }
                if next(3) == 0 {
                    let mut end = (at + next(8)).min(text.len());
                    while !text.is_char_boundary(end) {
                        end -= 1;
                    }
                    text.replace_range(at..end, "");
                } else {
                    text.insert_str(at, SPLICES[next(SPLICES.len())]);
                }
            }
            let uri = format!("file:///fuzz{n}.bd");
            n += 1;
            exercise(&mut c, &uri, &text, &mut next);
        }
    }
    assert_eq!(c.shutdown(), 0);
}

/// Opens `text` and sends every request at a few positions: none may fail
/// but formatting an unparseable spec and a rename that cannot be made
/// (`RequestFailed`).
fn exercise(c: &mut Client, uri: &str, text: &str, next: &mut impl FnMut(usize) -> usize) {
    c.open(uri, text);
    let lines = text.lines().count().max(1);
    for method in [
        "textDocument/hover",
        "textDocument/completion",
        "textDocument/definition",
        "textDocument/references",
        "textDocument/prepareRename",
        "textDocument/signatureHelp",
    ] {
        let (line, ch) = (next(lines) as u32, next(60) as u32);
        let r = c.at(method, uri, line, ch);
        assert!(
            r.get("error").is_none(),
            "{method} at {line}:{ch} of\n{text}\n{r}"
        );
    }
    for method in [
        "textDocument/documentSymbol",
        "textDocument/formatting",
        "textDocument/rename",
        "textDocument/inlayHint",
        "textDocument/semanticTokens/full",
    ] {
        let (line, ch) = (next(lines) as u32, next(60) as u32);
        let params = json!({"textDocument": {"uri": uri}, "options": {"tabSize": 4, "insertSpaces": true},
            "position": {"line": line, "character": ch}, "newName": "renamed",
            "range": {"start": {"line": 0, "character": 0}, "end": {"line": line, "character": ch}}});
        let r = c.request(method, params);
        let code = r["error"]["code"].as_i64();
        assert!(
            code.is_none() || code == Some(-32803),
            "{method} of\n{text}\n{r}"
        );
    }
}

/// The diagnostic fixtures and, where it exists, the fuzz harness's seed
/// corpus of specs (tests/fuzz_corpus/spec/), read as an editor would
/// (lossily for bytes that are not UTF-8).
#[test]
fn fixtures_and_the_fuzz_corpus_never_crash_the_server() {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut files = Vec::new();
    for dir in ["tests/fixtures/diagnostics", "tests/fuzz_corpus/spec"] {
        let Ok(entries) = std::fs::read_dir(format!("{root}/{dir}")) else {
            continue;
        };
        files.extend(entries.map(|e| e.expect("entry").path()));
    }
    files.sort();
    assert!(files.len() >= 25, "the fixtures are there");
    let mut c = Client::spawn();
    c.initialize();
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move |n: usize| {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng % n as u64) as usize
    };
    for (i, path) in files.iter().enumerate() {
        let text = String::from_utf8_lossy(&std::fs::read(path).expect("readable")).into_owned();
        for _ in 0..3 {
            exercise(&mut c, &format!("file:///corpus{i}.bd"), &text, &mut next);
        }
    }
    assert_eq!(c.shutdown(), 0);
}

/// Issue 24's editor sequence: the last line is being typed, and definition,
/// references, hover, symbols and diagnostics still answer on the rest.
#[test]
fn a_statement_being_typed_leaves_the_rest_of_the_document_working() {
    let typing = "env atari\n\
                  let lefts = count(action has LEFT)\n\
                  bd l = lefts / len\n\
                  bd f = count(action has";
    let mut c = Client::spawn();
    c.initialize();
    let d = c.open(
        URI,
        "env atari\nlet lefts = count(action has LEFT)\nbd l = lefts / len\n",
    );
    assert_eq!(d["diagnostics"], json!([]));
    for (version, text) in [
        (
            2,
            "env atari\nlet lefts = count(action has LEFT)\nbd l = lefts / len\nbd f",
        ),
        (3, typing),
    ] {
        c.notify(
            "textDocument/didChange",
            json!({"textDocument": {"uri": URI, "version": version}, "contentChanges": [{"text": text}]}),
        );
    }
    let d = c.diagnostics();
    let diags = d["diagnostics"].as_array().expect("diagnostics");
    assert_eq!(diags.len(), 1, "only the statement being typed: {d}");
    assert_eq!(diags[0]["code"], "bd::syntax");
    assert_eq!(diags[0]["range"]["start"]["line"], 3, "{d}");
    // Definition of `lefts` from its use on line 3 (index 2): its `let`.
    let def = c.at("textDocument/definition", URI, 2, 8);
    assert_eq!(
        def["result"]["range"],
        json!({"start": {"line": 1, "character": 4}, "end": {"line": 1, "character": 9}}),
        "{def}"
    );
    let refs = c.at("textDocument/references", URI, 1, 6)["result"].clone();
    assert_eq!(refs.as_array().map(Vec::len), Some(2), "{refs}");
    // Hover on `l`: the BD, its range and dimension.
    let hover = c.at("textDocument/hover", URI, 2, 3);
    let text = hover["result"]["contents"]["value"]
        .as_str()
        .unwrap_or_default();
    assert!(
        text.contains("bd l") && text.contains("BD of dimension 1"),
        "{hover}"
    );
    let symbols = c.request(
        "textDocument/documentSymbol",
        json!({"textDocument": {"uri": URI}}),
    );
    let names: Vec<&str> = symbols["result"]
        .as_array()
        .expect("symbols")
        .iter()
        .map(|s| s["name"].as_str().expect("name"))
        .collect();
    assert_eq!(names, ["atari", "lefts", "l"]);
    // A space typed: completion offers the values `has` can test, from this text's schema.
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": URI, "version": 4}, "contentChanges": [{"text": format!("{typing} ")}]}),
    );
    let items = c.at("textDocument/completion", URI, 3, 24)["result"].clone();
    assert!(
        items
            .as_array()
            .is_some_and(|i| i.iter().any(|i| i["label"] == "LEFT")),
        "{items}"
    );
    // Formatting refuses the broken file instead of rewriting it.
    let fmt = c.request(
        "textDocument/formatting",
        json!({"textDocument": {"uri": URI}, "options": {"tabSize": 4, "insertSpaces": true}}),
    );
    assert_eq!(fmt["error"]["code"], -32803, "{fmt}");
    // The line finished: the same answers, and no diagnostic.
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": URI, "version": 5}, "contentChanges": [{"text": format!("{typing} FIRE)\n")}]}),
    );
    assert_eq!(c.diagnostics()["diagnostics"], json!([]));
    assert_eq!(
        c.at("textDocument/definition", URI, 2, 8)["result"],
        def["result"]
    );
    assert_eq!(c.shutdown(), 0);
}

/// Issue 24's probe findings on the wire: ids outside i32, a bad
/// Content-Length, the schema of the current text, CR-only line ends and
/// UTF-16 columns.
#[test]
fn probe_findings_are_answered_on_the_wire() {
    let mut c = Client::spawn();
    c.initialize();
    // Ids outside i32 are requests, answered with the id as sent; an `exit`
    // with such an id is a request (unknown as one), not the notification.
    for id in [
        json!(2_147_483_648u64),
        json!(1_099_511_627_776u64),
        json!("x"),
    ] {
        let m = json!({"jsonrpc": "2.0", "id": id, "method": "shutdown-not", "params": null});
        c.send_raw(m.to_string().as_bytes());
        let r = c.reply_to(id.clone());
        assert_eq!(r["error"]["code"], -32601, "{r}");
    }
    c.send_raw(br#"{"jsonrpc":"2.0","id":4294967296,"method":"exit"}"#);
    assert_eq!(c.reply_to(json!(4_294_967_296u64))["error"]["code"], -32601);
    // A negative Content-Length: a parse error, and the next request is answered.
    c.stdin
        .write_all(b"Content-Length: -5\r\n\r\n{\"jsonrpc\":\"2.0\",\"id\":77,\"method\":\"x\"}")
        .expect("write");
    assert_eq!(c.next()["error"]["code"], -32700);
    let r = c.request("qsd/still-there", json!({}));
    assert_eq!(r["error"]["code"], -32601, "{r}");
    // The schema is the current text's: Hopper's streams are gone after the `env` changes.
    c.open(URI, &fixture("bd_specs/hopper.bd"));
    let atari = "env atari\nbd x = count(action has ";
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": URI, "version": 2}, "contentChanges": [{"text": atari}]}),
    );
    c.diagnostics();
    let labels = |r: Value| -> Vec<String> {
        r["result"]
            .as_array()
            .expect("items")
            .iter()
            .map(|i| i["label"].as_str().expect("label").to_string())
            .collect()
    };
    let has = labels(c.at("textDocument/completion", URI, 1, 24));
    assert!(has.contains(&"FIRE".to_string()), "{has:?}");
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": URI, "version": 3}, "contentChanges": [{"text": "env atari\nbd x = "}]}),
    );
    c.diagnostics();
    let operands = labels(c.at("textDocument/completion", URI, 1, 7));
    assert!(operands.contains(&"lives".to_string()), "{operands:?}");
    assert!(
        !operands.contains(&"x_velocity".to_string()),
        "{operands:?}"
    );
    // CR-only line ends, and a column after a character of two UTF-16 units.
    let cr = "env atari\r# \u{1f600}\rlet a = count(action has FIRE)\rbd b = a / len # \u{e9}\rbd c = \u{1f600}\r";
    let d = c.open("file:///cr.bd", cr);
    assert_eq!(
        d["diagnostics"][0]["range"]["start"],
        json!({"line": 4, "character": 7}),
        "{d}"
    );
    let def = c.at("textDocument/definition", "file:///cr.bd", 3, 7);
    assert_eq!(
        def["result"]["range"],
        json!({"start": {"line": 2, "character": 4}, "end": {"line": 2, "character": 5}}),
        "{def}"
    );
    assert_eq!(c.shutdown(), 0);
}

/// Rename, inlay hints, semantic tokens and signature help, as an editor asks for them.
#[test]
fn rename_hints_tokens_and_signature_help() {
    let mut c = Client::spawn();
    c.initialize();
    c.open(URI, SPEC);
    let doc = json!({"uri": URI});
    let prepare = c.request(
        "textDocument/prepareRename",
        json!({"textDocument": doc, "position": {"line": 3, "character": 22}}),
    );
    assert_eq!(
        prepare["result"]["start"],
        json!({"line": 3, "character": 21}),
        "{prepare}"
    );
    let edit = c.request(
        "textDocument/rename",
        json!({"textDocument": doc, "position": {"line": 3, "character": 22}, "newName": "fires"}),
    );
    let edits = edit["result"]["changes"][URI].as_array().expect("edits");
    assert_eq!(edits.len(), 2, "the let and its use: {edit}");
    assert!(edits.iter().all(|e| e["newText"] == "fires"));
    let refused = c.request(
        "textDocument/rename",
        json!({"textDocument": doc, "position": {"line": 3, "character": 22}, "newName": "fps"}),
    );
    assert_eq!(refused["error"]["code"], -32803, "{refused}");
    let hints = c.request(
        "textDocument/inlayHint",
        json!({"textDocument": doc, "range": {"start": {"line": 0, "character": 0}, "end": {"line": 9, "character": 0}}}),
    );
    let labels: Vec<&str> = hints["result"]
        .as_array()
        .expect("hints")
        .iter()
        .map(|h| h["label"].as_str().expect("label"))
        .collect();
    assert_eq!(
        labels,
        [": dim 1 · [0, 1]", ": dim 1 · [-inf, inf]"],
        "{hints}"
    );
    let tokens = c.request(
        "textDocument/semanticTokens/full",
        json!({"textDocument": doc}),
    );
    let data = tokens["result"]["data"].as_array().expect("data");
    assert!(
        data.len() > 5 * 20 && data.len().is_multiple_of(5),
        "{tokens}"
    );
    let help = c.request(
        "textDocument/signatureHelp",
        json!({"textDocument": doc, "position": {"line": 4, "character": 17}}),
    );
    assert_eq!(
        help["result"]["signatures"][0]["label"], "mean(e [where p])",
        "{help}"
    );
    assert_eq!(c.shutdown(), 0);
}
