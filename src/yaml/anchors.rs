//! The pre-scan's count of what aliases expand to, so that an alias bomb is
//! refused before serde_yaml replays it. serde_yaml bounds alias replays
//! only by 100 × the document's events, and each replay may be a whole large
//! anchor: a 17 KB file of one 4,000-entry anchor and 2,000 aliases to it
//! expands to millions of nodes (505 MB RSS) without tripping that limit.
//!
//! Every node the scan sees counts 1 (a scalar, a quoted scalar, a flow
//! collection, a `- ` entry, a block scalar); an alias counts its anchor's
//! size, itself counted with the aliases inside it, so a chain of anchors
//! multiplies as serde_yaml's replay does. Where the scan cannot tell where
//! an anchored node ends, it lets it run on (to the enclosing bracket or
//! indentation), which can only overcount.

use std::collections::HashMap;

/// Where an open anchor's node ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Close {
    /// When a closing bracket brings the flow depth back to this.
    Flow(usize),
    /// At the next content line indented at most this (a block collection;
    /// a `- ` entry at exactly this column still belongs to it, as YAML lets
    /// a sequence sit at its key's indentation).
    Block(usize),
    /// After the next node (a scalar or an alias).
    Next,
}

#[derive(Debug)]
struct Open {
    name: String,
    start: u64,
    close: Close,
}

/// Nodes counted so far, and the anchors' sizes.
#[derive(Debug, Default)]
pub(super) struct Expansion {
    /// Nodes so far, each alias counted as the size of its anchor.
    nodes: u64,
    /// The part of `nodes` that aliases added.
    added: u64,
    sizes: HashMap<String, u64>,
    open: Vec<Open>,
}

impl Expansion {
    /// The nodes that aliases added so far.
    pub(super) fn added(&self) -> u64 {
        self.added
    }

    /// One node of the text.
    pub(super) fn node(&mut self) {
        self.nodes = self.nodes.saturating_add(1);
        self.close_next();
    }

    /// An anchor `&name` whose node ends as `close` says.
    pub(super) fn anchor(&mut self, name: &str, close: Close) {
        self.open.push(Open {
            name: name.to_string(),
            start: self.nodes,
            close,
        });
    }

    /// An alias `*name`: the anchor's size (1 for an unknown anchor, which
    /// serde_yaml refuses anyway).
    pub(super) fn alias(&mut self, name: &str) {
        let size = self.sizes.get(name).copied().unwrap_or(1);
        self.nodes = self.nodes.saturating_add(size);
        self.added = self.added.saturating_add(size);
        self.close_next();
    }

    /// A closing bracket brought the flow depth to `depth`.
    pub(super) fn flow_closed(&mut self, depth: usize) {
        self.close_while(|c| match c {
            Close::Flow(d) => d >= depth,
            // A property on nothing (`[&a ]`): its node was empty.
            Close::Next => true,
            Close::Block(_) => false,
        });
    }

    /// A content line in block context at `indent`; `entry`: it starts
    /// with a `- ` entry.
    pub(super) fn block_line(&mut self, indent: usize, entry: bool) {
        self.close_while(|c| match c {
            Close::Block(i) => indent < i || (indent == i && !entry),
            // Left open by malformed flow text: end them here.
            Close::Flow(_) | Close::Next => true,
        });
    }

    fn close_next(&mut self) {
        self.close_while(|c| c == Close::Next);
    }

    fn close_while(&mut self, done: impl Fn(Close) -> bool) {
        while let Some(top) = self.open.last() {
            if !done(top.close) {
                break;
            }
            let size = self.nodes - top.start;
            let name = top.name.clone();
            self.open.pop();
            self.sizes.insert(name, size);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chain_of_anchors_multiplies() {
        let mut e = Expansion::default();
        e.anchor("a", Close::Flow(0));
        e.node(); // `[`
        for _ in 0..3 {
            e.node();
        }
        e.flow_closed(0);
        e.anchor("b", Close::Flow(0));
        e.node();
        for _ in 0..3 {
            e.alias("a");
        }
        e.flow_closed(0);
        assert_eq!(e.added(), 12);
        e.alias("b");
        // b is its `[` and three copies of a's 4 nodes.
        assert_eq!(e.added(), 12 + 13);
        e.alias("unknown");
        assert_eq!(e.added(), 26);
    }

    #[test]
    fn block_anchors_run_to_the_indentation_and_scalars_to_their_node() {
        let mut e = Expansion::default();
        e.anchor("m", Close::Block(0));
        e.block_line(0, true); // `- x` at the key's column still belongs
        e.node();
        e.node();
        e.block_line(2, false);
        e.node();
        e.block_line(0, false); // the next key ends it
        e.anchor("s", Close::Next);
        e.node();
        e.node();
        e.alias("m");
        e.alias("s");
        assert_eq!(e.added(), 3 + 1);
    }
}
