#!/usr/bin/env bash
# Start one pair's whole graph (five nodes as processes) for a scenario and controller:
#   scripts/graph.sh [--ns /pair1] [--controller mpc|lqr|pid|p] [--params FILE]... \
#       [--bag DIR] [--mode lockstep|realtime] [--log-dir DIR] [-- extra ros args]
# e.g. scripts/graph.sh --ns /pair1 --controller pid -- -p steps:=600
# --single-process: the five nodes in one process on one executor (uwoc_container), the loop
# topics delivered intra-process. --pin-loop: channel, estimator and controller on the last CPU,
# transmitter and recorder on the others (lower loop latency on a small machine).
# Several pairs run side by side under different namespaces (/pair1, /pair2, ...). Defaults
# live in config/paper.yaml and config/graph.yaml. The runner (uwoc_ros/graph/runner.py) waits
# for the channel to finish, then stops the nodes in order (recorder last) and prints where the
# bag is; Ctrl-C or SIGTERM stops the whole pair the same way. Honours ROS_DOMAIN_ID.
#
# The two-robot field world (issue 14): scripts/graph.sh --world field [--params FILE]...
#   [--agent oracle] [--steps N] [--run-index R] [--mode lockstep|realtime] [--bag DIR]
# runs the world node and both robots (/robot_a, /robot_b: estimator, controller, LED driver)
# with the recorder (uwoc_field_graph, uwoc_ros/graph/field_graph.py; default
# config/field.yaml) and prints the field table scored from the bag (uwoc_field_score).
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
if [ "${1:-}" = --world ]; then
    case "${2:-}" in
        field) shift 2; exec uwoc_field_graph "$@" ;;
        paper) shift 2 ;;
        *) echo "scripts/graph.sh: --world must be field or paper, got '${2:-}'" >&2; exit 2 ;;
    esac
fi
exec uwoc_graph "$@"
