#!/usr/bin/env bash
# The test command: set-up on first use, then lint and the whole suite (unit, ROS graph,
# fault and network-namespace tests). Extra arguments go to pytest, e.g. -k ekf or -m 'not graph'.
set -euo pipefail
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/env.sh"
cd "$UWOC_ROOT"
# Fast DDS shared-memory segments left by killed processes slow later discovery: drop the
# zombies (segments of live processes are kept).
fastdds shm clean >/dev/null 2>&1 || true
exec python3 -m pytest -q -rs "$@"
