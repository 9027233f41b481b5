"""The charts the plots dock opens with (the user adds, removes and rearranges them in the page).

Each chart is a list of signals (columns) drawn together; a setpoint ``ref_X`` sits with its
variable X.  Signals missing from every run are dropped, and so are charts left empty.  The attitude
is plotted as Z-X-Y Euler angles (``*_zxy``, viewer/attitude.py), continuous through hover, not the
FMU's ZYX ``roll, pitch, yaw``, which jump by 360 deg there; alpha is shown above 1 m/s of airspeed.
"""

from __future__ import annotations

from .runs import RunSet

DEFAULT_CHARTS: tuple[tuple[str, ...], ...] = (
    ("height", "ref_height"),
    ("airspeed", "ref_airspeed"),
    ("pitch_zxy", "ref_pitch_zxy", "alpha"),
    ("omega1", "omega2"),
    ("delta1", "delta2"),
    ("yaw_zxy", "ref_yaw_zxy", "roll_zxy"),
)


def default_charts(runs: RunSet) -> list[list[str]]:
    present = set()
    for r in runs:
        present |= set(r.columns)
    charts = [[s for s in chart if s in present] for chart in DEFAULT_CHARTS]
    return [c for c in charts if c]
