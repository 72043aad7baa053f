#!/usr/bin/env bash
# Create (or reuse) the local virtualenv .venv with the full stack.
# torch is pinned and installed FIRST: an unpinned torch pulls a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
# Offscreen MuJoCo rendering (Ant maze, robosuite) needs an OpenGL library: OSMesa (software,
# any machine). Installed here when we can (root + apt-get); otherwise one line says what to do.
if ! ldconfig -p 2>/dev/null | grep 'libOSMesa\.so' >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    { apt-get install -y -qq libosmesa6 || { apt-get update -qq && apt-get install -y -qq libosmesa6; }; } \
      >/dev/null 2>&1 || echo "bootstrap: could not apt-get install libosmesa6; MuJoCo rendering tests will fail" >&2
  else
    echo "bootstrap: for MuJoCo rendering install OSMesa (Debian/Ubuntu: sudo apt-get install libosmesa6) or a GPU EGL driver" >&2
  fi
fi
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.initsets-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
  .venv/bin/python -m pip install -q "torch==2.13.0"
  .venv/bin/python -m pip install -q -e ".[all,test]"
  touch "$stamp"
fi
