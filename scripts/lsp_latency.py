#!/usr/bin/env python3
"""Response times of `qsd lsp` on the shipped specs (docs/editors.md).

Usage: scripts/lsp_latency.py [QSD_BINARY] (default target/release/qsd).
For each spec in bd_specs/: didOpen -> publishDiagnostics, then hover,
completion, documentSymbol and formatting, each timed from the write of the
request to the read of its answer; reports the median and max per kind.
"""
import glob, json, statistics, subprocess, sys, time

qsd = sys.argv[1] if len(sys.argv) > 1 else "target/release/qsd"
p = subprocess.Popen([qsd, "lsp"], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
next_id = 0


def send(msg):
    body = json.dumps(msg).encode()
    p.stdin.write(b"Content-Length: %d\r\n\r\n" % len(body) + body)
    p.stdin.flush()


def read():
    length = None
    while True:
        line = p.stdout.readline().decode().strip()
        if not line:
            break
        if line.lower().startswith("content-length:"):
            length = int(line.split(":")[1])
    return json.loads(p.stdout.read(length))


def request(method, params):
    global next_id
    next_id += 1
    send({"jsonrpc": "2.0", "id": next_id, "method": method, "params": params})
    while True:
        m = read()
        if m.get("id") == next_id:
            return m


times = {}


def timed(kind, fn):
    t = time.perf_counter()
    fn()
    times.setdefault(kind, []).append((time.perf_counter() - t) * 1e3)


request("initialize", {"capabilities": {}})
send({"jsonrpc": "2.0", "method": "initialized", "params": {}})
for path in sorted(glob.glob("bd_specs/*.bd")) * 5:
    text = open(path).read()
    uri = "file:///" + path
    doc = {"textDocument": {"uri": uri}}

    def open_doc():
        send({"jsonrpc": "2.0", "method": "textDocument/didOpen",
              "params": {"textDocument": {"uri": uri, "languageId": "bd", "version": 1, "text": text}}})
        while read().get("method") != "textDocument/publishDiagnostics":
            pass

    timed("didOpen -> diagnostics", open_doc)
    last = len(text.splitlines()) - 1
    pos = {"line": last, "character": 12}
    timed("hover", lambda: request("textDocument/hover", {**doc, "position": pos}))
    timed("completion", lambda: request("textDocument/completion", {**doc, "position": pos}))
    timed("documentSymbol", lambda: request("textDocument/documentSymbol", doc))
    timed("formatting", lambda: request("textDocument/formatting",
                                        {**doc, "options": {"tabSize": 4, "insertSpaces": True}}))
request("shutdown", None)
send({"jsonrpc": "2.0", "method": "exit"})
p.wait()
for kind, ts in times.items():
    print(f"{kind:24} n={len(ts):3}  median {statistics.median(ts):6.2f} ms  max {max(ts):6.2f} ms")
