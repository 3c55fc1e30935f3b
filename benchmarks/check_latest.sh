#!/usr/bin/env bash
# Installs the newest releases that pyproject.toml's bounds allow (ignoring the lock) into a throw-away venv
# and runs the test suite there, so that moving the lock forward is a measured step:
#
#   bash benchmarks/check_latest.sh            # newest allowed versions, then the suite
#   bash benchmarks/check_latest.sh -k planner # extra arguments go to pytest
#
# It prints what differs from requirements/test.lock before the tests. When it passes, regenerate the lock
# with `bash requirements/lock.sh --upgrade`; when it fails, the lock stays and the failure names the release
# that breaks (write it next to the bound in pyproject.toml).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=$(mktemp -d)/venv
trap 'rm -rf "$(dirname "$venv")"' EXIT
python3 -m venv "$venv"
# a new venv has nothing to keep, so pip takes the newest release within the bounds of every package
if ! "$venv/bin/pip" install -q -e '.[test]' > "$venv/../install.log" 2>&1; then
    grep -v '^WARNING: Location' "$venv/../install.log" >&2
    echo "check_latest: the newest allowed versions do not install together" >&2
    exit 2
fi
echo "newest allowed versions that differ from requirements/test.lock:"
"$venv/bin/pip" list --format=freeze 2>/dev/null | tr 'A-Z_' 'a-z-' | sort > "$venv/../now.txt"
grep -E '^[a-z0-9]' requirements/test.lock | sed 's/ *;.*//' | tr 'A-Z_' 'a-z-' | sort > "$venv/../lock.txt"
comm -23 "$venv/../now.txt" "$venv/../lock.txt" | grep -vE '^(missionplanner|pip|setuptools|wheel)==' | sed 's/^/  /' || echo "  (none)"
"$venv/bin/python" -m pytest -q -n 2 -p no:cacheprovider "$@"
