"""`up --web` and `demo --web`: the dashboard as one more child of the launcher.

It is stopped with the agents (first) and, like an agent, its death is reported
without stopping the fleet: the fleet does not need its dashboard.
"""

from __future__ import annotations

import re
import time

from antfleet.acl import client_identity
from antfleet.launcher import Child, FleetProcesses, LaunchError, LaunchPlan
from antfleet.web.server import WebError, bind

URL_WAIT_S = 30.0
_URL = re.compile(r"dashboard of fleet .* at (http://\S+)")


class WebFleet(FleetProcesses):
    """The fleet's children plus `antfleet web` listening on `listen`."""

    def __init__(self, plan: LaunchPlan, listen: str, allow_submit: bool = False) -> None:
        super().__init__(plan)
        self.listen = listen
        self.allow_submit = allow_submit

    def specs(self) -> list[Child]:
        cfg = self.plan.config
        client = cfg.client_ids()[0]  # as `up` watches the fleet: the first client's identity
        args = ["web", "--listen", self.listen, "--config", str(self.plan.config_path),
                "--fleet", cfg.fleet, "--client", client,
                *self._bus(client_identity(client))]
        if self.allow_submit:
            args.append("--allow-submit")
        return [*super().specs(), Child("web", args, self.plan.run_dir / "web.log")]

    def start(self) -> None:
        try:
            bind(self.listen).close()  # a taken port is refused before anything starts
        except WebError as exc:
            raise LaunchError(str(exc)) from None
        super().start()

    def url(self, timeout: float = URL_WAIT_S) -> str:
        """The dashboard's URL as the web child printed it (its log), or where it listens."""
        log = self.child("web").log_path
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = _URL.search(log.read_text(errors="replace")) if log.exists() else None
            if m:
                return m.group(1)
            if not self.child("web").running:
                break
            time.sleep(0.2)
        return f"http://{self.listen}/ (not answering yet; see {log})"


__all__ = ["WebFleet"]
