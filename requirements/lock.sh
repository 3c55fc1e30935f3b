#!/usr/bin/env bash
# Regenerates the committed locks from pyproject.toml with uv (pip install uv). One universal lock per
# install: every Python the project supports (>= 3.11) resolves from it, with markers where versions fork.
# test.lock is resolved first; runtime.lock is constrained to it, so both pin the same versions.
# Pass --upgrade to move every pin to the newest release the bounds allow (then run benchmarks/check_latest.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
common=(--universal --python-version 3.11 --custom-compile-command "bash requirements/lock.sh" "$@")
uv pip compile pyproject.toml --extra test "${common[@]}" -o requirements/test.lock
uv pip compile pyproject.toml -c requirements/test.lock "${common[@]}" -o requirements/runtime.lock
