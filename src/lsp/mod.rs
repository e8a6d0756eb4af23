//! `qsd lsp`: a Language Server Protocol server for `.bd` specs over stdio.
//!
//! Built on `lsp-types` (the protocol's types) and `lsp-server`'s message
//! type, the synchronous pair rust-analyzer uses: one thread, one message at
//! a time, no async runtime. Every document is checked by the same front end
//! as `qsd check` ([`crate::lang::check_source`]) on open and on each change
//! (full sync); requests read the result and the checker's side table.
//!
//! The server never dies on input: malformed frames get JSON-RPC errors
//! ([`transport`]), requests before `initialize` get `ServerNotInitialized`,
//! unknown methods `MethodNotFound`, bad parameters and positions past the
//! end `InvalidParams`, and a panic in a handler an `InternalError` (the
//! front end's depth guard bounds its recursion).

mod complete;
mod document;
mod features;
mod fixes;
mod hints;
pub mod position;
mod rename;
mod tokens;
pub mod transport;

use document::Document;
use lsp_server::{ErrorCode, Message, Notification, Request, RequestId, Response};
use lsp_types::notification::{self as note, Notification as _};
use lsp_types::request::{self as req, Request as _};
use lsp_types::*;
use serde_json::Value;
use std::collections::{HashMap, HashSet};
use std::io::{self, BufRead, Write};
use std::sync::mpsc::RecvTimeoutError;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Uninitialized,
    Running,
    ShutDown,
}

/// A failed request: the JSON-RPC error code and message.
type Failure = (ErrorCode, String);

pub struct Server {
    state: State,
    docs: HashMap<Url, Document>,
    /// Texts opened or changed and not checked yet: checked when a request
    /// needs them or when the messages already received are handled, so a
    /// burst of keystrokes is checked once.
    pending: HashMap<Url, (i32, String)>,
    /// Ids of requests `$/cancelRequest` named before they were answered.
    cancelled: HashSet<RequestId>,
}

/// Frames read ahead of the one being handled (bounded: the reader waits).
const READ_AHEAD: usize = 64;

/// How long changed documents wait for the next change before they are
/// checked (a request that needs them checks them at once).
const DEBOUNCE: std::time::Duration = std::time::Duration::from_millis(50);

