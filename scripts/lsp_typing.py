#!/usr/bin/env python3
"""Hover latency while typing (issue 24): `qsd lsp` on a 5,000-line spec gets
10 keystrokes (full-text didChange each, sent back to back as an editor
sends them) and then a hover; reports the time from the hover's write and
from the first keystroke to the hover's answer. Then the time and peak RSS
of a 20 MB document of blank lines (didOpen, a hover, didClose).

Usage: scripts/lsp_typing.py QSD_BINARY [ROUNDS=5]
"""
import statistics, sys, time
from lsp_client import Client

c = Client(sys.argv[1])
rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 5
c.initialize()
# Every `let` used (no 5,000 `bd::unused` warnings to publish).
lines = ["env atari", "let v0 = count(action has FIRE)"]
lines += [f"let v{i} = v{i - 1} + count(action has FIRE)" for i in range(1, 4997)]
base = "\n".join(lines) + "\nbd b = v4996 / len"
uri = "file:///typing.bd"
doc = {"uri": uri}
c.open(uri, base)
t = time.perf_counter()
c.request("textDocument/hover", {"textDocument": doc, "position": {"line": 1, "character": 5}})
print(f"didOpen of {len(lines) + 1} lines -> first hover answered: {(time.perf_counter() - t) * 1e3:.0f} ms")
waits, totals, version = [], [], 1
for r in range(rounds):
    # Let earlier checks finish.
    c.request("textDocument/hover", {"textDocument": doc, "position": {"line": 1, "character": 5}})
    t0 = time.perf_counter()
    for k in range(10):
        version += 1
        c.notify("textDocument/didChange", {"textDocument": {"uri": uri, "version": version},
                                            "contentChanges": [{"text": base + " " * k}]})
    t = time.perf_counter()
    h = c.request("textDocument/hover", {"textDocument": doc, "position": {"line": len(lines), "character": 3}})
    waits.append((time.perf_counter() - t) * 1e3)
    totals.append((time.perf_counter() - t0) * 1e3)
    assert "result" in h, h
print(f"hover after 10 keystrokes: from the hover's write median {statistics.median(waits):.0f} ms "
      f"(max {max(waits):.0f}), from the first keystroke median {statistics.median(totals):.0f} ms "
      f"(max {max(totals):.0f}) over {rounds} rounds")
before = c.memory_kib()[0]
c.open("file:///big.bd", "\n" * (20 << 20))
t = time.perf_counter()
c.request("textDocument/hover", {"textDocument": {"uri": "file:///big.bd"}, "position": {"line": 1, "character": 0}})
opened = time.perf_counter() - t
peak = c.memory_kib()[0]
c.notify("textDocument/didClose", {"textDocument": {"uri": "file:///big.bd"}})
c.request("shutdown", None)
after_close = c.memory_kib()[1]
print(f"20 MB of blank lines: answered after {opened:.2f} s, peak RSS {peak >> 10} MiB "
      f"(before {before >> 10} MiB), RSS after didClose {after_close >> 10} MiB")
c.notify("exit", None)
c.p.wait()
