#!/usr/bin/env bash
# The Python environment the package's tests run in: a virtual environment of its own,
# outside the clone (${NAVONE_PYTHON_ENV:-$HOME/.cache/navone-python}), with
# python/requirements.txt installed from PyPI under pip's hash checking (again only when
# that file changes), then this checkout's python/ package. Prints the environment's python.
set -euo pipefail
cd "$(dirname "$0")/.."
env_dir="${NAVONE_PYTHON_ENV:-$HOME/.cache/navone-python}"
py="$env_dir/bin/python"
if [ ! -x "$py" ]; then
  echo "making the Python environment $env_dir" >&2
  python3 -m venv "$env_dir"
fi
stamp="$env_dir/navone-requirements.sha256"
want=$(sha256sum python/requirements.txt | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "installing python/requirements.txt from PyPI into $env_dir (sha256-checked)" >&2
  "$py" -m pip install --quiet --disable-pip-version-check --require-hashes \
    --only-binary=:all: -r python/requirements.txt >&2 ||
    { echo "error: installing python/requirements.txt failed (see above)" >&2; exit 1; }
  echo "$want" > "$stamp"
fi
"$py" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
  ./python >&2 || { echo "error: installing ./python failed (see above)" >&2; exit 1; }
echo "$py"
