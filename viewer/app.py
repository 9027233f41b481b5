"""The viewer application: the shared runs, envelope and vehicle, and one Session per browser tab.

Runs loaded or added from any tab (browser upload) are shown in every tab; what each tab plays,
where its camera is and what it shows are its own (session.py).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import viser

from tailsitter_fmu.parameters import default_parameters

from .loading import Envelope, LoadError, Trajectory, parse_envelope, parse_trajectory
from .runs import RunSet, RunsError
from .scene import configure_world
from .session import Session
from .vehicle import VehicleGeometry


class ViewerApp:
    """One viser server showing one or more runs (replaceable by upload) and optionally an envelope."""

    def __init__(self, server: viser.ViserServer, runs: Trajectory | Sequence[Trajectory], geom: VehicleGeometry,
                 envelope: Envelope | None = None, source: Path | None = None,
                 params: Mapping[str, float] | None = None, live=None) -> None:  # type: ignore[no-untyped-def]
        self.server = server
        self.geom = geom
        self.envelope = envelope
        self.source = source
        self.params = dict(params) if params is not None else default_parameters()
        self.ground_d = float(self.params.get("ground_d", 0.0))  # a vehicle parameter since issue 15; 0 before
        trajs = [runs] if isinstance(runs, Trajectory) else list(runs)
        self.runs = RunSet(trajs, self.ground_d)
        self.live = live
        self._lock = threading.RLock()
        self.sessions: dict[int, Session] = {}
        configure_world(server)
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)

    # --- tabs -----------------------------------------------------------------------------------
    def _on_connect(self, client: viser.ClientHandle) -> None:
        # under the lock live_rows holds: a tab either gets the rows in its first payload or as an
        # append after it, never neither (a tab opened while a live flight grew lost rows)
        with self._lock:
            self.sessions[client.client_id] = Session(self, client)

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            s = self.sessions.pop(client.client_id, None)
        if s is not None:
            s.close()

    def session(self, timeout: float = 30.0, index: int = 0) -> Session:
        """The index-th connected tab's session (oldest first), waiting for it to connect."""
        t0 = time.perf_counter()
        while True:
            with self._lock:
                ss = list(self.sessions.values())
            if len(ss) > index:
                return ss[index]
            if time.perf_counter() - t0 > timeout:
                raise TimeoutError(f"no browser tab #{index} connected within {timeout} s")
            time.sleep(0.05)

    def all_sessions(self) -> list[Session]:
        with self._lock:
            return list(self.sessions.values())

    # --- runs ---------------------------------------------------------------------------------
    def set_runs(self, runs: RunSet) -> None:
        with self._lock:
            self.runs = runs
        for s in self.all_sessions():
            s.install_runs(keep_time=True)

    def runs_markdown(self) -> str:
        lines = []
        for r in self.runs:
            tr = r.traj
            missing = [c for c in ("omega1", "omega2", "delta1", "delta2") if not tr.has(c)]
            note = f" No {', '.join(missing)}: controls not animated." if missing else ""
            extra = []
            if tr.has("phase"):
                extra.append("phases")
            refs = [c for c in tr.columns if c.startswith("ref_")]
            if refs:
                extra.append(f"{len(refs)} setpoints")
            tag = "primary" if r.index == 0 else "ghost"
            lines.append(f"<span style='color:{r.color}'>&#9632;</span> **{tr.name}** ({tag}): {tr.n} samples, "
                         f"t = {tr.t0:.2f} .. {tr.t1:.2f} s, {len(tr.columns)} columns"
                         + (f" ({', '.join(extra)})" if extra else "") + f".{note}")
        return "  \n".join(lines)

    def live_running(self) -> bool:
        return self.live is not None and not self.live.done

    def on_upload(self, event: viser.GuiEvent, replace: bool) -> None:
        f = event.target.value
        name = f.name or "upload"
        s = self.sessions.get(event.client.client_id) if event.client is not None else None
        if self.live_running():
            self.error(event.client, "Trajectory not loaded", "a live flight is being simulated: load or add "
                       "files once it is complete")
            return
        try:
            traj = parse_trajectory(f.content, name)
            runs = RunSet([traj], self.ground_d) if replace else self.runs.with_added(traj)
        except (LoadError, RunsError) as e:
            if s is not None:
                s.panels.file_status.content = f"**Not loaded:** {e}  \nStill showing **{self.runs.primary.name}**."
            self.error(event.client, "Trajectory not loaded", f"{e} (still showing {self.runs.primary.name})")
            return
        if replace:
            self.source = None
        self.set_runs(runs)
        verb = "Loaded" if replace else "Added"
        for ss in self.all_sessions():
            ss.panels.file_status.content = f"{verb} **{traj.name}** from the browser."
        self.notify(event.client, f"Trajectory {verb.lower()}", f"{traj.name}: {traj.n} samples")

    def remove_last_run(self, client: viser.ClientHandle | None) -> None:
        if self.live_running():
            self.error(client, "Run not removed", "a live flight is being simulated")
            return
        try:
            runs = self.runs.without(len(self.runs) - 1)
        except RunsError as e:
            self.error(client, "Run not removed", str(e))
            return
        self.set_runs(runs)

    def on_envelope_upload(self, event: viser.GuiEvent) -> None:
        f = event.target.value
        try:
            env = parse_envelope(f.content, f.name or "upload")
        except LoadError as e:
            s = self.sessions.get(event.client.client_id) if event.client is not None else None
            if s is not None:
                s.envelope.info.content = f"**Not loaded:** {e}"
            self.error(event.client, "Envelope not loaded", str(e))
            return
        self.set_envelope(env)
        self.notify(event.client, "Envelope loaded", f"{env.name}: {env.n} trim points")

    def set_envelope(self, env: Envelope) -> None:
        self.envelope = env
        for s in self.all_sessions():
            s.set_envelope(env)

    # --- live ---------------------------------------------------------------------------------
    def live_rows(self, runs: RunSet, start: int, stop: int) -> None:
        """The live run (the last) grew by rows start:stop: every tab extends it."""
        with self._lock:
            self.runs = runs
            for s in list(self.sessions.values()):
                s.live_rows(len(runs) - 1, start, stop)

    # --- messages -------------------------------------------------------------------------------
    def notify(self, client: viser.ClientHandle | None, title: str, body: str) -> None:
        if client is not None:
            client.add_notification(title, body, auto_close_seconds=5.0, color="green")

    def error(self, client: viser.ClientHandle | None, title: str, body: str) -> None:
        if client is not None:
            client.add_notification(title, body, with_close_button=True, color="red")
        print(f"viewer: {title}: {body}")

    def close(self) -> None:
        for s in self.all_sessions():
            s.close()
