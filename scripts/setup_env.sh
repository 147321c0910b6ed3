#!/usr/bin/env bash
# Create or refresh .venv with the pinned dependencies and install uwoc_ros into it.
# Idempotent: with nothing changed it only compares two hashes and returns in about a second.
# Usage: bash scripts/setup_env.sh        (UWOC_VENV overrides the venv location)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${UWOC_VENV:-$root/.venv}"
python="${UWOC_PYTHON:-python3.11}"

if ! command -v "$python" >/dev/null 2>&1; then
    echo "setup_env: $python not found; uwoc_ros needs Python 3.11 (set UWOC_PYTHON)" >&2
    exit 1
fi

mkdir -p "$(dirname "$venv")"
# Serialise concurrent set-ups (parallel test runs, several launch scripts at once).
exec 9>"$root/.setup_env.lock"
flock 9

hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -c1-16; }

if [ ! -x "$venv/bin/python" ]; then
    echo "setup_env: creating $venv" >&2
    "$python" -m venv "$venv"
fi

req_hash="$(hash_of "$root/requirements.txt")"
if [ "$(cat "$venv/.uwoc_requirements" 2>/dev/null)" != "$req_hash" ]; then
    echo "setup_env: installing pinned requirements (about 40 s on first use)" >&2
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade 'pip==24.3.1'
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$root/requirements.txt"
    echo "$req_hash" > "$venv/.uwoc_requirements"
fi

pkg_files=$(cd "$root" && find setup.py setup.cfg package.xml resource config foxglove launch uwoc_ros \
    -type f ! -name '*.pyc' 2>/dev/null | sort)
pkg_hash="$(cd "$root" && hash_of $pkg_files)"
if [ "$(cat "$venv/.uwoc_package" 2>/dev/null)" != "$pkg_hash" ]; then
    echo "setup_env: installing uwoc_ros into $venv" >&2
    # `pip install .` (not -e) so that the package lands in the ament index.
    build_dir="$(mktemp -d)"
    cp -r "$root/setup.py" "$root/setup.cfg" "$root/package.xml" "$root/resource" \
        "$root/config" "$root/foxglove" "$root/launch" "$root/uwoc_ros" "$build_dir/"
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
        --no-build-isolation --force-reinstall "$build_dir" >/dev/null
    rm -rf "$build_dir"
    echo "$pkg_hash" > "$venv/.uwoc_package"
fi
