#!/usr/bin/env bash
# Run the graph benchmark (issue 7) from a fresh clone: bash benchmarks/run.sh [--quick] [...]
# Sets up the venv if needed (scripts/env.sh), then runs benchmarks/bench_graph.py with the
# given options; the table goes to stdout, JSON/PNG/Markdown to benchmarks/results/.
set -eo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck disable=SC1091
source "$here/../scripts/env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
cd "$here/.."
exec python benchmarks/bench_graph.py "$@"
