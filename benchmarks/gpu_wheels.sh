#!/usr/bin/env bash
# Wheels of objnav's base dependencies that the device machines' image lacks (it has Python
# 3.12 with torch, numpy, scipy, matplotlib, imageio, typer, rich, tqdm, PyYAML), at the
# versions this checkout's .venv holds, into .whl/ (git-ignored) for benchmarks/gpu_check.sh:
#
#   bash benchmarks/gpu_wheels.sh        # here, about a minute
#   device run: carry [".whl", "data/objnav_v2"], command "bash benchmarks/gpu_check.sh"
#
# scikit-fmm has no binary wheel for CPython 3.12 on the index, so it is built here with a
# local Python 3.12 (PY312=/path/to/python3.12 to name one). Nothing can be fetched there.
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
[ -x .venv/bin/python ] || { echo ".venv missing: run make install first" >&2; exit 2; }
py312=""
for candidate in ${PY312:-} python3.12 "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python; do
  if "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' 2>/dev/null; then
    py312=$candidate; break
  fi
done
[ -n "$py312" ] || { echo "no Python 3.12 here to build scikit-fmm's wheel (set PY312)" >&2; exit 2; }
binary=(embreex trimesh gymnasium farama-notifications pygltflib dataclasses-json marshmallow deprecated)
pins=$(.venv/bin/python - "${binary[@]}" scikit-fmm <<'PY'
import importlib.metadata as m, sys
print(" ".join(f"{name}=={m.version(name)}" for name in sys.argv[1:]))
PY
)
read -r -a pinned <<< "$pins"
mkdir -p .whl
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
  --platform manylinux2014_x86_64 -d .whl "${pinned[@]:0:${#binary[@]}}"
"$py312" -m pip wheel -q --no-deps "${pinned[-1]}" -w .whl
ls -la .whl
du -sh .whl
