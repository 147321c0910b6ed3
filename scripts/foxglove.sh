#!/usr/bin/env bash
# Serve a pair's topics live to Foxglove on ws://127.0.0.1:8765 (localhost only; off unless
# started here). Arguments pass through to uwoc_foxglove:
#   scripts/foxglove.sh --ns /pair1 [--port 8765] [--topics photodiode command ...]
# Connect with a Foxglove release that speaks the WebSocket subprotocol foxglove.sdk.v1
# (clients offering only foxglove.websocket.v1 are refused with HTTP 400; see docs/graph.md).
# Honours ROS_DOMAIN_ID; stops on Ctrl-C (SIGINT) and SIGTERM.
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
exec uwoc_foxglove "$@"
