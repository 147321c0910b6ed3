#!/usr/bin/env bash
# Switch the controller of a running pair through the parameter service:
#   scripts/set_controller.sh PAIR NAME [--ros-args ...]     e.g. scripts/set_controller.sh pair1 pid
# PAIR is the namespace without or with the leading slash ('/' for an un-namespaced graph).
# Prints "controller: set" or "controller: rejected: <reason>" (exit 1). Honours ROS_DOMAIN_ID.
set -eo pipefail
if [ $# -lt 2 ]; then
    echo "usage: $0 PAIR NAME [--ros-args ...]" >&2
    exit 2
fi
pair="${1#/}"
name="$2"
shift 2
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
node="/${pair:+$pair/}controller"
exec uwoc_set_param "$node" "controller:=$name" "$@"
