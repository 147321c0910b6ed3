# Source this file: it runs the idempotent set-up and exports what rclpy needs.
# Every variable below can be overridden by the caller.
uwoc_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export UWOC_ROOT="$uwoc_root"
if [ -z "${UWOC_SKIP_SETUP:-}" ]; then
    bash "$uwoc_root/scripts/setup_env.sh" || return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "${UWOC_VENV:-$uwoc_root/.venv}/bin/activate"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_HOME="${ROS_HOME:-$uwoc_root/.ros}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$ROS_HOME/log}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
case ":${AMENT_PREFIX_PATH:-}:" in
    *":$VIRTUAL_ENV:"*) ;;
    *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
mkdir -p "$ROS_LOG_DIR"
