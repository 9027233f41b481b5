"""Writes windtunnel_campaign.csv: the campaign of tailsitter_fmu.identify.synthetic.standard_conditions
measured through the TailSitter FMU for the vehicle below (the given values of vehicle_given.toml
with the "true" coefficients), plus Gaussian noise of 0.01 N on the forces and 5e-4 N.m on the
moments (seed 20).  Run from the repository root:

    python examples/identification/make_campaign.py [--fmu dist/TailSitter.fmu]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tailsitter_fmu.fmu import default_fmu
from tailsitter_fmu.identify.synthetic import write_example
from tailsitter_fmu.parameters import load_parameter_file, with_overrides

HERE = Path(__file__).resolve().parent
TRUE = dict(Cd0=0.08, Cy0=0.15, Cla=5.2, ac_offset=-0.018, xi_f=0.36, xi_m=0.58, kf=5.1e-6, km=2.9e-7)
SIGMA_FORCE, SIGMA_MOMENT, SEED = 0.01, 5e-4, 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", help="TailSitter FMU (default: the checkout's)")
    args = ap.parse_args()
    given = load_parameter_file(HERE / "vehicle_given.toml")
    truth = with_overrides(None, {**given, **TRUE})
    header = ("A static wind-tunnel campaign (docs/identification.md), synthetic: measured through the TailSitter FMU",
              "by examples/identification/make_campaign.py for the vehicle of vehicle_given.toml with",
              "  " + ", ".join(f"{k} = {v:g}" for k, v in TRUE.items()),
              f"plus Gaussian noise (sd {SIGMA_FORCE:g} N on F_x..F_z, {SIGMA_MOMENT:g} N.m on M_x..M_z, seed {SEED}).",
              "Columns: airspeed (m/s), alpha_deg, beta_deg (deg), omega1, omega2 (rad/s), delta1, delta2 (rad),",
              "F_x, F_y, F_z (N, aerodynamic + propulsive, no gravity), M_x, M_y, M_z (N.m about the CG), body axes.")
    write_example(HERE / "windtunnel_campaign.csv", args.fmu or default_fmu(), truth, SEED, SIGMA_FORCE,
                  SIGMA_MOMENT, "\n".join(header))


if __name__ == "__main__":
    main()
