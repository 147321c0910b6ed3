#!/usr/bin/env bash
# Regenerate the paper's Tables II–IV, Fig. 3–6 analogues, the claims table and
# docs/reproduction.md from nothing. Options: see `scripts/reproduce_paper.sh --help`.
set -euo pipefail
# shellcheck disable=SC1091
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/env.sh"
cd "$UWOC_ROOT"
exec python3 -m uwoc_ros.analysis.reproduce "$@"
