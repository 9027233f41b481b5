# Debian packages for scripts/setup.sh (sourced by it, and by tests/test_setup_apt.py): apt-get as root
# (through sudo when not root) that, beside another apt-get or dpkg, waits for its locks instead of
# stopping at once, says that it waits, and gives up after APT_LOCK_WAIT seconds (default 600).
#   install: apt's own wait, -o DPkg::Lock::Timeout=N (the dpkg lock /var/lib/dpkg/lock-frontend);
#   update:  its lock is /var/lib/apt/lists/lock, which apt 2.6 (Debian 12) does not wait for even
#            with that option (it is passed all the same): retried every APT_LOCK_POLL s until then.
# Expects say (message to stderr); defines as_root, apt_get, apt_install.
APT_LOCK_WAIT="${APT_LOCK_WAIT:-600}"
APT_LOCK_POLL="${APT_LOCK_POLL:-2}"

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else return 1; fi; }

apt_lock_error() {  # apt_lock_error TEXT: is TEXT apt's report of a lock another process holds?
  grep -qE "Could not get lock|Unable to acquire the dpkg frontend lock|Unable to lock (the )?(administration )?directory" <<<"$1"
}

apt_get() {  # apt_get ARGS...: as_root apt-get ARGS (stdout discarded), waiting for the package manager's locks
  local start=$SECONDS waiting=0 err left
  while :; do
    left=$(( APT_LOCK_WAIT - (SECONDS - start) ))
    [ "$left" -gt 0 ] || left=0
    # the first try does not wait: a held lock is then said before apt waits for it
    if err=$(as_root apt-get -o DPkg::Lock::Timeout="$(( waiting ? left : 0 ))" "$@" 2>&1 >/dev/null); then
      [ -z "$err" ] || printf '%s\n' "$err" >&2
      [ "$waiting" = 0 ] || say "the lock is free: apt-get $1 done after $(( SECONDS - start )) s"
      return 0
    fi
    if apt_lock_error "$err" && [ "$left" -gt 0 ]; then
      if [ "$waiting" = 0 ]; then
        say "another package manager is running ($(grep -m1 -E 'lock' <<<"$err" | sed 's/^E: //')); waiting up to ${APT_LOCK_WAIT} s for it to finish (APT_LOCK_WAIT sets how long)"
        waiting=1
        continue   # install: apt itself waits now
      fi
      sleep "$APT_LOCK_POLL"
      continue
    fi
    printf '%s\n' "$err" >&2
    if apt_lock_error "$err"; then say "gave up waiting for the package manager's lock after ${APT_LOCK_WAIT} s"; fi
    return 1
  done
}

apt_install() {  # apt_install PKG...: Debian packages, when allowed and possible
  [ "${SKIP_APT:-0}" != 1 ] && command -v apt-get >/dev/null || return 1
  export DEBIAN_FRONTEND=noninteractive
  apt_get update -qq && apt_get install -y -qq --no-install-recommends "$@"
}
