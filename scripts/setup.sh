#!/usr/bin/env bash
# Set-up on a fresh Debian machine: the pinned Python packages and, for the browser tests, Debian's
# chromium (playwright drives it; `playwright install` is not used). Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v gcc >/dev/null || { echo "setup: gcc is required to build the FMU (apt-get install gcc)" >&2; exit 1; }
python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore -r requirements.txt
if [ "${SKIP_CHROMIUM:-0}" != 1 ] && ! command -v chromium >/dev/null 2>&1; then
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
