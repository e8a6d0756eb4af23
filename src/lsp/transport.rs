//! JSON-RPC framing over a byte stream (`Content-Length` headers), on
//! `lsp_server::Message`.
//!
//! lsp-server's own reader gives up on the first malformed frame; an editor
//! sending one bad message (invalid UTF-8, broken JSON, a body that is not a
//! request) would end the session. This reader answers such a frame with the
//! JSON-RPC error it calls for and goes on with the next one.

use lsp_server::{ErrorCode, Message, RequestId, Response};
use std::io::{self, BufRead, Read};

/// The largest message body read (a 10 MB document sent whole fits easily).
pub const MAX_BODY: usize = 256 << 20;

/// What one frame of the stream held.
#[derive(Debug)]
pub enum Frame {
    Message(Message),
    /// A frame that is not a message: the error response to send back.
    Bad(Response),
}

/// Reads the next frame; `Ok(None)` at the end of the stream.
pub fn read(r: &mut impl BufRead) -> io::Result<Option<Frame>> {
    let Some(len) = header(r)? else {
        return Ok(None);
    };
    let len = match len {
        Ok(n) => n,
        Err(why) => return Ok(Some(Frame::Bad(parse_error(why)))),
    };
    if len > MAX_BODY {
        // Skip the body without keeping it, then refuse it.
        io::copy(&mut r.take(len as u64), &mut io::sink())?;
        return Ok(Some(Frame::Bad(parse_error(format!(
            "message body of {len} bytes is over the limit of {MAX_BODY}"
        )))));
    }
    let mut body = vec![0; len];
    r.read_exact(&mut body)?;
    Ok(Some(decode(&body)))
}

/// Reads a header block. The inner result is the body length, or why the
/// block has none (the frame is then answered with a parse error).
fn header(r: &mut impl BufRead) -> io::Result<Option<Result<usize, String>>> {
    let mut len: Option<Result<usize, String>> = None;
    let mut line = Vec::new();
    let mut any = false;
    loop {
        line.clear();
        if r.read_until(b'\n', &mut line)? == 0 {
            return Ok(if any {
                Some(Err("the stream ended inside a header".into()))
            } else {
                None
            });
        }
        any = true;
        let text = String::from_utf8_lossy(&line);
        let text = text.trim_end_matches(['\r', '\n']);
        if text.is_empty() {
            return Ok(Some(
                len.unwrap_or_else(|| Err("a header without Content-Length".into())),
            ));
        }
        if let Some((name, value)) = text.split_once(':') {
            if name.trim().eq_ignore_ascii_case("content-length") {
                len = Some(
                    value
                        .trim()
                        .parse()
                        .map_err(|_| format!("bad Content-Length `{}`", value.trim())),
                );
            }
        }
    }
}

fn decode(body: &[u8]) -> Frame {
    let text = match std::str::from_utf8(body) {
        Ok(t) => t,
        Err(e) => {
            return Frame::Bad(parse_error(format!(
                "the message is not UTF-8 (at byte {})",
                e.valid_up_to()
            )))
        }
    };
    let value: serde_json::Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => return Frame::Bad(parse_error(format!("the message is not JSON: {e}"))),
    };
    let id = request_id(&value);
    match serde_json::from_value::<Message>(value) {
        Ok(m) => Frame::Message(m),
        Err(e) => Frame::Bad(Response::new_err(
            id,
            ErrorCode::InvalidRequest as i32,
            format!("not a JSON-RPC request, notification or response: {e}"),
        )),
    }
}

/// The body's id when it has one a response can carry, else the null id.
fn request_id(v: &serde_json::Value) -> RequestId {
    match v.get("id") {
        Some(serde_json::Value::Number(n))
            if n.as_i64().is_some_and(|n| i32::try_from(n).is_ok()) =>
        {
            RequestId::from(n.as_i64().unwrap_or_default() as i32)
        }
        Some(serde_json::Value::String(s)) => RequestId::from(s.clone()),
        _ => null_id(),
    }
}

fn parse_error(message: String) -> Response {
    Response::new_err(null_id(), ErrorCode::ParseError as i32, message)
}

/// JSON-RPC answers a message whose id cannot be read with id `null`.
/// `RequestId` has no null, so the frame is written by [`write_bad`].
fn null_id() -> RequestId {
    RequestId::from(NULL_ID.to_string())
}

const NULL_ID: &str = "\u{0}null";

/// Writes a message.
pub fn write(w: &mut impl io::Write, m: Message) -> io::Result<()> {
    match m {
        Message::Response(r) if r.id == null_id() => write_null_id(w, &r),
        m => m.write(w),
    }
}

fn write_null_id(w: &mut impl io::Write, r: &Response) -> io::Result<()> {
    let error = r
        .error
        .as_ref()
        .map(|e| serde_json::json!({"code": e.code, "message": e.message}));
    let body = serde_json::json!({"jsonrpc": "2.0", "id": null, "error": error}).to_string();
    write!(w, "Content-Length: {}\r\n\r\n{body}", body.len())?;
    w.flush()
}
