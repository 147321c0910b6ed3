#!/usr/bin/env bash
# Complete a bag whose recorder was killed (uwoc_bag recover): `scripts/recover_bag.sh BAG_DIR
# [--out DIR]`; see `scripts/recover_bag.sh --help`.
set -euo pipefail
# shellcheck disable=SC1091
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/env.sh"
exec python -m uwoc_ros.bag.cli recover "$@"