/// Serves one client until `exit` or the end of the input. Returns the exit
/// status the protocol asks for: 0 after `shutdown`, 1 otherwise.
///
/// A thread reads the frames; this one handles every frame already read
/// before it checks changed documents, and checks them only once changes
/// pause for `DEBOUNCE` (50 ms) or a request needs them: rapid changes are
/// checked once, and a `$/cancelRequest` sent behind a request is seen
/// before it is answered.
pub fn serve<R: BufRead + Send + 'static>(input: R, output: &mut impl Write) -> io::Result<u8> {
    let (tx, rx) = std::sync::mpsc::sync_channel(READ_AHEAD);
    std::thread::Builder::new()
        .name("lsp-reader".into())
        .spawn(move || {
            let mut input = input;
            loop {
                let frame = transport::read(&mut input);
                let end = !matches!(frame, Ok(Some(_)));
                if tx.send(frame).is_err() || end {
                    break;
                }
            }
        })?;
    let mut server = Server::new();
    loop {
        // With changes not checked yet, wait a little for the next keystroke
        // before checking them.
        let first = if server.pending.is_empty() {
            rx.recv().map_err(|_| RecvTimeoutError::Disconnected)
        } else {
            rx.recv_timeout(DEBOUNCE)
        };
        let first = match first {
            Ok(frame) => frame,
            Err(RecvTimeoutError::Timeout) => {
                for m in server.check_pending() {
                    transport::write(output, m)?;
                }
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let mut batch = vec![first];
        batch.extend(std::iter::from_fn(|| rx.try_recv().ok()).take(READ_AHEAD));
        let mut messages = Vec::new();
        let mut ended = false;
        for frame in batch {
            match frame? {
                Some(transport::Frame::Bad(response)) => transport::write(output, response.into())?,
                Some(transport::Frame::Message(m)) => messages.push(m),
                None => ended = true,
            }
        }
        let (out, exit) = server.batch(messages);
        for m in out {
            transport::write(output, m)?;
        }
        if let Some(status) = exit {
            return Ok(status);
        }
        if ended {
            break;
        }
    }
    Ok(1)
}

impl Server {
    fn new() -> Self {
        Server {
            state: State::Uninitialized,
            docs: HashMap::new(),
            pending: HashMap::new(),
            cancelled: HashSet::new(),
        }
    }

    /// Handles the messages received together: what to send back, and the
    /// exit status when one of them is `exit`. Changed documents are checked
    /// when a request needs them, or by [`serve`] once changes pause.
    fn batch(&mut self, messages: Vec<Message>) -> (Vec<Message>, Option<u8>) {
        self.note_cancellations(&messages);
        let mut out = Vec::new();
        for message in messages {
            if let Message::Notification(n) = &message {
                if n.method == note::Exit::METHOD {
                    let status = if self.state == State::ShutDown { 0 } else { 1 };
                    return (out, Some(status));
                }
            }
            out.extend(self.handle_guarded(message));
        }
        (out, None)
    }

    /// Handles one message; a panic becomes an `InternalError` response.
    fn handle_guarded(&mut self, message: Message) -> Vec<Message> {
        let id = match &message {
            Message::Request(r) => Some(r.id.clone()),
            _ => None,
        };
        let handled =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.handle(message)));
        match (handled, id) {
            (Ok(out), _) => out,
            (Err(_), Some(id)) => vec![error(
                id,
                ErrorCode::InternalError,
                "internal error (a bug: please report it)".into(),
            )],
            (Err(_), None) => Vec::new(),
        }
    }

    fn handle(&mut self, message: Message) -> Vec<Message> {
        match message {
            // `initialize` and `shutdown` change the server's state: always done.
            Message::Request(r)
                if ![req::Initialize::METHOD, req::Shutdown::METHOD]
                    .contains(&r.method.as_str())
                    && self.cancelled.remove(&r.id) =>
            {
                vec![error(
                    r.id,
                    ErrorCode::RequestCanceled,
                    "cancelled by the client".into(),
                )]
            }
            Message::Request(r) => {
                // Answers reflect every change sent before the request.
                let mut out = self.check_pending();
                out.push(self.request(r));
                out
            }
            Message::Notification(n) => self.notification(n),
            Message::Response(_) => Vec::new(),
        }
    }

    fn request(&mut self, r: Request) -> Message {
        let result = match (self.state, r.method.as_str()) {
            (State::Uninitialized, req::Initialize::METHOD) => {
                self.state = State::Running;
                Ok(serde_json::to_value(initialize_result()).expect("serializes"))
            }
            (State::Uninitialized, _) => Err((
                ErrorCode::ServerNotInitialized,
                format!(
                    "`{}` before `initialize`: send `initialize` first",
                    r.method
                ),
            )),
            (State::ShutDown, _) => Err((
                ErrorCode::InvalidRequest,
                format!(
                    "`{}` after `shutdown`: only `exit` is accepted now",
                    r.method
                ),
            )),
            (State::Running, req::Initialize::METHOD) => Err((
                ErrorCode::InvalidRequest,
                "the server is already initialized".into(),
            )),
            (State::Running, req::Shutdown::METHOD) => {
                self.state = State::ShutDown;
                Ok(Value::Null)
            }
            (State::Running, _) => self.dispatch(&r.method, r.params),
        };
        match result {
            Ok(v) => Response::new_ok(r.id, v).into(),
            Err((code, message)) => error(r.id, code, message),
        }
    }

    fn dispatch(&self, method: &str, params: Value) -> Result<Value, Failure> {
        match method {
            req::HoverRequest::METHOD => {
                let p: HoverParams = parse(params)?;
                let (doc, at) = self.at(&p.text_document_position_params)?;
                json(features::hover(doc, at))
            }
            req::Completion::METHOD => {
                let p: CompletionParams = parse(params)?;
                let (doc, at) = self.at(&p.text_document_position)?;
                json(CompletionResponse::Array(complete::complete(doc, at)))
            }
            req::GotoDefinition::METHOD => {
                let p: GotoDefinitionParams = parse(params)?;
                let (doc, at) = self.at(&p.text_document_position_params)?;
                json(features::definition(doc, at).map(GotoDefinitionResponse::Scalar))
            }
            req::References::METHOD => {
                let p: ReferenceParams = parse(params)?;
                let (doc, at) = self.at(&p.text_document_position)?;
                json(features::references(doc, at, p.context.include_declaration))
            }
            req::DocumentSymbolRequest::METHOD => {
                let p: DocumentSymbolParams = parse(params)?;
                let doc = self.doc(&p.text_document.uri)?;
                json(DocumentSymbolResponse::Nested(features::symbols(doc)))
            }
            req::Formatting::METHOD => {
                let p: DocumentFormattingParams = parse(params)?;
                let doc = self.doc(&p.text_document.uri)?;
                let edits = features::formatting(doc).map_err(|m| (ErrorCode::RequestFailed, m))?;
                json(edits)
            }
            req::CodeActionRequest::METHOD => {
                let p: CodeActionParams = parse(params)?;
                let doc = self.doc(&p.text_document.uri)?;
                json(features::code_actions(doc, p.range))
            }
            req::PrepareRenameRequest::METHOD => {
                let p: TextDocumentPositionParams = parse(params)?;
                let (doc, at) = self.at(&p)?;
                json(rename::prepare(doc, at))
            }
            req::Rename::METHOD => {
                let p: RenameParams = parse(params)?;
                let (doc, at) = self.at(&p.text_document_position)?;
                let edit = rename::rename(doc, at, &p.new_name)
                    .map_err(|m| (ErrorCode::RequestFailed, format!("cannot rename: {m}")))?;
                json(edit)
            }
            req::InlayHintRequest::METHOD => {
                let p: InlayHintParams = parse(params)?;
                let doc = self.doc(&p.text_document.uri)?;
                json(hints::inlay_hints(doc, p.range))
            }
            req::SignatureHelpRequest::METHOD => {
                let p: SignatureHelpParams = parse(params)?;
                let (doc, at) = self.at(&p.text_document_position_params)?;
                json(hints::signature_help(doc, at))
            }
            req::SemanticTokensFullRequest::METHOD => {
                let p: SemanticTokensParams = parse(params)?;
                let doc = self.doc(&p.text_document.uri)?;
                json(SemanticTokensResult::Tokens(tokens::tokens(doc)))
            }
            _ => Err((
                ErrorCode::MethodNotFound,
                format!("unknown method `{method}`"),
            )),
        }
    }

    fn doc(&self, uri: &Url) -> Result<&Document, Failure> {
        self.docs.get(uri).ok_or_else(|| {
            (
                ErrorCode::InvalidParams,
                format!("`{uri}` is not open (send textDocument/didOpen first)"),
            )
        })
    }

    /// The document and byte offset a position names.
    fn at(&self, p: &TextDocumentPositionParams) -> Result<(&Document, usize), Failure> {
        let doc = self.doc(&p.text_document.uri)?;
        let at = doc
            .lines
            .offset(doc.text(), p.position)
            .map_err(|e| (ErrorCode::InvalidParams, e.to_string()))?;
        Ok((doc, at))
    }

    /// Records the ids of `$/cancelRequest`s among `messages`.
    fn note_cancellations(&mut self, messages: &[Message]) {
        for m in messages {
            let Message::Notification(n) = m else {
                continue;
            };
            if n.method != note::Cancel::METHOD {
                continue;
            }
            let id = n.params.get("id").and_then(transport::id_of);
            if self.cancelled.len() >= READ_AHEAD * 16 {
                // Ids of requests answered before their cancellation came.
                self.cancelled.clear();
            }
            self.cancelled.extend(id);
        }
    }

    /// Checks the documents changed since the last check; their diagnostics.
    fn check_pending(&mut self) -> Vec<Message> {
        let mut out = Vec::new();
        for (uri, (version, text)) in std::mem::take(&mut self.pending) {
            let checked = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                Document::new(uri.clone(), version, text)
            }));
            match checked {
                Ok(doc) => {
                    out.push(publish(uri.clone(), doc.published(), Some(doc.version)));
                    self.docs.insert(uri, doc);
                }
                Err(_) => {
                    self.docs.remove(&uri);
                    out.push(log_error(format!(
                        "internal error checking `{uri}` (a bug: please report it)"
                    )));
                }
            }
        }
        out
    }

    fn notification(&mut self, n: Notification) -> Vec<Message> {
        if self.state != State::Running {
            return Vec::new();
        }
        match n.method.as_str() {
            note::DidOpenTextDocument::METHOD => {
                match parse::<DidOpenTextDocumentParams>(n.params) {
                    Ok(p) => {
                        // Checked at once: an opened file shows its diagnostics now.
                        let d = p.text_document;
                        self.pending.insert(d.uri, (d.version, d.text));
                        self.check_pending()
                    }
                    Err((_, why)) => {
                        vec![log_error(format!("textDocument/didOpen ignored: {why}"))]
                    }
                }
            }
            note::DidChangeTextDocument::METHOD => self.did_change(n.params),
            note::DidCloseTextDocument::METHOD => {
                match parse::<DidCloseTextDocumentParams>(n.params) {
                    Ok(p) => {
                        let uri = p.text_document.uri;
                        self.pending.remove(&uri);
                        self.docs.remove(&uri);
                        // Clear what the editor shows for a closed file.
                        vec![publish(uri, Vec::new(), None)]
                    }
                    Err((_, why)) => {
                        vec![log_error(format!("textDocument/didClose ignored: {why}"))]
                    }
                }
            }
            _ => Vec::new(),
        }
    }

    /// A `didChange` under full sync (what the server advertises): the last
    /// change's text replaces the document. A change the server cannot
    /// apply exactly (a range, a `text` that is no string, a document not
    /// open) is refused with a logged error, never half applied.
    fn did_change(&mut self, params: Value) -> Vec<Message> {
        let refuse = |why: String| {
            vec![log_error(format!(
                "textDocument/didChange refused ({why}); the server keeps the previous text: \
                 send the whole text (the server advertises full sync)"
            ))]
        };
        let p = match parse::<DidChangeTextDocumentParams>(params) {
            Ok(p) => p,
            Err((_, why)) => return refuse(why),
        };
        let uri = p.text_document.uri;
        if !self.docs.contains_key(&uri) && !self.pending.contains_key(&uri) {
            return refuse(format!("`{uri}` is not open"));
        }
        if p.content_changes.iter().any(|c| c.range.is_some()) {
            return refuse("a ranged change".into());
        }
        let Some(last) = p.content_changes.into_iter().last() else {
            return Vec::new();
        };
        self.pending
            .insert(uri, (p.text_document.version, last.text));
        Vec::new()
    }
}

