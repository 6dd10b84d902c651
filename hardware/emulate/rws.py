"""A minimal RWS (RobotWare 6) server: RAPID execution state, start, stop; ``hang`` never answers."""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from hardware.emulate import bus


def main(cfg: dict) -> None:
    life = bus.Lifetime(cfg.get("max_s", 600.0), cfg.get("parent_pid"))
    state = {"ctrlexecstate": "stopped", "hang": bool(cfg.get("hang", False))}

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def _hang(self) -> bool:
            if state["hang"]:
                while life.alive():
                    time.sleep(0.05)
                return True
            return False

        def _reply(self, code: int, body: dict) -> None:
            data = json.dumps(body).encode()
            self.send_response(code)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def do_GET(self):
            if self._hang():
                return
            if self.path.startswith("/rw/rapid/execution"):
                self._reply(200, {"_embedded": {"_state": [{"ctrlexecstate": state["ctrlexecstate"]}]}})
            else:
                self._reply(404, {"error": self.path})

        def do_POST(self):
            length = int(self.headers.get("Content-Length", 0))
            self.rfile.read(length)
            if self._hang():
                return
            if self.path.startswith("/rw/rapid/execution?action=start"):
                state["ctrlexecstate"] = "running"
                self._reply(204, {})
            elif self.path.startswith("/rw/rapid/execution?action=stop"):
                state["ctrlexecstate"] = "stopped"
                self._reply(204, {})
            else:
                self._reply(404, {"error": self.path})

    server = ThreadingHTTPServer(("127.0.0.1", int(cfg.get("port", 0))), Handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    bus.announce(port=server.server_address[1])
    while life.alive():
        time.sleep(0.05)
    server.shutdown()
