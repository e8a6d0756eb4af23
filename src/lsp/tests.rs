//! The server's handling of messages received together ([`Server::batch`]):
//! coalesced checks, cancellation, refused changes.

use super::*;
use serde_json::json;

const URI: &str = "file:///a.bd";

fn note(method: &str, params: Value) -> Message {
    Notification::new(method.into(), params).into()
}

fn request(id: i32, method: &str, params: Value) -> Message {
    Request::new(RequestId::from(id), method.into(), params).into()
}

fn change(version: i32, text: &str) -> Message {
    note(
        "textDocument/didChange",
        json!({"textDocument": {"uri": URI, "version": version}, "contentChanges": [{"text": text}]}),
    )
}

fn hover(id: i32, line: u32, character: u32) -> Message {
    request(
        id,
        "textDocument/hover",
        json!({"textDocument": {"uri": URI}, "position": {"line": line, "character": character}}),
    )
}

fn running(text: &str) -> Server {
    let mut s = Server::new();
    let (_, exit) = s.batch(vec![
        request(0, "initialize", json!({"capabilities": {}})),
        note(
            "textDocument/didOpen",
            json!({"textDocument": {"uri": URI, "languageId": "bd", "version": 1, "text": text}}),
        ),
    ]);
    assert_eq!(exit, None);
    s
}

fn published(out: &[Message]) -> Vec<Option<i32>> {
    out.iter()
        .filter_map(|m| match m {
            Message::Notification(n) if n.method == note::PublishDiagnostics::METHOD => {
                Some(n.params["version"].as_i64().map(|v| v as i32))
            }
            _ => None,
        })
        .collect()
}

#[test]
fn changes_received_together_are_checked_once() {
    let mut s = running("env atari\n");
    let mut batch: Vec<Message> = (2..12)
        .map(|v| change(v, &format!("env atari\nbd b = {v}\n")))
        .collect();
    batch.push(hover(7, 1, 3));
    let (out, _) = s.batch(batch);
    // One check, of the last text, before the hover is answered.
    assert_eq!(published(&out), [Some(11)]);
    let Message::Response(r) = &out[1] else {
        panic!("the hover's answer: {out:?}")
    };
    let hover = r.result.as_ref().expect("a result").to_string();
    assert!(hover.contains("bd b"), "{hover}");
    assert_eq!(
        s.docs[&Url::parse(URI).expect("uri")].text(),
        "env atari\nbd b = 11\n"
    );
}

#[test]
fn a_request_cancelled_before_it_is_answered_gets_request_cancelled() {
    let mut s = running("env atari\nbd b = 1\n");
    let (out, _) = s.batch(vec![
        hover(5, 1, 3),
        note("$/cancelRequest", json!({"id": 5})),
        hover(6, 1, 3),
    ]);
    let answers: Vec<(String, Option<i32>)> = out
        .iter()
        .filter_map(|m| match m {
            Message::Response(r) => Some((r.id.to_string(), r.error.as_ref().map(|e| e.code))),
            _ => None,
        })
        .collect();
    assert_eq!(
        answers,
        [
            ("5".into(), Some(ErrorCode::RequestCanceled as i32)),
            ("6".into(), None)
        ]
    );
}

#[test]
fn changes_full_sync_cannot_apply_are_refused_with_a_logged_error() {
    let mut s = running("env atari\nbd b = 1\n");
    let ranged = json!({"textDocument": {"uri": URI, "version": 2}, "contentChanges": [
        {"range": {"start": {"line": 9, "character": 0}, "end": {"line": 9, "character": 0}}, "text": "x"}]});
    let number =
        json!({"textDocument": {"uri": URI, "version": 3}, "contentChanges": [{"text": 5}]});
    let closed = json!({"textDocument": {"uri": "file:///b.bd", "version": 1}, "contentChanges": [{"text": ""}]});
    for params in [ranged, number, closed] {
        let (out, _) = s.batch(vec![note("textDocument/didChange", params.clone())]);
        let [Message::Notification(n)] = &out[..] else {
            panic!("one log message for {params}: {out:?}")
        };
        assert_eq!(n.method, "window/logMessage");
        assert_eq!(n.params["type"], 1, "an error");
        assert!(n.params["message"]
            .as_str()
            .expect("message")
            .contains("refused"));
    }
    assert_eq!(
        s.docs[&Url::parse(URI).expect("uri")].text(),
        "env atari\nbd b = 1\n"
    );
}

#[test]
fn closing_a_document_frees_it() {
    let mut s = running("env atari\nbd b = 1\n");
    let (out, _) = s.batch(vec![note(
        "textDocument/didClose",
        json!({"textDocument": {"uri": URI}}),
    )]);
    assert_eq!(published(&out), [None]);
    let (out, _) = s.batch(vec![change(2, "env atari\n")]);
    assert!(out
        .iter()
        .any(|m| matches!(m, Message::Notification(n) if n.method == "window/logMessage")));
    assert!(s.docs.is_empty() && s.pending.is_empty());
}

#[test]
fn at_most_max_published_diagnostics_are_sent_and_a_note_says_how_many_more() {
    let text: String = std::iter::once("env cartpole\n".to_string())
        .chain((0..1500).map(|i| format!("bd b{i} = nope{i}\n")))
        .collect();
    let doc = Document::new(Url::parse(URI).expect("uri"), 1, text);
    assert_eq!(doc.checked.diagnostics.len(), 1500);
    let sent = doc.published();
    assert_eq!(sent.len(), document::MAX_PUBLISHED + 1);
    let note = sent.last().expect("a note");
    assert_eq!(note.severity, Some(DiagnosticSeverity::INFORMATION));
    assert!(note.message.starts_with("500 more"), "{}", note.message);
}

#[test]
fn initialize_and_shutdown_are_not_cancelled() {
    let mut s = Server::new();
    let (out, _) = s.batch(vec![
        request(0, "initialize", json!({"capabilities": {}})),
        note("$/cancelRequest", json!({"id": 0})),
        request(1, "shutdown", Value::Null),
        note("$/cancelRequest", json!({"id": 1})),
    ]);
    let errors: Vec<_> = out
        .iter()
        .filter_map(|m| match m {
            Message::Response(r) => Some(r.error.is_some()),
            _ => None,
        })
        .collect();
    assert_eq!(errors, [false, false]);
    assert_eq!(s.state, State::ShutDown);
}
