#!/usr/bin/env bash
# uwoc_replay: see `scripts/replay.sh --help`. Defaults live in the tool's argparse and config/.
set -euo pipefail
# shellcheck disable=SC1091
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/env.sh"
exec python3 -m uwoc_ros.graph.replay "$@"
