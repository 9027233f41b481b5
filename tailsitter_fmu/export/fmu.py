"""The TailSitter FMU of a user's vehicle, made from a built one without a compiler (docs/export.md).

The exported FMU is the base FMU byte for byte except

- ``modelDescription.xml``: every parameter's ``start`` is the vehicle's value, and its GUID (FMI 2.0)
  or instantiation token (FMI 3.0) is its own (a hash of the binary's and the values);
- ``resources/start_values.dat`` (tailsitter_fmu/start_format.py): the same values for the binary,
  which reads them at fmi2Instantiate / fmi3Instantiate* when it is asked for a token other than its
  own (fmu_src/fmu_start.c), so that the modelDescription and the binary agree.

The start attributes are rewritten in place, formatted as build.py formats them (shortest round trip
for a Real, an integer for an Integer): the result is what fmubuild's generator writes for a variable
table with those start values (tests/test_export.py checks it byte for byte), and the export needs
neither the build tools nor a compiler.
"""

from __future__ import annotations

import io
import re
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from ..files import atomic_open
from ..parameters import ParameterError, check, default_parameters, with_overrides
from ..start_format import RESOURCE
from ..variables import MODEL_NAME
from .start_values import PARAMETER_VARIABLES, StartValuesError, export_token, start_values_file

MD = "modelDescription.xml"


class ExportError(ValueError):
    """A base FMU that cannot be exported from, or values the FMU would refuse; the message says which."""


@dataclass(frozen=True)
class Exported:
    path: Path
    fmi_version: int
    token: str
    base_token: str
    platforms: tuple[str, ...]
    changed: dict[str, tuple[float, float]]   # parameter -> (default, exported)


def vehicle_values(overrides: Mapping[str, float]) -> dict[str, float]:
    """Every parameter's value: the defaults with ``overrides``, checked as the FMU checks them
    (ParameterError naming a bad one)."""
    values = with_overrides(default_parameters(), overrides)
    check(values)
    return values


def _fmt(v, x: float) -> str:
    return repr(float(x)) if v.type == "Real" else str(int(x))


def rewrite_model_description(text: str, values: Mapping[str, float], token: str) -> str:
    """``text`` (a TailSitter modelDescription, FMI 2.0 or 3.0) with the parameters' start values and
    the GUID / instantiation token replaced."""
    fmi3 = 'fmiVersion="3.0"' in text
    key = "instantiationToken" if fmi3 else "guid"
    text, n = re.subn(rf'(<fmiModelDescription [^>]*?\b{key}=")([^"]*)(")', lambda m: m[1] + token + m[3], text, count=1)
    if n != 1:
        raise ExportError(f"the modelDescription has no {key} attribute")
    for v in PARAMETER_VARIABLES:
        name = re.escape(v.name)
        if fmi3:
            pat = rf'(<(?:Float64|Int32) name="{name}" [^>]*?\bstart=")([^"]*)(")'
        else:
            pat = rf'(<ScalarVariable name="{name}" [^>]*>\s*<(?:Real|Integer) [^>]*?\bstart=")([^"]*)(")'
        text, n = re.subn(pat, lambda m, v=v: m[1] + _fmt(v, values[v.name]) + m[3], text, count=1)
        if n != 1:
            raise ExportError(f"the modelDescription has no start value of parameter {v.name!r}: not a "
                              "TailSitter FMU of this package's version")
    return text


def export_fmu(overrides: Mapping[str, float], base: str | Path, out: str | Path) -> Exported:
    """Write at ``out`` the FMU ``base`` (a TailSitter FMU built by build.py, FMI 2.0 or 3.0) whose start
    values are the defaults with ``overrides``; atomically (a failure leaves no file at ``out``)."""
    base, out = Path(base), Path(out)
    try:
        values = vehicle_values(overrides)
    except ParameterError as e:
        raise ExportError(str(e)) from None
    try:
        src = zipfile.ZipFile(base)
    except (OSError, zipfile.BadZipFile) as e:
        raise ExportError(f"{base}: not a readable FMU ({e})") from None
    with src:
        names = src.namelist()
        if MD not in names:
            raise ExportError(f"{base}: no {MD}: not an FMU")
        if RESOURCE in names:
            raise ExportError(f"{base}: already an exported FMU ({RESOURCE}); export from the library's FMU")
        md = src.read(MD).decode("utf-8")
        if f'modelName="{MODEL_NAME}"' not in md:
            raise ExportError(f"{base}: not a {MODEL_NAME} FMU")
        fmi = 3 if 'fmiVersion="3.0"' in md else 2
        m = re.search(r'\b(?:guid|instantiationToken)="([^"]*)"', md)
        if m is None:
            raise ExportError(f"{base}: the modelDescription has no GUID / instantiation token")
        base_token = m[1]
        token = export_token(base_token, values, fmi)
        new_md = rewrite_model_description(md, values, token)
        try:
            data = start_values_file(values, base_token, token)
        except StartValuesError as e:
            raise ExportError(str(e)) from None
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                dst.writestr(item, new_md.encode("utf-8") if item.filename == MD else src.read(item.filename))
            dst.writestr(RESOURCE, data)
        platforms = tuple(sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2
                                  and not n.endswith("/")}))
    with atomic_open(out, "wb") as f:
        f.write(buf.getvalue())
    defaults = default_parameters()
    changed = {k: (defaults[k], values[k]) for k in values if values[k] != defaults[k]}
    return Exported(out, fmi, token, base_token, platforms, changed)
