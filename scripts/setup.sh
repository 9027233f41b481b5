#!/usr/bin/env bash
# Set-up on a fresh Debian machine: the pinned Python packages and, for the browser tests, Debian's
# chromium (playwright drives it; `playwright install` is not used) and valgrind. Idempotent.
# SKIP_APT=1 skips the Debian packages (the demo does not need them).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v gcc >/dev/null || { echo "setup: gcc is required to build the FMU (apt-get install gcc)" >&2; exit 1; }
python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore -r requirements.txt
# Debian packages the tests use: chromium (browser tests), valgrind (memcheck of a full scenario).
need=""
if [ "${SKIP_APT:-0}" != 1 ] && ! command -v chromium >/dev/null 2>&1; then need="$need chromium"; fi
if [ "${SKIP_APT:-0}" != 1 ] && ! command -v valgrind >/dev/null 2>&1; then need="$need valgrind"; fi
if [ -n "$need" ]; then
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  # shellcheck disable=SC2086
  $SUDO apt-get install -y -qq --no-install-recommends $need >/dev/null
fi
