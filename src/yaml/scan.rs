//! A cheap, linear pre-scan of YAML text before serde_yaml parses it.
//!
//! serde_yaml refuses nesting past 128 levels, but only after libyaml has
//! built the whole event stream, which is quadratic in the depth (40,000
//! nested `[` took 11 s); it reports a second document and a runaway alias
//! expansion without a location. The scan finds all three in one pass and
//! says where: the first point nested deeper than the limit, the start of a
//! second document, the first alias.
//!
//! It is not a YAML parser. It tracks flow brackets (outside quotes and
//! comments), block indentation and compact `- ` entries, which is all that
//! nests, and skips block scalars. It may overcount by a level where a
//! sequence sits at its key's indentation, which the generous limit absorbs.

/// What the scan found, as byte offsets into the text.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Scan {
    /// The first byte nested deeper than the limit.
    pub too_deep: Option<usize>,
    /// The start of a second document (`---` or content after `...`).
    pub second_document: Option<usize>,
    /// The first alias (`*name`).
    pub first_alias: Option<usize>,
}

/// The scanner's state across lines.
#[derive(Default)]
struct State {
    max_depth: usize,
    scan: Scan,
    /// Columns of the open block collections.
    indents: Vec<usize>,
    /// Open flow brackets.
    flow: usize,
    /// Inside a quoted scalar that continues on the next line.
    quote: Option<u8>,
    /// Inside a block scalar (`|`, `>`) under a line of this indentation.
    block_scalar: Option<usize>,
    /// A document has started (content or a `---` marker).
    started: bool,
    /// The document was closed with `...`.
    ended: bool,
}

/// Scans `src`; stops at the first too-deep point or second document.
pub fn scan(src: &str, max_depth: usize) -> Scan {
    let mut st = State {
        max_depth,
        ..State::default()
    };
    let mut offset = 0;
    for line in src.split_inclusive('\n') {
        let text = line.trim_end_matches(['\n', '\r']);
        st.line(text, offset);
        if st.scan.too_deep.is_some() || st.scan.second_document.is_some() {
            break;
        }
        offset += line.len();
    }
    st.scan
}

/// Whether a line starts with the document marker `m` (`---` or `...`):
/// the three characters, then the end of the line, a space or a tab.
fn marker(line: &str, m: &str) -> bool {
    line.strip_prefix(m)
        .is_some_and(|r| r.is_empty() || r.starts_with([' ', '\t']))
}

impl State {
    fn line(&mut self, text: &str, at: usize) {
        let indent = text.len() - text.trim_start_matches(' ').len();
        let rest = text[indent..].trim_end();
        if let Some(parent) = self.block_scalar {
            if rest.is_empty() || indent > parent {
                return;
            }
            self.block_scalar = None;
        }
        let mut from = indent;
        if self.quote.is_none() && self.flow == 0 {
            if rest.is_empty() || rest.starts_with('#') {
                return;
            }
            if indent == 0 && marker(rest, "---") {
                if self.started {
                    self.scan.second_document = Some(at);
                    return;
                }
                self.started = true;
                from = 3;
            } else if indent == 0 && marker(rest, "...") {
                self.ended = true;
                return;
            } else if indent == 0 && rest.starts_with('%') {
                return;
            } else if self.ended {
                self.scan.second_document = Some(at);
                return;
            }
            self.started = true;
            while self.indents.last().is_some_and(|&c| c >= indent) {
                self.indents.pop();
            }
            self.push(indent, at + indent);
        }
        self.tokens(text, from, at);
    }

    /// Opens a block collection at `column`; `pos` locates a too-deep error.
    fn push(&mut self, column: usize, pos: usize) {
        self.indents.push(column);
        self.check_depth(pos);
    }

    fn check_depth(&mut self, pos: usize) {
        if self.indents.len() + self.flow > self.max_depth && self.scan.too_deep.is_none() {
            self.scan.too_deep = Some(pos);
        }
    }

