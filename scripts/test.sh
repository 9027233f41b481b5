#!/usr/bin/env bash
# Set up (scripts/setup.sh: .venv/ and the Debian packages), then run the whole test suite with the
# project's environment (this is what CI runs), on every core: pytest-xdist with one worker per CPU
# (TEST_WORKERS=N to choose, 0 for one process), each test file on one worker (--dist loadfile: a
# file's module fixtures are made once). Extra arguments go to pytest. docs/testing.md.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m pytest -q -n "${TEST_WORKERS:-auto}" --dist loadfile "$@"
