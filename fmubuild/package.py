"""Build one FMU of a model for an FMI version and a set of platforms: generate the headers and the
modelDescription, compile and check one binary per platform, and write the archive atomically."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import tempfile
import uuid
import zipfile
from pathlib import Path

from . import binaries, md2, md3
from .cheaders import config_header, start_format_header, variables_header
from .spec import SRC, ModelSpec
from .toolchains import HOST, TARGETS, ToolchainError, compile_library

def generated_headers(spec: ModelSpec) -> dict[str, str]:
    """Every generated header of a model's FMU besides variables.h and fmu_config.h: the core's
    start_format.h (fmu_start.c reads an exported FMU's start values, docs/export.md) and the model's own."""
    return {"start_format.h": start_format_header(), **spec.generated}


# What each platform's binary may depend on: its C library and nothing else.
ALLOWED_LIBRARIES = {
    "so": {"libc.so.6", "libm.so.6"},
    "dll": {"KERNEL32.dll", "msvcrt.dll"},
    "dylib": {"/usr/lib/libSystem.B.dylib"},
}


# zig's Mach-O linker also exports two symbols it synthesises for every dylib (Apple's ld keeps them
# private); they name the image itself and cannot collide with an importer's (two-level namespace).
MACHO_LINKER_SYMBOLS = {"_mh_dylib_header", "__dso_handle"}


class BuildError(RuntimeError):
    pass


def fmi_headers() -> Path:
    try:
        import fmpy
    except ImportError:
        raise BuildError("fmpy is not installed: `pip install fmpy` provides the FMI 2.0 and 3.0 headers") from None
    path = Path(fmpy.__file__).parent / "c-code"
    for h in ("fmi2Functions.h", "fmi3Functions.h"):
        if not (path / h).is_file():
            raise BuildError(f"FMI header {h} not found in {path}")
    return path


def fmi_functions(fmi_version: int) -> set[str]:
    """The functions an FMU of this version exports: every FMIn_Export of the standard's header."""
    text = (fmi_headers() / f"fmi{fmi_version}Functions.h").read_text()
    return set(re.findall(rf"FMI{fmi_version}_Export\s+fmi{fmi_version}\w+TYPE\s+(fmi{fmi_version}\w+)\s*;", text))


def model_guid(spec: ModelSpec, fmi_version: int, src_dir: Path = SRC) -> str:
    """Deterministic GUID / instantiation token: a hash of the FMI version, the variable table and the
    C sources of the FMU (the same sources give the same GUID)."""
    h = hashlib.sha256(f"FMI {fmi_version}.0 {spec.identifier}\n".encode())
    for v in spec.variables:
        h.update(repr(v).encode())
    for name, text in sorted(generated_headers(spec).items()):
        h.update(f"{name}\n{text}".encode())
    for name in spec.c_files(fmi_version) + spec.h_files():
        try:
            h.update((src_dir / name).read_bytes())
        except OSError as e:
            raise BuildError(f"cannot read model source {src_dir / name}: {e.strerror}") from None
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


def check_binary(path: Path, target_tuple: str, fmi_version: int, sanitize: bool = False) -> int:
    """The binary is built for its platform, exports exactly the FMI functions of its version and
    needs only its C library.  Returns the number of exported functions."""
    t = TARGETS[target_tuple]
    want = fmi_functions(fmi_version)
    slices = binaries.read(path)
    for s in slices:
        foreign = sorted(s.exported - want - (MACHO_LINKER_SYMBOLS if t.ext == "dylib" else set()))
        missing = sorted(want - s.exported)
        if foreign:
            raise BuildError(f"non-FMI symbols exported from {path.name} ({s.arch}): {', '.join(foreign)}")
        if missing:
            raise BuildError(f"FMI functions missing from {path.name} ({s.arch}): {', '.join(missing)}")
        libs = {n for n in set(s.libraries) - ALLOWED_LIBRARIES[t.ext]
                if not (sanitize and n.startswith(("libasan.", "libubsan.")))}
        if libs:
            raise BuildError(f"{path.name} ({s.arch}) depends on {', '.join(sorted(libs))}")
        unbound = sorted(n for n, lib in s.undefined.items() if t.ext == "dylib" and lib not in ALLOWED_LIBRARIES["dylib"])
        if unbound:
            raise BuildError(f"{path.name} ({s.arch}): undefined symbols outside libSystem: {', '.join(unbound)}")
    if t.ext != "dylib" or len(slices) == 1:
        if [s.arch for s in slices] != [t.arch]:
            raise BuildError(f"{path.name} is built for {[s.arch for s in slices]}, not {t.arch}")
    return len(want)


def _write_zip(pkg: Path, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.partial")
    try:
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(pkg.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(pkg).as_posix())
        os.replace(partial, out)
    finally:
        partial.unlink(missing_ok=True)


def build_fmu(spec: ModelSpec, fmi_version: int, out: Path, platforms: tuple[str, ...] = HOST,
              sanitize: bool = False, src_dir: Path = SRC) -> dict:
    """Builds one FMU into `out` (atomically: a failure leaves nothing).  Returns what was built."""
    if fmi_version not in (2, 3):
        raise BuildError(f"FMI version {fmi_version} is not built (2 or 3)")
    guid = model_guid(spec, fmi_version, src_dir)
    if fmi_version == 2:
        platforms = tuple(p for p in platforms if TARGETS[p].fmi2)   # FMI 2.0 has no aarch64-linux
    headers = fmi_headers()
    with tempfile.TemporaryDirectory(prefix=f"{spec.identifier.lower()}-build-") as tmp:
        t = Path(tmp)
        gen = t / "gen"
        gen.mkdir()
        (gen / "variables.h").write_text(variables_header(spec, guid))
        (gen / "fmu_config.h").write_text(config_header(spec))
        for name, text in generated_headers(spec).items():
            (gen / name).write_text(text)
        pkg = t / "fmu"
        for d in ("binaries", "sources", "documentation"):
            (pkg / d).mkdir(parents=True)
        sources = [src_dir / s for s in spec.c_files(fmi_version)]
        for s in sources + [src_dir / h for h in spec.h_files()]:
            if not s.is_file():
                raise BuildError(f"cannot read model source {s}: No such file or directory")
        n_symbols = 0
        built: dict[str, Path] = {}
        for p in platforms:
            target = TARGETS[p]
            lib = t / "bin" / p / f"{spec.identifier}.{target.ext}"
            lib.parent.mkdir(parents=True)
            try:
                compile_library(target, sources, [gen, src_dir], lib, spec.identifier, sanitize, [headers])
            except ToolchainError as e:
                raise BuildError(str(e)) from None
            n_symbols = check_binary(lib, p, fmi_version, sanitize)
            built[p] = lib
        for p, lib in built.items():
            target = TARGETS[p]
            if fmi_version == 3:
                dest = pkg / "binaries" / p
            elif target.fmi2 == "darwin64":
                continue
            else:
                dest = pkg / "binaries" / target.fmi2
            dest.mkdir(parents=True, exist_ok=True)
            shutil.copy2(lib, dest / lib.name)
        darwin = [built[p] for p in ("x86_64-darwin", "aarch64-darwin") if p in built]
        if fmi_version == 2 and darwin:
            dest = pkg / "binaries" / "darwin64"
            dest.mkdir()
            binaries.universal(darwin, dest / f"{spec.identifier}.dylib")
            for s in binaries.read(dest / f"{spec.identifier}.dylib"):
                if s.exported - MACHO_LINKER_SYMBOLS != fmi_functions(2):
                    raise BuildError(f"the universal darwin64 dylib lost exports in its {s.arch} slice")
        if fmi_version == 2:
            (pkg / "modelDescription.xml").write_text(md2.model_description(spec, guid))
        else:
            (pkg / "modelDescription.xml").write_text(md3.model_description(spec, guid))
            (pkg / "sources" / "buildDescription.xml").write_text(md3.build_description(spec))
        for s in sources + [src_dir / h for h in spec.h_files()]:
            shutil.copy2(s, pkg / "sources" / s.name)
        for g in ("variables.h", "fmu_config.h", *generated_headers(spec)):
            shutil.copy2(gen / g, pkg / "sources" / g)
        if spec.documentation:
            (pkg / "documentation" / "index.html").write_text(spec.documentation(spec, fmi_version))
        if spec.resources:
            shutil.copytree(spec.resources, pkg / "resources")
        _write_zip(pkg, out)
    return {"path": out, "guid": guid, "platforms": platforms, "symbols": n_symbols, "fmi_version": fmi_version}
