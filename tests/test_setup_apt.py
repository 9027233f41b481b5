"""scripts/setup.sh beside another package manager (issue 21), with the real apt-get and the real locks.

Another process holds apt's locks as apt-get and dpkg do (fcntl, whole file): the dpkg frontend lock
``/var/lib/dpkg/lock-frontend`` (install) and the package lists' ``/var/lib/apt/lists/lock``
(update).  setup.sh, asked to install a Debian package, says that it waits, waits, and goes on once
the locks are free; when they are not freed within APT_LOCK_WAIT s it fails with its message.

What setup.sh runs is real and harmless: ``chromium`` is hidden from PATH (so setup.sh wants it;
it is installed: apt has nothing to do), and APT_CONFIG points apt at an empty sources list with
list clean-up and the cache files off, so that ``apt-get update`` fetches nothing and changes no list.
Needs root (apt's locks are root's), as CI runs.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DPKG_LOCK = Path("/var/lib/dpkg/lock-frontend")
LISTS_LOCK = Path("/var/lib/apt/lists/lock")
HOLDER = """
import fcntl, os, sys, time
plan = [(p, float(s)) for p, s in zip(sys.argv[1::2], sys.argv[2::2])]
fds = {}
for p, _ in plan:
    fds[p] = os.open(p, os.O_RDWR)
    fcntl.lockf(fds[p], fcntl.LOCK_EX | fcntl.LOCK_NB)   # as apt: F_SETLK on the whole file
print("held", flush=True)
t0 = time.monotonic()
for p, s in sorted(plan, key=lambda x: x[1]):
    time.sleep(max(0.0, s - (time.monotonic() - t0)))
    os.close(fds[p])                                     # releases the lock
"""


@pytest.fixture
def machine(tmp_path: Path) -> dict[str, str]:
    """The environment setup.sh runs in: PATH without chromium, no cargo (HOME), the project's venv
    behind a wrapper whose stamp is current (so setup.sh installs no Python package), a harmless apt."""
    if os.geteuid() != 0:
        pytest.fail("this test holds apt's locks and runs apt-get: it needs root (CI runs as root)")
    if not DPKG_LOCK.exists() or not LISTS_LOCK.exists():
        pytest.fail(f"{DPKG_LOCK} or {LISTS_LOCK} is missing: not a Debian machine with apt")
    farm = tmp_path / "bin"
    farm.mkdir()
    for d in ("/usr/local/sbin", "/usr/local/bin", "/usr/sbin", "/usr/bin", "/sbin", "/bin"):
        if Path(d).is_dir():
            for p in Path(d).iterdir():
                if p.name != "chromium" and not (farm / p.name).exists():
                    (farm / p.name).symlink_to(p)
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / "bin" / "python").write_text(f'#!/bin/sh\nexec "{ROOT / ".venv" / "bin" / "python"}" "$@"\n')
    (venv / "bin" / "python").chmod(0o755)
    stamp = b"".join((ROOT / f).read_bytes() for f in ("requirements.txt", "pyproject.toml", "setup.py"))
    (venv / ".tailsitter-setup.sha256").write_text(hashlib.sha256(stamp).hexdigest() + "\n")
    apt = tmp_path / "apt"
    (apt / "parts").mkdir(parents=True)
    (apt / "sources.list").write_text("")
    (apt / "apt.conf").write_text(f'Dir::Etc::sourcelist "{apt / "sources.list"}";\n'
                                  f'Dir::Etc::sourceparts "{apt / "parts"}";\n'
                                  'APT::Get::List-Cleanup "false";\nDir::Cache::pkgcache "";\n'
                                  'Dir::Cache::srcpkgcache "";\n')
    home = tmp_path / "home"
    home.mkdir()
    return {"PATH": str(farm), "HOME": str(home), "VENV": str(venv), "APT_CONFIG": str(apt / "apt.conf"),
            "APT_LOCK_POLL": "0.2", "LANG": "C.UTF-8"}


def _hold(*plan: tuple[Path, float]) -> subprocess.Popen:
    args = [a for p, s in plan for a in (str(p), str(s))]
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, *args], stdout=subprocess.PIPE, text=True)
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held", "the locks could not be taken"
    return holder


def _setup(env: dict[str, str], wait: float) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.monotonic()
    r = subprocess.run(["bash", "scripts/setup.sh"], cwd=ROOT, env={**env, "APT_LOCK_WAIT": str(wait)},
                       capture_output=True, text=True, timeout=120)
    return r, time.monotonic() - t0


def test_setup_without_another_package_manager_does_not_wait(machine: dict[str, str]) -> None:
    """The control: nothing holds a lock; setup.sh asks apt for chromium (hidden from PATH) at once."""
    r, took = _setup(machine, 30)
    assert r.returncode == 0, r.stderr
    assert "waiting" not in r.stderr and took < 20, (took, r.stderr)


def test_setup_waits_for_the_locks_of_another_package_manager(machine: dict[str, str]) -> None:
    """The lists lock is held 1.5 s (apt-get update waits for it), the dpkg lock 3 s (install waits,
    through apt's DPkg::Lock::Timeout): setup.sh says so, twice, and succeeds after the holder is gone."""
    holder = _hold((LISTS_LOCK, 1.5), (DPKG_LOCK, 3.0))
    try:
        r, took = _setup(machine, 60)
    finally:
        holder.wait(timeout=30)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "waiting up to 60 s" in ln]
    assert len(lines) == 2, r.stderr
    assert f"Could not get lock /var/lib/apt/lists/lock. It is held by process {holder.pid}" in lines[0], lines[0]
    assert "/var/lib/dpkg/lock-frontend" in lines[1], lines[1]
    assert r.stderr.count("the lock is free") == 2, r.stderr
    assert took >= 2.9, f"setup.sh was done after {took:.1f} s, before the dpkg lock was released (3 s)"


def test_setup_gives_up_with_its_message_when_the_lock_stays_held(machine: dict[str, str]) -> None:
    holder = _hold((DPKG_LOCK, 60.0))
    try:
        r, took = _setup(machine, 2)
    finally:
        holder.kill()
        holder.wait(timeout=10)
    assert r.returncode == 1, r.stderr
    assert "waiting up to 2 s" in r.stderr and "gave up waiting for the package manager's lock after 2 s" in r.stderr
    assert "setup: could not install Debian packages: chromium (run as root or with sudo, or SKIP_APT=1)" in r.stderr
    assert 1.9 <= took < 30, took
