"""Optional RWS (Robot Web Services, RobotWare 6) session: start and stop the RAPID program.

Every request has ``rws.timeout_s``; :meth:`RwsSession.stop_async` runs the stop request on a
daemon thread so the stop path never waits on a hung controller web server (EGM's hold and the
robot's CommTimeout stop the motion; RWS only ends the program).
"""

from __future__ import annotations

import threading

import requests
from requests.auth import HTTPDigestAuth

from hardware.config import RwsConfig


class RwsError(RuntimeError):
    def __init__(self, code: str, message: str):
        super().__init__(f"{code}: {message}")
        self.code = code


class RwsSession:
    def __init__(self, cfg: RwsConfig):
        self.cfg = cfg
        self._http = requests.Session()
        self._http.auth = HTTPDigestAuth(cfg.username, cfg.password)
        self.stop_threads: list[threading.Thread] = []

    def _post(self, path: str, data: dict) -> None:
        try:
            r = self._http.post(self.cfg.url + path, data=data, timeout=self.cfg.timeout_s)
        except requests.Timeout:
            raise RwsError("rws_timeout", f"{path}: no answer within {self.cfg.timeout_s} s") from None
        except requests.RequestException as exc:
            raise RwsError("rws_lost", f"{path}: {exc}") from None
        if r.status_code >= 300:
            raise RwsError("rws_refused", f"{path}: HTTP {r.status_code} {r.text[:120]}")

    def execution_state(self) -> str:
        try:
            r = self._http.get(self.cfg.url + "/rw/rapid/execution?json=1", timeout=self.cfg.timeout_s)
            r.raise_for_status()
            return str(r.json()["_embedded"]["_state"][0]["ctrlexecstate"])
        except requests.Timeout:
            raise RwsError("rws_timeout", f"execution state: no answer within {self.cfg.timeout_s} s") from None
        except (requests.RequestException, KeyError, IndexError, ValueError) as exc:
            raise RwsError("rws_lost", f"execution state: {exc}") from None

    def start(self) -> None:
        """Start RAPID (``regain=continue, execmode=continue, cycle=forever``)."""
        self._post("/rw/rapid/execution?action=start",
                   {"regain": "continue", "execmode": "continue", "cycle": "forever",
                    "condition": "none", "stopatbp": "disabled", "alltaskbytsp": "false"})

    def stop(self) -> None:
        self._post("/rw/rapid/execution?action=stop", {"stopmode": "stop", "usetsp": "normal"})

    def stop_async(self) -> threading.Thread:
        """Request a RAPID stop without waiting for it."""
        def run():
            try:
                self.stop()
            except RwsError:
                pass
        t = threading.Thread(target=run, name="rws-stop", daemon=True)
        t.start()
        self.stop_threads.append(t)
        return t

    def close(self) -> None:
        self._http.close()
