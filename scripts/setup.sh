#!/usr/bin/env bash
# Installs everything a fresh Debian 12 machine (Rust 1.95, Python 3.11) lacks
# for building, testing and running this workspace. Idempotent: a second run
# only checks.
#   - Debian packages: libclang-dev (the `fmi` crate runs bindgen at build time),
#     gcc and valgrind (the C host and the leak checks of the FMU tests).
#   - A Python venv in .venv with the exact versions of python/requirements.txt
#     (FMPy, filterpy, pythonfmu, numpy, scipy) for the cross-checks.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

need_apt=()
for pkg in libclang-dev gcc valgrind; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need_apt+=("$pkg")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${need_apt[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

venv="$root/.venv"
stamp="$venv/.requirements.sha256"
want="$(sha256sum python/requirements.txt | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setup: creating Python venv in .venv from python/requirements.txt"
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install -q --upgrade pip==24.3.1
  "$venv/bin/python" -m pip install -q -r python/requirements.txt
  echo "$want" > "$stamp"
fi
echo "setup: ok (venv: $venv)"
