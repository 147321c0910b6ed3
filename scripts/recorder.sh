#!/usr/bin/env bash
# Start the recorder node alone (e.g. on its own machine). Arguments pass through to the node:
#   scripts/recorder.sh --ros-args -r __ns:=/pair1 -r /clock:=/pair1/clock \
#       --params-file config/paper.yaml --params-file config/graph.yaml -p mode:=lockstep
# Defaults come from config/paper.yaml and config/graph.yaml. Honours ROS_DOMAIN_ID; the node
# stops cleanly on Ctrl-C (SIGINT) and SIGTERM (exec: the signal reaches it directly).
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
exec uwoc_recorder "$@"
