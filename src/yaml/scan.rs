//! A cheap, linear pre-scan of YAML text before serde_yaml parses it.
//!
//! serde_yaml refuses nesting past 128 levels, but only after libyaml has
//! built the whole event stream, which is quadratic in the depth (40,000
//! nested `[` took 11 s); it reports a second document and a runaway alias
//! expansion without a location, and only after replaying it (a 17 KB alias
//! bomb peaked at 505 MB). The scan finds all four in one pass and says
//! where: the first point nested deeper than the limit, the start of a
//! second document, the first alias, the alias whose expansion passes the
//! limit on alias-added nodes (counted in `anchors`).
//!
//! It is not a YAML parser. It tracks flow brackets (outside quotes and
//! comments), block indentation and compact `- ` entries, which is all that
//! nests, and skips block scalars. It may overcount by a level where a
//! sequence sits at its key's indentation, which the generous limit absorbs.

use super::anchors::{Close, Expansion};

/// What the scan found, as byte offsets into the text.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Scan {
    /// The first byte nested deeper than the limit.
    pub too_deep: Option<usize>,
    /// The start of a second document (`---` or content after `...`).
    pub second_document: Option<usize>,
    /// The first alias (`*name`).
    pub first_alias: Option<usize>,
    /// The alias at which the nodes added by aliases pass the limit.
    pub alias_expansion: Option<usize>,
}

/// The limits the scan enforces.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub max_depth: usize,
    pub max_alias_nodes: u64,
}

