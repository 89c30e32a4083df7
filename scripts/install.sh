#!/usr/bin/env bash
# Installs everything the platform needs on a fresh Debian machine: system packages (when run
# as root), the Python virtual environment in .venv, and the project in editable mode.
set -euo pipefail
cd "$(dirname "$0")/.."

# chromium: Debian's browser, for the dashboard's end-to-end tests (never a downloaded one)
APT_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 ffmpeg chromium)
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
  missing=()
  for p in "${APT_PACKAGES[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    echo "installing system packages: ${missing[*]}"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
  fi
fi

PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
[ -x .venv/bin/python ] || "$PY" -m venv .venv
PIP=(.venv/bin/pip install -q --disable-pip-version-check)
[ -d /opt/wheels ] && PIP+=(--find-links /opt/wheels)
"${PIP[@]}" --upgrade pip setuptools wheel >/dev/null
"${PIP[@]}" torch==2.13.0
"${PIP[@]}" -e ".[dev]"

# the dashboard's packages (web/package-lock.json), when npm is there and the lock changed
if command -v npm >/dev/null; then
  if [ ! web/node_modules/.package-lock.json -nt web/package-lock.json ]; then
    (cd web && npm ci --no-audit --no-fund --loglevel=error)
  fi
else
  echo "warning: npm not found; the web dashboard (web/) needs Node.js >= 20.19 and npm" >&2
fi
touch .venv/.installed
echo "installed: .venv/bin/grip"