/// A `window/logMessage` error: what the editor's server log shows.
fn log_error(message: String) -> Message {
    let params = LogMessageParams {
        typ: MessageType::ERROR,
        message,
    };
    Notification::new(note::LogMessage::METHOD.into(), params).into()
}

fn publish(uri: Url, diagnostics: Vec<Diagnostic>, version: Option<i32>) -> Message {
    let params = PublishDiagnosticsParams {
        uri,
        diagnostics,
        version,
    };
    Notification::new(note::PublishDiagnostics::METHOD.into(), params).into()
}

fn initialize_result() -> InitializeResult {
    InitializeResult {
        capabilities: ServerCapabilities {
            position_encoding: Some(PositionEncodingKind::UTF16),
            text_document_sync: Some(TextDocumentSyncCapability::Kind(TextDocumentSyncKind::FULL)),
            hover_provider: Some(HoverProviderCapability::Simple(true)),
            completion_provider: Some(CompletionOptions {
                trigger_characters: Some(vec!["{".into(), ",".into()]),
                ..CompletionOptions::default()
            }),
            definition_provider: Some(OneOf::Left(true)),
            references_provider: Some(OneOf::Left(true)),
            document_symbol_provider: Some(OneOf::Left(true)),
            document_formatting_provider: Some(OneOf::Left(true)),
            code_action_provider: Some(CodeActionProviderCapability::Simple(true)),
            rename_provider: Some(OneOf::Right(RenameOptions {
                prepare_provider: Some(true),
                work_done_progress_options: WorkDoneProgressOptions::default(),
            })),
            inlay_hint_provider: Some(OneOf::Left(true)),
            signature_help_provider: Some(SignatureHelpOptions {
                trigger_characters: Some(vec!["(".into(), ",".into()]),
                ..SignatureHelpOptions::default()
            }),
            semantic_tokens_provider: Some(
                SemanticTokensOptions {
                    legend: tokens::legend(),
                    full: Some(SemanticTokensFullOptions::Bool(true)),
                    ..SemanticTokensOptions::default()
                }
                .into(),
            ),
            ..ServerCapabilities::default()
        },
        server_info: Some(ServerInfo {
            name: "qsd".into(),
            version: Some(env!("CARGO_PKG_VERSION").into()),
        }),
    }
}

fn parse<P: serde::de::DeserializeOwned>(params: Value) -> Result<P, Failure> {
    serde_json::from_value(params)
        .map_err(|e| (ErrorCode::InvalidParams, format!("invalid parameters: {e}")))
}

fn json(v: impl serde::Serialize) -> Result<Value, Failure> {
    serde_json::to_value(v).map_err(|e| (ErrorCode::InternalError, e.to_string()))
}

fn error(id: RequestId, code: ErrorCode, message: String) -> Message {
    Response::new_err(id, code as i32, message).into()
}

#[cfg(test)]
mod tests;
