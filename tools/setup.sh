#!/usr/bin/env bash
# Create .venv from scratch (Python 3.11), install the pinned requirements, make the repository
# importable as the package `jewel_mirror`, install the npm tools the tests use, copy three.js
# from the pinned npm package into the runtime mirror's page (runtime/vendor/), and install
# Debian's chromium (the real browser the runtime's tests and headless command use) where missing.
# Idempotent: a present, complete environment is kept.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null || PYTHON=python3
stamp=.venv/.requirements.sha256
want=$(sha256sum requirements.txt | cut -d' ' -f1)
if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setup: creating .venv with $($PYTHON --version)"
  "$PYTHON" -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -r requirements.txt
  echo "$want" > "$stamp"
fi
site=$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
ln -sfn "$(pwd)" "$site/jewel_mirror"
# byte-compile the package: with PYTHONDONTWRITEBYTECODE set (as on these machines) Python
# never writes its .pyc, and every headless process (each batch worker, each CLI call)
# compiled the package again, ~0.1 s (they are git-ignored and left out of the extension zip)
.venv/bin/python -m compileall -q -j 0 -x '/(\.venv|node_modules|\.git|out|build|dist)/' . >/dev/null
if [ -f package.json ] && command -v npm >/dev/null; then
  if [ ! -d node_modules ] || [ package.json -nt node_modules ]; then
    echo "setup: installing npm tools (package.json)"
    npm install --silent --no-audit --no-fund
    touch node_modules
  fi
fi
# the page imports three.js from runtime/vendor/three (the installed extension carries it):
# build/three.module.js as three.module.js, examples/jsm/ as addons/
if [ -d node_modules/three ]; then
  for pair in build/three.module.js:three.module.js LICENSE:LICENSE \
              examples/jsm/loaders/GLTFLoader.js:addons/loaders/GLTFLoader.js \
              examples/jsm/utils/BufferGeometryUtils.js:addons/utils/BufferGeometryUtils.js \
              examples/jsm/loaders/RGBELoader.js:addons/loaders/RGBELoader.js \
              examples/jsm/loaders/EXRLoader.js:addons/loaders/EXRLoader.js \
              examples/jsm/libs/fflate.module.js:addons/libs/fflate.module.js; do
    src="node_modules/three/${pair%%:*}" dst="runtime/vendor/three/${pair##*:}"
    if [ ! -f "$dst" ] || [ "$src" -nt "$dst" ]; then
      mkdir -p "$(dirname "$dst")"
      cp -p "$src" "$dst"
    fi
  done
fi
if ! command -v chromium >/dev/null && [ -z "${JEWEL_MIRROR_CHROMIUM:-}" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing Debian's chromium (the runtime mirror's browser)"
    apt-get install -y -qq chromium >/dev/null 2>&1 || \
      { apt-get update -qq >/dev/null && apt-get install -y -qq chromium >/dev/null; }
  else
    echo "setup: chromium is missing: install Debian's chromium (sudo apt-get install chromium) or set JEWEL_MIRROR_CHROMIUM"
  fi
fi
.venv/bin/python -c "import jewel_mirror, bpy, numpy; print('setup: ok, Blender', bpy.app.version_string, 'numpy', numpy.__version__)"
