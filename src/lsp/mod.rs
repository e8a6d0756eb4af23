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
pub mod position;
pub mod transport;

use document::Document;
use lsp_server::{ErrorCode, Message, Notification, Request, RequestId, Response};
use lsp_types::notification::{self as note, Notification as _};
use lsp_types::request::{self as req, Request as _};
use lsp_types::*;
use serde_json::Value;
use std::collections::HashMap;
use std::io::{self, BufRead, Write};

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
}

/// Serves one client until `exit` or the end of the input. Returns the exit
/// status the protocol asks for: 0 after `shutdown`, 1 otherwise.
pub fn serve(input: &mut impl BufRead, output: &mut impl Write) -> io::Result<u8> {
    let mut server = Server {
        state: State::Uninitialized,
        docs: HashMap::new(),
    };
    while let Some(frame) = transport::read(input)? {
        let message = match frame {
            transport::Frame::Bad(response) => {
                transport::write(output, response.into())?;
                continue;
            }
            transport::Frame::Message(m) => m,
        };
        if let Message::Notification(n) = &message {
            if n.method == note::Exit::METHOD {
                return Ok(if server.state == State::ShutDown {
                    0
                } else {
                    1
                });
            }
        }
        for out in server.handle_guarded(message) {
            transport::write(output, out)?;
        }
    }
    Ok(1)
}

impl Server {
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
            Message::Request(r) => vec![self.request(r)],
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

    fn notification(&mut self, n: Notification) -> Vec<Message> {
        if self.state != State::Running {
            return Vec::new();
        }
        let uri = match n.method.as_str() {
            note::DidOpenTextDocument::METHOD => {
                let Ok(p) = parse::<DidOpenTextDocumentParams>(n.params) else {
                    return Vec::new();
                };
                let d = p.text_document;
                let previous = self.docs.remove(&d.uri).and_then(|d| d.schema);
                self.docs.insert(
                    d.uri.clone(),
                    Document::new(d.uri.clone(), d.version, d.text, previous),
                );
                d.uri
            }
            note::DidChangeTextDocument::METHOD => {
                let Ok(p) = parse::<DidChangeTextDocumentParams>(n.params) else {
                    return Vec::new();
                };
                let Some(doc) = self.docs.remove(&p.text_document.uri) else {
                    return Vec::new();
                };
                let text = apply_changes(&doc, p.content_changes);
                let uri = p.text_document.uri;
                self.docs.insert(
                    uri.clone(),
                    Document::new(uri.clone(), p.text_document.version, text, doc.schema),
                );
                uri
            }
            note::DidCloseTextDocument::METHOD => {
                if let Ok(p) = parse::<DidCloseTextDocumentParams>(n.params) {
                    self.docs.remove(&p.text_document.uri);
                    // Clear what the editor shows for a closed file.
                    return vec![publish(p.text_document.uri, Vec::new(), None)];
                }
                return Vec::new();
            }
            _ => return Vec::new(),
        };
        let doc = &self.docs[&uri];
        vec![publish(uri.clone(), doc.diagnostics(), Some(doc.version))]
    }
}

/// The text after a `didChange`: whole replacements, or ranged edits applied in order.
fn apply_changes(doc: &Document, changes: Vec<TextDocumentContentChangeEvent>) -> String {
    let mut text = doc.text().to_string();
    for c in changes {
        match c.range {
            None => text = c.text,
            Some(r) => {
                let lines = position::LineIndex::new(&text);
                let start = lines.offset(&text, r.start).unwrap_or(text.len());
                let end = lines.offset(&text, r.end).unwrap_or(text.len()).max(start);
                text.replace_range(start..end, &c.text);
            }
        }
    }
    text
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
                trigger_characters: Some(vec![" ".into(), "{".into(), ",".into()]),
                ..CompletionOptions::default()
            }),
            definition_provider: Some(OneOf::Left(true)),
            references_provider: Some(OneOf::Left(true)),
            document_symbol_provider: Some(OneOf::Left(true)),
            document_formatting_provider: Some(OneOf::Left(true)),
            code_action_provider: Some(CodeActionProviderCapability::Simple(true)),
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
