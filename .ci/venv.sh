#!/usr/bin/env bash
# Creates (once) and prints the path of a Python >= 3.12 virtual environment with lerobot-jiti and
# everything its tests need. The venv lives outside the repository, keyed on the dependency files, so a
# clean checkout reuses it; the project itself is re-installed (editable, no deps) into it every time.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

find_python() {
    local candidate
    for candidate in "${LEROBOT_JITI_PYTHON:-}" python3.12 python3.13 \
        "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python3.12 /root/.pyenv/versions/3.12*/bin/python3.12; do
        [ -n "$candidate" ] || continue
        if command -v "$candidate" >/dev/null 2>&1 &&
            "$candidate" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' 2>/dev/null; then
            command -v "$candidate"
            return 0
        fi
    done
    return 1
}

python_bin="$(find_python)" || {
    echo "error: lerobot-jiti needs Python >= 3.12 (lerobot 0.6). Install it (e.g. 'pyenv install 3.12')" \
        "or point LEROBOT_JITI_PYTHON at one." >&2
    exit 1
}
key="$(cat "$repo/pyproject.toml" "$repo/.ci/venv.sh" | sha256sum | cut -c1-16)"
venv="${LEROBOT_JITI_VENV:-$HOME/.cache/lerobot-jiti/venv-$key}"
# One caller at a time per venv (the quickstart in one terminal, the tests in another): a second caller waits
# here instead of deleting the venv the first is still building, or running pip beside it. Released at exit.
mkdir -p "$(dirname "$venv")"
exec 9>"$venv.lock"
if command -v flock >/dev/null 2>&1; then
    flock 9
fi
if [ ! -f "$venv/.complete" ]; then
    echo "Creating $venv with $python_bin (first run only: several GB of wheels, ~10 min)" >&2
    rm -rf "$venv"
    "$python_bin" -m venv "$venv"
    "$venv/bin/pip" install --quiet --upgrade pip setuptools wheel >&2
    "$venv/bin/pip" install --quiet -e "$repo[test,libero,robot,groot]" >&2
    touch "$venv/.complete"
fi
"$venv/bin/pip" install --quiet --no-deps --no-build-isolation -e "$repo" >&2
echo "$venv"
