#!/usr/bin/env bash
# Create .venv from scratch (Python 3.11), install the pinned requirements, make the repository
# importable as the package `jewel_mirror`, install the npm tools the tests use, copy three.js
# from the pinned npm package into the runtime mirror's page (runtime/vendor/), and install
# Debian's chromium (the real browser the runtime's tests and headless command use) where missing.
#
#   bash tools/setup.sh [VERSION ...]     e.g.  bash tools/setup.sh 4.2 5.0
#
# Each VERSION other than 4.5 (the development Blender, in .venv) also gets a venv of its own,
# .venv-VERSION: the same pins with requirements.txt's bpy line replaced by the one in
# requirements-bpyMAJORMINOR.txt (requirements-bpy42.txt for 4.2), for the version matrix
# (`make test`, `make test BPY=4.2`).
# Idempotent: a present, complete environment (its stamp: the hash of its requirements) is kept.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null || PYTHON=python3
MAIN_BPY=4.5

# make_venv DIR REQUIREMENTS...: DIR from scratch unless its stamp matches the requirements
make_venv() {
  local dir=$1
  shift
  local stamp=$dir/.requirements.sha256 want
  want=$(cat "$@" | sha256sum | cut -d' ' -f1)
  if [ ! -x "$dir/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    echo "setup: creating $dir with $($PYTHON --version) ($*)"
    rm -rf "$dir"
    "$PYTHON" -m venv "$dir"
    "$dir/bin/python" -m pip install --quiet --upgrade pip
    local args=() req
    for req in "$@"; do args+=(-r "$req"); done
    "$dir/bin/python" -m pip install --quiet "${args[@]}"
    echo "$want" > "$stamp"
  fi
  local site
  site=$("$dir/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  ln -sfn "$(pwd)" "$site/jewel_mirror"
}

make_venv .venv requirements.txt
versions=()
for version in "$@"; do
  [ "$version" = "$MAIN_BPY" ] && continue
  req=requirements-bpy${version//./}.txt
  if [ ! -f "$req" ]; then
    echo "setup: no $req: Blender versions with a venv are $MAIN_BPY and" \
      "$(ls requirements-bpy*.txt 2>/dev/null | sed -E 's/requirements-bpy([0-9])([0-9]+)\.txt/\1.\2/' | xargs)" >&2
    exit 2
  fi
  # the project's pins without its bpy line, then this version's bpy (and any pin of its own)
  mkdir -p .venv/.bpy-versions
  grep -v '^bpy==' requirements.txt > ".venv/.bpy-versions/requirements-without-bpy.txt"
  make_venv ".venv-$version" .venv/.bpy-versions/requirements-without-bpy.txt "$req"
  versions+=("$version")
done
# byte-compile the package: with PYTHONDONTWRITEBYTECODE set (as on these machines) Python
# never writes its .pyc, and every headless process (each batch worker, each CLI call)
# compiled the package again, ~0.1 s (they are git-ignored and left out of the extension zip)
.venv/bin/python -m compileall -q -j 0 -x '/(\.venv[^/]*|node_modules|\.git|out|build|dist)/' . >/dev/null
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
for dir in .venv ${versions[@]+"${versions[@]/#/.venv-}"}; do
  "$dir/bin/python" -c "import jewel_mirror, bpy, numpy; print('setup: ok, $dir: Blender', bpy.app.version_string, 'numpy', numpy.__version__)"
done
