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
        // Searched anywhere in the line: after a frame whose length could not
        // be read (`-5`), its body runs into the next header line, and the
        // next message is still found.
        let at = text.to_ascii_lowercase().find("content-length");
        if let Some((_, value)) = at.and_then(|at| text[at..].split_once(':')) {
            len = Some(
                value
                    .trim()
                    .parse()
                    .map_err(|_| format!("bad Content-Length `{}`", value.trim())),
            );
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
    let mut value = value;
    let id = match value.get_mut("id").map(carried_id) {
        Some(Err(why)) => {
            return Frame::Bad(Response::new_err(
                null_id(),
                ErrorCode::InvalidRequest as i32,
                why,
            ))
        }
        Some(Ok(id)) => id,
        None => null_id(),
    };
    // serde reads a struct from an array too: only an object is a message.
    let message = match value {
        serde_json::Value::Object(_) => serde_json::from_value::<Message>(value),
        _ => Err(serde::de::Error::custom("the body is not a JSON object")),
    };
    match message {
        Ok(m) => Frame::Message(m),
        Err(e) => Frame::Bad(Response::new_err(
            id,
            ErrorCode::InvalidRequest as i32,
            format!("not a JSON-RPC request, notification or response: {e}"),
        )),
    }
}

/// Rewrites a message's id into the form `RequestId` holds (an `i32` or a
/// string) and returns it: JSON-RPC allows any number, a string or null, and
/// `lsp_server` reads only `i32`s (a request with id 2^31 would be read as a
/// notification). Other numbers, null and strings that could be taken for
/// the marked ones travel as marked strings, written back as they came by
/// [`write`].
fn carried_id(id: &mut serde_json::Value) -> Result<RequestId, String> {
    use serde_json::Value;
    let carried = match &*id {
        Value::Number(n) => match n.as_i64().and_then(|n| i32::try_from(n).ok()) {
            Some(n) => return Ok(RequestId::from(n)),
            None => format!("{MARK}n{n}"),
        },
        Value::String(s) if !s.starts_with(MARK) => return Ok(RequestId::from(s.clone())),
        Value::String(s) => format!("{MARK}s{s}"),
        Value::Null => NULL_ID.to_string(),
        other => {
            return Err(format!(
                "the id must be a number, a string or null, not `{other}`"
            ))
        }
    };
    *id = Value::String(carried.clone());
    Ok(RequestId::from(carried))
}

/// The id a message's `id` value names, as [`read`] gives it (for
/// `$/cancelRequest`, whose parameter names a request's id).
pub fn id_of(id: &serde_json::Value) -> Option<RequestId> {
    carried_id(&mut id.clone()).ok()
}

/// The JSON an id carried by [`carried_id`] came as.
fn original_id(id: &str) -> Option<serde_json::Value> {
    let rest = id.strip_prefix(MARK)?;
    Some(if id == NULL_ID {
        serde_json::Value::Null
    } else if let Some(n) = rest.strip_prefix('n') {
        serde_json::from_str(n).ok()?
    } else {
        serde_json::Value::String(rest.strip_prefix('s')?.to_string())
    })
}

fn parse_error(message: String) -> Response {
    Response::new_err(null_id(), ErrorCode::ParseError as i32, message)
}

/// JSON-RPC answers a message whose id cannot be read with id `null`.
fn null_id() -> RequestId {
    RequestId::from(NULL_ID.to_string())
}

/// Starts the ids [`carried_id`] marks (no client id starts so: one that
/// does is marked too).
const MARK: char = '\u{0}';
const NULL_ID: &str = "\u{0}null";

/// Writes a message, a carried id as it came.
pub fn write(w: &mut impl io::Write, m: Message) -> io::Result<()> {
    let original = match &m {
        Message::Response(r) => serde_json::to_value(&r.id)
            .ok()
            .and_then(|v| v.as_str().and_then(original_id)),
        _ => None,
    };
    let Some(id) = original else {
        return m.write(w);
    };
    let mut body = serde_json::to_value(&m)?;
    body["id"] = id;
    body["jsonrpc"] = "2.0".into();
    let body = body.to_string();
    write!(w, "Content-Length: {}\r\n\r\n{body}", body.len())?;
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(input: &[u8]) -> Vec<Frame> {
        let mut r = input;
        std::iter::from_fn(|| read(&mut r).expect("reads")).collect()
    }

    fn framed(body: &str) -> String {
        format!("Content-Length: {}\r\n\r\n{body}", body.len())
    }

    #[test]
    fn ids_of_any_json_rpc_form_are_requests_and_come_back_as_sent() {
        for id in [
            "2147483648",
            "1099511627776",
            "-3000000000",
            "1.5",
            "null",
            "\"\\u0000x\"",
        ] {
            let body = format!(r#"{{"jsonrpc":"2.0","id":{id},"method":"exit"}}"#);
            let [Frame::Message(Message::Request(r))] = &frames(framed(&body).as_bytes())[..]
            else {
                panic!("{body} is a request")
            };
            let mut out = Vec::new();
            write(&mut out, Response::new_ok(r.id.clone(), 1).into()).expect("writes");
            let out = String::from_utf8(out).expect("UTF-8");
            let (_, reply) = out.split_once("\r\n\r\n").expect("a frame");
            let reply: serde_json::Value = serde_json::from_str(reply).expect("JSON");
            let sent: serde_json::Value = serde_json::from_str(id).expect("JSON");
            assert_eq!(reply["id"], sent, "{out}");
        }
        let bad = framed(r#"{"jsonrpc":"2.0","id":true,"method":"exit"}"#);
        assert!(matches!(&frames(bad.as_bytes())[..], [Frame::Bad(_)]));
    }

    #[test]
    fn a_bad_content_length_loses_no_later_message() {
        let ok = framed(r#"{"jsonrpc":"2.0","id":7,"method":"x"}"#);
        for bad in ["-5", "abc", "99999999999999999999999"] {
            let input = format!("Content-Length: {bad}\r\n\r\n{{\"id\":1}}{ok}");
            let got = frames(input.as_bytes());
            assert!(matches!(got[0], Frame::Bad(_)), "{bad}");
            assert!(
                matches!(got.last(), Some(Frame::Message(Message::Request(r))) if r.id == 7.into()),
                "{bad}: {got:?}"
            );
        }
    }
}
