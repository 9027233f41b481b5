"""The controller data file's format constants (resources/controller.dat, docs/controller_fmu.md):
one table for the Python writer and reader (flight/controller_export.py) and the C reader, whose
ctl_format.h build.py generates from it (fmubuild/cheaders.py)."""

from __future__ import annotations

from .controller_variables import DATA_FILE

MAGIC = b"TSCTLDAT"
VERSION = 2   # 2: the profiles' vane_offset column and profile.k.plant (refused: version 1)
# the "settings" table (1 x len), in its order
SETTINGS: tuple[str, ...] = ("omega_min", "wind_tau", "position_clip", "integral_clip", "weathervane", "engage_speed",
                             "release_speed", "dead_band_deg", "max_rate_deg", "max_accel_deg", "time_constant",
                             "wind_filter", "blend_start", "blend_end")
# the columns of a "profile.k" table
PROFILE_COLUMNS: tuple[str, ...] = ("t", "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "acc_n", "acc_e",
                                    "acc_d", "yaw", "yaw_rate", "vane_offset", "cut", "phase")
TRIM_COLUMNS: tuple[str, ...] = ("V", "theta", "omega", "delta")
MAX_PROFILES = 64
MAX_BYTES = 64 * 1024 * 1024
RESOURCE = f"resources/{DATA_FILE}"
