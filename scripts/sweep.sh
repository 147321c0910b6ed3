#!/usr/bin/env bash
# uwoc_sweep: see `scripts/sweep.sh --help`. The default grid is config/sweep.yaml (docs/field.md).
set -euo pipefail
# shellcheck disable=SC1091
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/env.sh"
exec python3 -m uwoc_ros.graph.sweep_check "$@"
