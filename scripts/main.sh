#!/usr/bin/env bash
# The main job on the embedded default scenario (config/paper.yaml): set-up on first use, then
# the paper scenario through the ROS graph (lockstep), once per controller, a bag per run under
# runs/, and the score table read from the bags. Extra arguments go to uwoc_main (--help).
set -euo pipefail
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/env.sh"
cd "$UWOC_ROOT"
exec uwoc_main "$@"
