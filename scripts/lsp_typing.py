#!/usr/bin/env python3
"""Hover latency while typing (issue 24): `qsd lsp` on a 5,000-line spec gets
10 keystrokes (full-text didChange each, sent back to back as an editor
sends them) and then a hover; the time from the hover's write to its answer
is what the user waits. Also the peak RSS of a 20 MB document of blank lines
(didOpen, then didClose).

Usage: scripts/lsp_typing.py QSD_BINARY [ROUNDS=5]
"""
import json, queue, statistics, subprocess, sys, threading, time

qsd = sys.argv[1]
rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 5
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


# Read as an editor does, concurrently with writing (a server blocked on a
# full pipe of diagnostics would otherwise never read the next change).
replies = queue.Queue()
def reader():
    try:
        while True:
            replies.put(read())
    except (ValueError, TypeError, OSError):  # the server exited
        pass


threading.Thread(target=reader, daemon=True).start()


def request(method, params):
    global next_id
    next_id += 1
    send({"jsonrpc": "2.0", "id": next_id, "method": method, "params": params})
    while True:
        m = replies.get()
        if m.get("id") == next_id:
            return m


def rss_kib():
    with open(f"/proc/{p.pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                hwm = int(line.split()[1])
            if line.startswith("VmRSS:"):
                rss = int(line.split()[1])
    return hwm, rss


request("initialize", {"capabilities": {}})
send({"jsonrpc": "2.0", "method": "initialized", "params": {}})
# Every `let` used (no 5,000 `bd::unused` warnings to publish).
lines = ["env atari", "let v0 = count(action has FIRE)"]
lines += [f"let v{i} = v{i - 1} + count(action has FIRE)" for i in range(1, 4997)]
base = "\n".join(lines) + "\nbd b = v4996 / len"
uri = "file:///typing.bd"
send({"jsonrpc": "2.0", "method": "textDocument/didOpen",
      "params": {"textDocument": {"uri": uri, "languageId": "bd", "version": 1, "text": base}}})
t = time.perf_counter()
request("textDocument/hover", {"textDocument": {"uri": uri}, "position": {"line": 1, "character": 5}})
print(f"didOpen of 5000 lines -> first hover answered: {(time.perf_counter() - t) * 1e3:.0f} ms")
waits, totals, version = [], [], 1
for r in range(rounds):
    # Let earlier checks finish.
    request("textDocument/hover", {"textDocument": {"uri": uri}, "position": {"line": 1, "character": 5}})
    t0 = time.perf_counter()
    for k in range(10):
        version += 1
        text = base + " " * k
        send({"jsonrpc": "2.0", "method": "textDocument/didChange",
              "params": {"textDocument": {"uri": uri, "version": version},
                         "contentChanges": [{"text": text}]}})
    t = time.perf_counter()
    h = request("textDocument/hover", {"textDocument": {"uri": uri},
                                       "position": {"line": 4998, "character": 3}})
    waits.append((time.perf_counter() - t) * 1e3)
    totals.append((time.perf_counter() - t0) * 1e3)
    assert "result" in h, h
print(f"hover after 10 keystrokes on 5000 lines: from the hover's write median {statistics.median(waits):.0f} ms "
      f"(max {max(waits):.0f}), from the first keystroke median {statistics.median(totals):.0f} ms "
      f"(max {max(totals):.0f}) over {rounds} rounds")
big = "\n" * (20 << 20)
before = rss_kib()[0]
send({"jsonrpc": "2.0", "method": "textDocument/didOpen",
      "params": {"textDocument": {"uri": "file:///big.bd", "languageId": "bd", "version": 1, "text": big}}})
t = time.perf_counter()
request("textDocument/hover", {"textDocument": {"uri": "file:///big.bd"}, "position": {"line": 1, "character": 0}})
opened = time.perf_counter() - t
hwm, _ = rss_kib()
send({"jsonrpc": "2.0", "method": "textDocument/didClose", "params": {"textDocument": {"uri": "file:///big.bd"}}})
request("shutdown", None)
_, after_close = rss_kib()
print(f"20 MB of blank lines: answered after {opened:.2f} s, peak RSS {hwm >> 10} MiB "
      f"(before {before >> 10} MiB), RSS after didClose {after_close >> 10} MiB")
send({"jsonrpc": "2.0", "method": "exit"})
p.wait()
