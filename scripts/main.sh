#!/usr/bin/env bash
# The main job on the embedded default scenario (config/paper.yaml): set-up on first use, then
# the closed loop once per controller and a score table. Extra arguments go to uwoc_sim.
set -euo pipefail
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/env.sh"
cd "$UWOC_ROOT"
exec uwoc_sim "$@"