    /// Walks one line's bytes from `from`: quotes, comments, brackets,
    /// block entries, anchors, aliases and block scalar headers.
    fn tokens(&mut self, text: &str, from: usize, at: usize) {
        let b = text.as_bytes();
        let space = |i: usize| i >= b.len() || matches!(b[i], b' ' | b'\t');
        let (mut value_start, mut pending_entry) = (true, false);
        let mut i = from;
        while i < b.len() && self.scan.too_deep.is_none() {
            let c = b[i];
            if let Some(q) = self.quote {
                let escaped = (q == b'"' && c == b'\\')
                    || (c == q && q == b'\'' && b.get(i + 1) == Some(&b'\''));
                if escaped {
                    // `\x` in double quotes, `''` in single quotes: skip the pair.
                    i += 1;
                } else if c == q {
                    self.quote = None;
                }
                i += 1;
                continue;
            }
            if matches!(c, b' ' | b'\t') {
                i += 1;
                continue;
            }
            if pending_entry && self.flow == 0 {
                // The content after a `- ` on the same line nests inside it.
                self.push(i, at + i);
                pending_entry = false;
            }
            let starts = value_start || self.flow > 0;
            match c {
                b'#' if i == 0 || space(i - 1) => return,
                b'"' | b'\'' if starts => {
                    self.quote = Some(c);
                    value_start = false;
                }
                b'[' | b'{' if starts => {
                    self.flow += 1;
                    self.check_depth(at + i);
                    value_start = true;
                }
                b']' | b'}' if self.flow > 0 => self.flow -= 1,
                b',' if self.flow > 0 => value_start = true,
                b'-' | b'?' if self.flow == 0 && value_start && space(i + 1) => {
                    pending_entry = true;
                }
                b':' if space(i + 1) || self.flow > 0 => value_start = true,
                b'&' | b'!' if value_start => {
                    // An anchor or a tag: its name, then the value still starts.
                    while i + 1 < b.len() && !space(i + 1) {
                        i += 1;
                    }
                }
                b'*' if value_start => {
                    self.scan.first_alias.get_or_insert(at + i);
                    value_start = false;
                }
                b'|' | b'>' if self.flow == 0 && value_start => {
                    let indent = text.len() - text.trim_start_matches(' ').len();
                    self.block_scalar = Some(indent);
                    return;
                }
                _ => value_start = false,
            }
            i += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ordinary_configs_pass() {
        let src = "# a config\nenv: { id: cartpole, num_envs: 4 }\nbd: a.bd\n\
                   diversity:\n  measure: dpp\n  kernel: { kind: rbf, bandwidth: 1 }\n\
                   network:\n  hidden: [64, 64]\nname: \"a: [b\"\nnote: |\n  - - - [[[\n  {{{\n\
                   weights: { \"x[0]\": 1, 'y''[': 2 }\nlist:\n  - a\n  - - b\n    - c\n";
        assert_eq!(scan(src, 8), Scan::default());
        assert_eq!(scan("---\na: 1\n...\n", 8), Scan::default());
    }

    #[test]
    fn deep_flow_and_block_nesting_are_found_with_their_offset() {
        let flow = format!("a: {}1{}\n", "[".repeat(50), "]".repeat(50));
        assert_eq!(scan(&flow, 32).too_deep, Some(3 + 31));
        let block: String = (0..40)
            .map(|d| format!("{}k{d}:\n", " ".repeat(d)))
            .collect();
        let at = scan(&block, 32).too_deep.expect("too deep");
        assert!(block[at..].starts_with("k32:"), "{}", &block[at..at + 5]);
        let compact = format!("{}x\n", "- ".repeat(40));
        assert_eq!(scan(&compact, 32).too_deep, Some(64));
    }

    #[test]
    fn second_documents_and_aliases_are_found() {
        let two = "a: 1\n---\nb: 2\n";
        assert_eq!(scan(two, 8).second_document, Some(5));
        let after_end = "a: 1\n...\nb: 2\n";
        assert_eq!(scan(after_end, 8).second_document, Some(9));
        let tab = "a: 1\n---\tb: 2\n";
        assert_eq!(scan(tab, 8).second_document, Some(5));
        assert_eq!(scan("a: 1\n---x: 2\n....: 3\n", 8), Scan::default());
        let alias = "a: &x [1, 2]\nb: *x\n";
        assert_eq!(scan(alias, 8).first_alias, Some(16));
    }
}
