#!/usr/bin/env bash
# Developer loop: build one or more core modules in their own build folder and drop the
# extension next to the Python sources, so `PYTHONPATH=src python -m pytest` sees them.
#   scripts/dev-build.sh dem        -> build/dev-dem,  src/powderstream/_core/_dem*.so
#   scripts/dev-build.sh cfd common
# Separate build folders per layer let several people build different layers at once.
# Users and CI install with `pip install .` instead.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-$root/.venv/bin/python}
[ $# -gt 0 ] || set -- common dem cfd coupling
for layer in "$@"; do
  bdir=$root/build/dev-$layer
  cmake -S "$root" -B "$bdir" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DPython_EXECUTABLE="$py" >/dev/null
  cmake --build "$bdir" --target "_$layer" -j 2
  # copy then rename: a new inode, so processes that have the old module loaded keep their
  # mapping (cp over a loaded .so kills them with SIGBUS)
  for so in "$bdir"/_"$layer".*.so; do
    tmp="$root/src/powderstream/_core/.$(basename "$so").tmp"
    cp -f "$so" "$tmp"
    mv -f "$tmp" "$root/src/powderstream/_core/$(basename "$so")"
  done
done
