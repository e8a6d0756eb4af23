//! Semantic tokens: comments, numbers and keywords from the text; names by
//! what the checker resolved them to (a stream, a `const`, a `let`, a BD, a
//! family index); calls and discrete values from their place.

use super::document::Document;
use super::rename::KEYWORDS;
use crate::diag::Span;
use crate::lang::check::DefKind;
use lsp_types::{
    SemanticToken, SemanticTokenModifier, SemanticTokenType, SemanticTokens, SemanticTokensLegend,
};

/// The token types, in the order of [`legend`].
const TYPES: [SemanticTokenType; 8] = [
    SemanticTokenType::KEYWORD,
    SemanticTokenType::COMMENT,
    SemanticTokenType::NUMBER,
    SemanticTokenType::PARAMETER, // a stream
    SemanticTokenType::VARIABLE,  // a let, a const (read-only), a family index
    SemanticTokenType::PROPERTY,  // a BD
    SemanticTokenType::FUNCTION,
    SemanticTokenType::ENUM_MEMBER, // a discrete value
];
const READONLY: u32 = 1;

pub fn legend() -> SemanticTokensLegend {
    SemanticTokensLegend {
        token_types: TYPES.to_vec(),
        token_modifiers: vec![SemanticTokenModifier::READONLY],
    }
}

fn kind_of(t: &SemanticTokenType) -> u32 {
    TYPES.iter().position(|x| x == t).unwrap_or(0) as u32
}

pub fn tokens(doc: &Document) -> SemanticTokens {
    let text = doc.text();
    let ix = &doc.checked.index;
    let name_kind = |span: Span| {
        let def = ix.def_at(span.start)?;
        Some(match ix.defs[def].kind {
            DefKind::Stream => (SemanticTokenType::PARAMETER, 0),
            DefKind::Const => (SemanticTokenType::VARIABLE, READONLY),
            DefKind::Let | DefKind::FamilyIndex => (SemanticTokenType::VARIABLE, 0),
            DefKind::Bd => (SemanticTokenType::PROPERTY, 0),
        })
    };
    let mut out = Vec::new();
    // A discrete value comes after `has`, `==`, `!=` and inside the braces
    // of `in { }` and `discrete { }`.
    let (mut previous, mut in_set) = ("", false);
    for (span, lexeme) in lex(text) {
        let lexed = &text[span.start..span.end];
        let token = match lexeme {
            Lexeme::Comment => Some((SemanticTokenType::COMMENT, 0)),
            Lexeme::Number => Some((SemanticTokenType::NUMBER, 0)),
            Lexeme::Word if KEYWORDS.contains(&lexed) => Some((SemanticTokenType::KEYWORD, 0)),
            Lexeme::Word => name_kind(span).or_else(|| {
                if text[span.end..].trim_start().starts_with('(') {
                    Some((SemanticTokenType::FUNCTION, 0))
                } else if in_set || matches!(previous, "has" | "==" | "!=") {
                    Some((SemanticTokenType::ENUM_MEMBER, 0))
                } else {
                    None
                }
            }),
            Lexeme::Punct => {
                if lexed == "{" {
                    in_set = matches!(previous, "in" | "discrete");
                } else if lexed == "}" {
                    in_set = false;
                }
                None
            }
        };
        previous = match (previous, lexed) {
            ("=" | "!", "=") => {
                if previous == "=" {
                    "=="
                } else {
                    "!="
                }
            }
            _ => lexed,
        };
        if let Some((t, modifiers)) = token {
            out.push((span, kind_of(&t), modifiers));
        }
    }
    encode(doc, &out)
}

/// Relative positions, as the protocol encodes tokens (UTF-16 lengths).
fn encode(doc: &Document, tokens: &[(Span, u32, u32)]) -> SemanticTokens {
    let text = doc.text();
    let mut data = Vec::with_capacity(tokens.len());
    let (mut line, mut start) = (0, 0);
    for &(span, token_type, modifiers) in tokens {
        let at = doc.lines.position(text, span.start);
        let length = text[span.start..span.end].encode_utf16().count() as u32;
        let delta_line = at.line - line;
        let delta_start = if delta_line == 0 {
            at.character - start
        } else {
            at.character
        };
        data.push(SemanticToken {
            delta_line,
            delta_start,
            length,
            token_type,
            token_modifiers_bitset: modifiers,
        });
        (line, start) = (at.line, at.character);
    }
    SemanticTokens {
        result_id: None,
        data,
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Lexeme {
    Comment,
    Number,
    Word,
    Punct,
}

/// The text's comments, numbers, words and punctuation, in order.
fn lex(text: &str) -> Vec<(Span, Lexeme)> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    let word = |b: u8| b.is_ascii_alphanumeric() || b == b'_';
    while i < bytes.len() {
        let start = i;
        let b = bytes[i];
        let lexeme = if b == b'#' {
            while i < bytes.len() && bytes[i] != b'\n' && bytes[i] != b'\r' {
                i += 1;
            }
            Lexeme::Comment
        } else if b.is_ascii_digit() {
            while i < bytes.len()
                && (bytes[i].is_ascii_alphanumeric()
                    || (bytes[i] == b'.' && bytes.get(i + 1) != Some(&b'.')))
            {
                i += 1;
            }
            Lexeme::Number
        } else if word(b) {
            while i < bytes.len() && word(bytes[i]) {
                i += 1;
            }
            Lexeme::Word
        } else {
            // One character (whole, for text that is not ASCII).
            i += text[i..].chars().next().map_or(1, char::len_utf8);
            if b.is_ascii_whitespace() {
                continue;
            }
            Lexeme::Punct
        };
        out.push((Span::new(start, i), lexeme));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_classified_and_encoded_relative() {
        let text = "env atari # \u{1f600}\nconst k = 2\nlet f = count(action has FIRE)\nbd a = k * f / len\nbd b = count(action in { UP, DOWN }) / len\n";
        let doc = crate::lsp::document::test_doc(text);
        let t = tokens(&doc);
        let mut line = 0;
        let mut col = 0;
        let mut got = Vec::new();
        for tok in &t.data {
            if tok.delta_line > 0 {
                col = 0;
            }
            line += tok.delta_line;
            col += tok.delta_start;
            got.push(format!(
                "{line}:{col}+{} {}{}",
                tok.length,
                TYPES[tok.token_type as usize].as_str(),
                if tok.token_modifiers_bitset == READONLY {
                    "/ro"
                } else {
                    ""
                }
            ));
        }
        let want = [
            "0:0+3 keyword",
            "0:10+4 comment",
            "1:0+5 keyword",
            "1:6+1 variable/ro",
            "1:10+1 number",
            "2:0+3 keyword",
            "2:4+1 variable",
            "2:8+5 function",
            "2:14+6 parameter",
            "2:21+3 keyword",
            "2:25+4 enumMember",
            "3:0+2 keyword",
            "3:3+1 property",
            "3:7+1 variable/ro",
            "3:11+1 variable",
            "4:0+2 keyword",
            "4:3+1 property",
            "4:7+5 function",
            "4:13+6 parameter",
            "4:20+2 keyword",
            "4:25+2 enumMember",
            "4:29+4 enumMember",
        ];
        assert_eq!(got, want);
    }
}
