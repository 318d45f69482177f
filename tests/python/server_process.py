"""Starts the real efeplan-server binary for a test, on an ephemeral port.

The server is started with ``--port 0`` on 127.0.0.1 with its own database
in a temporary folder; the port comes from its "listening on" line (as in
tests/server/harness.cpp), and the server is ready once /healthz answers
200. Every wait is bounded. :meth:`ServerProcess.stop` (SIGTERM, then
SIGKILL) is registered as a cleanup by :func:`start_for_module`, so the
server is stopped also when a test fails or setUp raises.
"""

import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
import unittest
import urllib.request

BINARY = os.environ.get("EFEPLAN_SERVER_BINARY", "")
_LISTENING = re.compile(r"listening on http://127\.0\.0\.1:(\d+)")


def _eventually(condition, seconds, step=0.02):
    """Polls ``condition`` until it is true or ``seconds`` pass; returns its
    last value. The steps grow to 0.2 s."""
    deadline = time.monotonic() + seconds
    while True:
        value = condition()
        if value or time.monotonic() >= deadline:
            return value
        time.sleep(step)
        step = min(step * 2, 0.2)


class ServerProcess:
    def __init__(self, *args):
        if not BINARY or not os.access(BINARY, os.X_OK):
            raise unittest.SkipTest("EFEPLAN_SERVER_BINARY is not set to the server binary")
        self.args = list(args)
        self.dir = tempfile.mkdtemp(prefix="efeplan-py-")
        self.proc = None
        self.port = None

    @property
    def url(self):
        return "http://127.0.0.1:%d" % self.port

    def stderr_text(self):
        try:
            with open(os.path.join(self.dir, "server.err"), encoding="utf-8",
                      errors="replace") as f:
                return f.read()
        except OSError:
            return ""

    def start(self):
        env = {k: v for k, v in os.environ.items() if not k.startswith("EFEPLAN_")}
        out = open(os.path.join(self.dir, "server.out"), "w")
        err = open(os.path.join(self.dir, "server.err"), "w")
        try:
            self.proc = subprocess.Popen(
                [BINARY, "--host", "127.0.0.1", "--port", "0",
                 "--db", os.path.join(self.dir, "efeplan.db"), "--no-access-log"] + self.args,
                stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env)
        finally:
            out.close()
            err.close()

        def port():
            if self.proc.poll() is not None:
                return "exited"
            with open(os.path.join(self.dir, "server.out"), encoding="utf-8",
                      errors="replace") as f:
                m = _LISTENING.search(f.read())
            return m and int(m.group(1))

        found = _eventually(port, 30)
        if found == "exited" or not found:
            self.stop()
            raise RuntimeError("the server did not start (%s):\n%s"
                               % (found or "no 'listening on' line", self.stderr_text()))
        self.port = found

        def healthy():
            try:
                with urllib.request.urlopen(self.url + "/healthz", timeout=2) as r:
                    return r.status == 200
            except OSError:
                return False

        if not _eventually(healthy, 30):
            self.stop()
            raise RuntimeError("/healthz never answered 200:\n" + self.stderr_text())
        return self

    def stop(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=15)
        self.proc = None
        shutil.rmtree(self.dir, ignore_errors=True)


def start_for_module(*args):
    """A started server, stopped by a module cleanup (call from setUpModule)."""
    server = ServerProcess(*args)
    unittest.addModuleCleanup(server.stop)
    return server.start()
