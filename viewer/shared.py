"""What a browser tab (session.py) uses of the application (app.py): the state every tab shares and
the handlers of what a tab loads.  A Protocol, so that the modules read top-down (app -> session ->
panels -> shared): app.ViewerApp is the one implementation."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Protocol

import viser

from .loading import Envelope
from .runs import RunSet
from .vehicle import VehicleGeometry


class LiveFeed(Protocol):
    """The live flight feeding the last run (live.LiveViewer): ``done`` once it is complete."""

    done: bool


class Shared(Protocol):
    server: viser.ViserServer
    geom: VehicleGeometry
    envelope: Envelope | None
    source: Path | None
    params: Mapping[str, float]
    runs: RunSet
    live: LiveFeed | None

    def runs_markdown(self) -> str: ...

    def on_upload(self, event: viser.GuiEvent, replace: bool) -> None: ...

    def remove_last_run(self, client: viser.ClientHandle | None) -> None: ...

    def on_envelope_upload(self, event: viser.GuiEvent) -> None: ...

    def error(self, client: viser.ClientHandle | None, title: str, body: str) -> None: ...


__all__ = ["LiveFeed", "Shared"]
