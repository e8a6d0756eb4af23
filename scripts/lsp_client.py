"""A minimal LSP client over `qsd lsp`'s stdin/stdout, for the measuring
scripts (lsp_latency.py, lsp_typing.py). Replies are read on a thread, as
an editor reads them, so a server writing many notifications never blocks
on a full pipe while the client is still writing."""
import json, queue, subprocess, threading


class Client:
    def __init__(self, qsd):
        self.p = subprocess.Popen([qsd, "lsp"], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self.next_id = 0
        self.replies = queue.Queue()
        threading.Thread(target=self._reader, daemon=True).start()

    def _read(self):
        length = None
        while True:
            line = self.p.stdout.readline()
            if not line:
                raise EOFError
            line = line.decode().strip()
            if not line:
                break
            if line.lower().startswith("content-length:"):
                length = int(line.split(":")[1])
        return json.loads(self.p.stdout.read(length))

    def _reader(self):
        try:
            while True:
                self.replies.put(self._read())
        except (EOFError, ValueError, OSError):  # the server exited
            pass

    def send(self, msg):
        body = json.dumps({"jsonrpc": "2.0", **msg}).encode()
        self.p.stdin.write(b"Content-Length: %d\r\n\r\n" % len(body) + body)
        self.p.stdin.flush()

    def notify(self, method, params):
        self.send({"method": method, "params": params})

    def request(self, method, params):
        self.next_id += 1
        self.send({"id": self.next_id, "method": method, "params": params})
        return self.wait(lambda m: m.get("id") == self.next_id)

    def wait(self, accept):
        """The next message `accept` takes (the others are dropped)."""
        while True:
            m = self.replies.get()
            if accept(m):
                return m

    def initialize(self):
        self.request("initialize", {"capabilities": {}})
        self.notify("initialized", {})

    def open(self, uri, text, version=1):
        self.notify("textDocument/didOpen",
                    {"textDocument": {"uri": uri, "languageId": "bd", "version": version, "text": text}})

    def exit(self):
        self.request("shutdown", None)
        self.notify("exit", None)
        self.p.wait()

    def memory_kib(self):
        """(peak RSS, RSS) of the server, from /proc."""
        fields = {}
        with open(f"/proc/{self.p.pid}/status") as f:
            for line in f:
                key, _, value = line.partition(":")
                fields[key] = value
        return int(fields["VmHWM"].split()[0]), int(fields["VmRSS"].split()[0])
