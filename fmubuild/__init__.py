"""The FMU build: model specs, generated headers and modelDescriptions (FMI 2.0 and 3.0),
cross-compilers and binary checks.  build.py at the top of the repository is its command line."""

from .package import BuildError, build_fmu, check_binary, fmi_functions, fmi_headers, model_guid
from .models import controller, tailsitter
from .spec import ModelSpec
from .toolchains import CFLAGS, HOST, SANITIZE_FLAGS, TARGETS, ToolchainError, parse_platforms

__all__ = ["BuildError", "CFLAGS", "HOST", "ModelSpec", "SANITIZE_FLAGS", "TARGETS", "ToolchainError", "build_fmu",
           "check_binary", "controller", "fmi_functions", "fmi_headers", "model_guid", "parse_platforms", "tailsitter"]
