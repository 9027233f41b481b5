#!/usr/bin/env bash
# Set-up on a fresh Debian machine, into the project's own virtual environment .venv/ (PEP 668: nothing
# is installed into the system's or the user's site-packages):
#   1. a Python >= 3.11 ($PYTHON if set, else the first of python3.13 ... python3 on PATH, /usr/bin/python3);
#   2. .venv/ created with it (once), the pinned packages of requirements.txt installed into it, and
#      this checkout installed in editable mode (console scripts tailsitter-fmu, tailsitter-viewer);
#      a stamp of requirements.txt and pyproject.toml makes a re-run with nothing changed a no-op;
#   3. Debian packages the tests use (chromium for the browser tests, valgrind, the cross toolchains
#      and wine/qemu for the every-platform build and its tests), unless SKIP_APT=1; beside another
#      apt-get or dpkg it waits for their locks, up to APT_LOCK_WAIT s (default 600; scripts/apt.sh);
#   4. the Rust FMI importer fmi-sim for the importer tests, when cargo exists (and not with SKIP_APT=1).
# Scripts then run .venv/bin/python. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${VENV:-.venv}"

say() { echo "setup: $*" >&2; }
die() { say "$*"; exit 1; }
# as_root, apt_install: apt-get that waits for another package manager's locks (APT_LOCK_WAIT s)
source scripts/apt.sh

command -v gcc >/dev/null || die "gcc is required to build the FMU (Debian: apt-get install gcc)"

# --- 1. a Python >= 3.11 --------------------------------------------------------------------------
version_ok() { "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' 2>/dev/null; }
PY=""
if [ -n "${PYTHON:-}" ]; then  # the user's choice, and only that
  PY=$(command -v "$PYTHON" 2>/dev/null) || die "PYTHON=$PYTHON: no such program"
  version_ok "$PY" || die "PYTHON=$PYTHON is not a Python 3.11 or newer"
else
  for cand in python3.13 python3.12 python3.11 python3 /usr/bin/python3; do
    p=$(command -v "$cand" 2>/dev/null) || continue
    if version_ok "$p"; then PY="$p"; break; fi
  done
  [ -n "$PY" ] || die "no Python 3.11 or newer found (tried python3.13 ... python3, /usr/bin/python3; or set PYTHON=...); Debian 12: apt-get install python3"
fi
pyver=$("$PY" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')

# --- 2. the virtual environment -------------------------------------------------------------------
venv_ok() { [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c 'import sys; sys.exit(0 if sys.prefix != sys.base_prefix else 1)' 2>/dev/null; }
if ! venv_ok; then
  if ! "$PY" -c 'import venv, ensurepip' 2>/dev/null; then
    say "$PY has no working venv module; installing Debian's python$pyver-venv"
    apt_install "python$pyver-venv" || die "$PY cannot create a virtual environment: the venv/ensurepip modules are missing (Debian: apt-get install python$pyver-venv, or python3-venv)"
  fi
  rm -rf "$VENV"
  say "creating $VENV with $PY (Python $pyver)"
  "$PY" -m venv "$VENV" || die "$PY -m venv $VENV failed (Debian: apt-get install python$pyver-venv)"
fi
VPY="$VENV/bin/python"
stamp="$VENV/.tailsitter-setup.sha256"
want=$(cat requirements.txt pyproject.toml setup.py | "$VPY" -c 'import hashlib, sys; print(hashlib.sha256(sys.stdin.buffer.read()).hexdigest())')
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  say "$VENV is up to date (requirements.txt unchanged)"
else
  say "installing the pinned packages of requirements.txt into $VENV"
  "$VPY" -m pip install --quiet --disable-pip-version-check -r requirements.txt
  # this checkout, editable: the console scripts, and the package importable from anywhere
  "$VPY" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
  echo "$want" > "$stamp"
fi

# --- 3. Debian packages the tests use -------------------------------------------------------------
need=""
command -v chromium >/dev/null 2>&1 || need="$need chromium"   # browser tests
command -v valgrind >/dev/null 2>&1 || need="$need valgrind"   # memcheck of a full scenario
# every platform's binary (`python build.py`) and what runs them: the mingw cross compiler (win64
# DLLs), wine64 (runs them), qemu-user and the aarch64 C library (run the aarch64-linux binary),
# libclang (bindgen, to build the Rust importer fmi-sim); zig (macOS, aarch64-linux) is PyPI's ziglang
command -v x86_64-w64-mingw32-gcc >/dev/null 2>&1 || need="$need gcc-mingw-w64-x86-64"
{ command -v wine64 >/dev/null 2>&1 || [ -x /usr/lib/wine/wine64 ]; } || need="$need wine64"
command -v qemu-aarch64 >/dev/null 2>&1 || need="$need qemu-user"
[ -e /usr/aarch64-linux-gnu/lib/ld-linux-aarch64.so.1 ] || need="$need libc6-arm64-cross"
# (libclang itself, libclang-N.so.N or libclang.so.N: not libclang-cpp, which some images carry alone)
compgen -G "/usr/lib/*-linux-gnu/libclang-[0-9]*.so.*" >/dev/null || compgen -G "/usr/lib/*-linux-gnu/libclang.so.*" >/dev/null \
  || need="$need libclang1"
if [ -n "$need" ]; then
  if [ "${SKIP_APT:-0}" = 1 ]; then
    say "SKIP_APT=1: not installing Debian packages:$need (the tests need them; the demo does not)"
  else
    # shellcheck disable=SC2086
    apt_install $need || die "could not install Debian packages:$need (run as root or with sudo, or SKIP_APT=1)"
  fi
fi

# --- 4. the Rust importer fmi-sim (crates.io), when Rust is installed ------------------------------
# A debug build (~3 min on 2 cores; a release build ~5 min) into a cache kept between runs on the same
# machine; tests/test_importers.py looks for it there and says why it skips when cargo is absent.
FMI_SIM_VERSION=0.7.0
FMI_SIM_ROOT="${TAILSITTER_TOOLS:-$HOME/.cache/tailsitter-fmu}/fmi-sim"
CARGO="$(command -v cargo || true)"
[ -n "$CARGO" ] || { [ -x "$HOME/.cargo/bin/cargo" ] && CARGO="$HOME/.cargo/bin/cargo"; } || true
# (cargo's own record of what it installed there: fmi-sim's --version exits non-zero)
if [ "${SKIP_APT:-0}" != 1 ] && [ -n "$CARGO" ] && ! { [ -x "$FMI_SIM_ROOT/bin/fmi-sim" ] \
     && grep -q "fmi-sim $FMI_SIM_VERSION " "$FMI_SIM_ROOT/.crates.toml" 2>/dev/null; }; then
  say "building the Rust importer fmi-sim $FMI_SIM_VERSION with cargo (once per machine, ~3 min)"
  BINDGEN_EXTRA_CLANG_ARGS="-I$(gcc -print-file-name=include)" \
    "$CARGO" install --quiet --debug --locked --root "$FMI_SIM_ROOT" "fmi-sim@$FMI_SIM_VERSION"
fi
