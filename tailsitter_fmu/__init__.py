"""tailsitter_fmu: the phi-theory tail sitter (Lustosa et al., JGCD 2019) as an FMI 2.0 FMU.

Small modules with one job each: ``variables`` (the FMU's variable table, the single source of
truth), ``parameters`` (defaults, files, checks, Phi matrices), ``trim`` (phi-trim, Theorem VII.1),
``simulation`` (FMPy co-simulation and result files), ``cli`` (``python -m tailsitter_fmu``).
"""

__version__ = "0.1.0"
