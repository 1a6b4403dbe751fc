#!/usr/bin/env bash
# A Python environment of the project's: a virtual environment of its own, outside the clone,
# with a requirements file installed from PyPI under pip's hash checking (again only when
# that file changes). Prints the environment's python.
#
#   scripts/python-env.sh         the tests' environment (${NAVONE_PYTHON_ENV:-$HOME/.cache/navone-python}):
#                                 python/requirements.txt, then this checkout's python/ package
#   scripts/python-env.sh torch   the benches' PyTorch side (${NAVONE_TORCH_ENV:-$HOME/.cache/navone-torch}):
#                                 bench/requirements.txt (PyTorch, sentence-transformers; about 6 GB,
#                                 PyPI's torch wheel brings CUDA's libraries), for
#                                 NAVONE_TORCH_PYTHON=$(scripts/python-env.sh torch) navone-planner bench model
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-tests}" in
  tests) env_dir="${NAVONE_PYTHON_ENV:-$HOME/.cache/navone-python}"; requirements=python/requirements.txt ;;
  torch) env_dir="${NAVONE_TORCH_ENV:-$HOME/.cache/navone-torch}"; requirements=bench/requirements.txt ;;
  *) echo "usage: scripts/python-env.sh [tests|torch] (got ${1@Q})" >&2; exit 2 ;;
esac
py="$env_dir/bin/python"
if [ ! -x "$py" ]; then
  echo "making the Python environment $env_dir" >&2
  python3 -m venv "$env_dir"
fi
stamp="$env_dir/navone-requirements.sha256"
want=$(sha256sum "$requirements" | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "installing $requirements from PyPI into $env_dir (sha256-checked)" >&2
  "$py" -m pip install --quiet --disable-pip-version-check --require-hashes \
    --only-binary=:all: -r "$requirements" >&2 ||
    { echo "error: installing $requirements failed (see above)" >&2; exit 1; }
  echo "$want" > "$stamp"
fi
if [ "${1:-tests}" = tests ]; then
  "$py" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
    ./python >&2 || { echo "error: installing ./python failed (see above)" >&2; exit 1; }
fi
echo "$py"
