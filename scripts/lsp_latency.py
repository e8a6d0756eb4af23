#!/usr/bin/env python3
"""Response times of `qsd lsp` on the shipped specs (docs/editors.md).

Usage: scripts/lsp_latency.py [QSD_BINARY] (default target/release/qsd).
For each spec in bd_specs/: didOpen -> publishDiagnostics, then hover,
completion, documentSymbol and formatting, each timed from the write of the
request to the read of its answer; reports the median and max per kind.
"""
import glob, statistics, sys, time
from lsp_client import Client

c = Client(sys.argv[1] if len(sys.argv) > 1 else "target/release/qsd")
request = c.request

times = {}


def timed(kind, fn):
    t = time.perf_counter()
    fn()
    times.setdefault(kind, []).append((time.perf_counter() - t) * 1e3)


c.initialize()
for path in sorted(glob.glob("bd_specs/*.bd")) * 5:
    text = open(path).read()
    uri = "file:///" + path
    doc = {"textDocument": {"uri": uri}}

    def open_doc():
        c.open(uri, text)
        c.wait(lambda m: m.get("method") == "textDocument/publishDiagnostics")

    timed("didOpen -> diagnostics", open_doc)
    last = len(text.splitlines()) - 1
    pos = {"line": last, "character": 12}
    timed("hover", lambda: request("textDocument/hover", {**doc, "position": pos}))
    timed("completion", lambda: request("textDocument/completion", {**doc, "position": pos}))
    timed("documentSymbol", lambda: request("textDocument/documentSymbol", doc))
    timed("formatting", lambda: request("textDocument/formatting",
                                        {**doc, "options": {"tabSize": 4, "insertSpaces": True}}))
c.exit()
for kind, ts in times.items():
    print(f"{kind:24} n={len(ts):3}  median {statistics.median(ts):6.2f} ms  max {max(ts):6.2f} ms")