/// The scanner's state across lines.
struct State {
    limits: Limits,
    scan: Scan,
    aliases: Expansion,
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

/// Scans `src`; stops at the first too-deep point, second document or
/// alias past the expansion limit.
pub fn scan(src: &str, limits: Limits) -> Scan {
    let mut st = State {
        limits,
        scan: Scan::default(),
        aliases: Expansion::default(),
        indents: Vec::new(),
        flow: 0,
        quote: None,
        block_scalar: None,
        started: false,
        ended: false,
    };
    let mut offset = 0;
    for line in src.split_inclusive('\n') {
        let text = line.trim_end_matches(['\n', '\r']);
        st.line(text, offset);
        if st.stopped() {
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

/// Where the name after `&` or `*` at `start` ends: at a space or a flow
/// indicator, which YAML anchor names cannot contain.
fn name_end(b: &[u8], start: usize) -> usize {
    (start..b.len())
        .find(|&j| matches!(b[j], b' ' | b'\t' | b',' | b'[' | b']' | b'{' | b'}'))
        .unwrap_or(b.len())
}

/// The first byte of the node after an anchor's name at `j`, past spaces and
/// tags; `None` at the end of the line or a comment.
fn node_after(b: &[u8], mut j: usize) -> Option<u8> {
    loop {
        while j < b.len() && matches!(b[j], b' ' | b'\t') {
            j += 1;
        }
        match b.get(j) {
            Some(b'!') => {
                while j < b.len() && !matches!(b[j], b' ' | b'\t') {
                    j += 1;
                }
            }
            Some(b'#') | None => return None,
            Some(&c) => return Some(c),
        }
    }
}

impl State {
    fn stopped(&self) -> bool {
        self.scan.too_deep.is_some()
            || self.scan.second_document.is_some()
            || self.scan.alias_expansion.is_some()
    }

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
            let entry = rest == "-" || rest.starts_with("- ") || rest.starts_with("-\t");
            self.aliases.block_line(indent, entry);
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
        if self.indents.len() + self.flow > self.limits.max_depth && self.scan.too_deep.is_none() {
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
        while i < b.len() && !self.stopped() {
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
                    self.aliases.node();
                    value_start = false;
                }
                b'[' | b'{' if starts => {
                    self.flow += 1;
                    self.aliases.node();
                    self.check_depth(at + i);
                    value_start = true;
                }
                b']' | b'}' if self.flow > 0 => {
                    self.flow -= 1;
                    self.aliases.flow_closed(self.flow);
                }
                b',' if self.flow > 0 => value_start = true,
                b'-' | b'?' if self.flow == 0 && value_start && space(i + 1) => {
                    self.aliases.node();
                    pending_entry = true;
                }
                b':' if space(i + 1) || self.flow > 0 => value_start = true,
                b'&' if value_start => {
                    // An anchor: its name, then the value still starts.
                    let end = name_end(b, i + 1);
                    let close = self.anchor_close(text, node_after(b, end));
                    self.aliases.anchor(&text[i + 1..end], close);
                    i = end - 1;
                }
                b'!' if value_start => {
                    // A tag: its name, then the value still starts.
                    while i + 1 < b.len() && !space(i + 1) {
                        i += 1;
                    }
                }
                b'*' if value_start => {
                    self.scan.first_alias.get_or_insert(at + i);
                    let end = name_end(b, i + 1);
                    self.aliases.alias(&text[i + 1..end]);
                    if self.aliases.added() > self.limits.max_alias_nodes {
                        self.scan.alias_expansion = Some(at + i);
                    }
                    i = end - 1;
                    value_start = false;
                }
                b'|' | b'>' if self.flow == 0 && value_start => {
                    self.aliases.node();
                    let indent = text.len() - text.trim_start_matches(' ').len();
                    self.block_scalar = Some(indent);
                    return;
                }
                _ => {
                    if value_start {
                        self.aliases.node();
                    }
                    value_start = false;
                }
            }
            i += 1;
        }
    }
}

impl State {
    /// Where the node of an anchor on `text` ends, from its first byte `next`.
    fn anchor_close(&self, text: &str, next: Option<u8>) -> Close {
        match next {
            Some(b'[' | b'{') => Close::Flow(self.flow),
            Some(_) => Close::Next,
            // On a later line: inside flow, it runs to the enclosing bracket.
            None if self.flow > 0 => Close::Flow(self.flow - 1),
            None => Close::Block(text.len() - text.trim_start_matches(' ').len()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn depth(max_depth: usize) -> Limits {
        Limits {
            max_depth,
            max_alias_nodes: 1_000,
        }
    }

    #[test]
    fn ordinary_configs_pass() {
        let src = "# a config\nenv: { id: cartpole, num_envs: 4 }\nbd: a.bd\n\
                   diversity:\n  measure: dpp\n  kernel: { kind: rbf, bandwidth: 1 }\n\
                   network:\n  hidden: [64, 64]\nname: \"a: [b\"\nnote: |\n  - - - [[[\n  {{{\n\
                   weights: { \"x[0]\": 1, 'y''[': 2 }\nlist:\n  - a\n  - - b\n    - c\n";
        assert_eq!(scan(src, depth(8)), Scan::default());
        assert_eq!(scan("---\na: 1\n...\n", depth(8)), Scan::default());
    }

    #[test]
    fn deep_flow_and_block_nesting_are_found_with_their_offset() {
        let flow = format!("a: {}1{}\n", "[".repeat(50), "]".repeat(50));
        assert_eq!(scan(&flow, depth(32)).too_deep, Some(3 + 31));
        let block: String = (0..40)
            .map(|d| format!("{}k{d}:\n", " ".repeat(d)))
            .collect();
        let at = scan(&block, depth(32)).too_deep.expect("too deep");
        assert!(block[at..].starts_with("k32:"), "{}", &block[at..at + 5]);
        let compact = format!("{}x\n", "- ".repeat(40));
        assert_eq!(scan(&compact, depth(32)).too_deep, Some(64));
    }

    #[test]
    fn second_documents_and_aliases_are_found() {
        let two = "a: 1\n---\nb: 2\n";
        assert_eq!(scan(two, depth(8)).second_document, Some(5));
        let after_end = "a: 1\n...\nb: 2\n";
        assert_eq!(scan(after_end, depth(8)).second_document, Some(9));
        let tab = "a: 1\n---\tb: 2\n";
        assert_eq!(scan(tab, depth(8)).second_document, Some(5));
        assert_eq!(scan("a: 1\n---x: 2\n....: 3\n", depth(8)), Scan::default());
        let alias = "a: &x [1, 2]\nb: *x\n";
        assert_eq!(scan(alias, depth(8)).first_alias, Some(16));
    }

    #[test]
    fn alias_expansion_past_the_limit_is_found_at_the_alias() {
        // 10 x's aliased: each alias adds the anchor's 11 nodes (its `[`).
        let anchor = format!("a: &a [{}]\n", ["x"; 10].join(", "));
        let aliases = |n: usize| format!("b: [{}]\n", vec!["*a"; n].join(", "));
        let ok = format!("{anchor}{}", aliases(90));
        assert_eq!(scan(&ok, depth(8)).alias_expansion, None);
        let bomb = format!("{anchor}{}", aliases(91));
        let at = scan(&bomb, depth(8)).alias_expansion.expect("past 1,000");
        assert_eq!(at, anchor.len() + 4 + 90 * 4);
    }

    #[test]
    fn chains_multiply_in_flow_and_block_anchors() {
        // 10 levels of 3: 3^10 nodes, whatever the style.
        let mut flow = String::from("l0: &l0 [x, x, x]\n");
        let mut block = String::from("l0: &l0\n- x\n- x\n- x\n");
        for k in 1..10 {
            let p = k - 1;
            flow.push_str(&format!("l{k}: &l{k} [*l{p}, *l{p}, *l{p}]\n"));
            block.push_str(&format!("l{k}: &l{k}\n  - *l{p}\n  - *l{p}\n  - *l{p}\n"));
        }
        for src in [flow, block] {
            let found = scan(&src, depth(8)).alias_expansion.expect("a bomb");
            assert!(src[found..].starts_with("*l4"), "{}", &src[found..]);
        }
        // An anchored scalar counts 1 past its tag; a block anchor after a
        // comment runs to the indentation: `k`, `[`, two copies of a = 4.
        // The aliases add 2 + 3 × 4 = 14.
        let small = "a: &a !!str x # c\nb: &b # c\n  k: [*a, *a]\nc: [*b, *b, *b]\n";
        let limit = |max_alias_nodes| Limits {
            max_depth: 8,
            max_alias_nodes,
        };
        let at_14 = scan(small, limit(14));
        assert_eq!((at_14.first_alias, at_14.alias_expansion), (Some(34), None));
        let last = small.rfind("*b");
        assert_eq!(scan(small, limit(13)).alias_expansion, last);
    }
}
