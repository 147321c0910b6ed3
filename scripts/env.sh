# Source this file: it sets up the environment the scripts run in and exports what rclpy needs.
# Two modes:
# - a sourced ROS 2 Jazzy install (ROS_DISTRO=jazzy and rclpy importable by python3, e.g.
#   after `source /opt/ros/jazzy/setup.bash` and your workspace's `install/setup.bash`): it is
#   used as it is; the uwoc_ros executables are taken from the ament prefix that holds them
#   (colcon build; see the README), no venv is built or activated;
# - otherwise (or with UWOC_USE_VENV=1) the idempotent set-up of .venv (scripts/setup_env.sh,
#   pinned ROS 2 Jazzy wheels from PyPI) and its activation, as before.
# UWOC_ENV (ros | venv) says which one was taken.
# Every variable below can be overridden by the caller.
uwoc_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export UWOC_ROOT="$uwoc_root"
if [ -z "${UWOC_USE_VENV:-}" ] && [ "${ROS_DISTRO:-}" = jazzy ] \
        && python3 -c 'import rclpy' >/dev/null 2>&1; then
    export UWOC_ENV=ros
    uwoc_bin=''
    IFS=':' read -r -a uwoc_prefixes <<< "${AMENT_PREFIX_PATH:-}"
    for uwoc_prefix in "${uwoc_prefixes[@]}"; do
        if [ -x "$uwoc_prefix/lib/uwoc_ros/uwoc_graph" ]; then
            uwoc_bin="$uwoc_prefix/lib/uwoc_ros"
            break
        fi
    done
    unset uwoc_prefixes uwoc_prefix
    if [ -n "$uwoc_bin" ]; then
        case ":$PATH:" in
            *":$uwoc_bin:"*) ;;
            *) export PATH="$uwoc_bin:$PATH" ;;
        esac
    elif ! command -v uwoc_graph >/dev/null 2>&1; then
        echo "env.sh: ROS 2 Jazzy is sourced but uwoc_ros is not installed in it (no" \
            "lib/uwoc_ros/uwoc_graph in AMENT_PREFIX_PATH): colcon build it and source" \
            "install/setup.bash (README), or set UWOC_USE_VENV=1 to use the venv" >&2
        unset uwoc_bin
        return 1 2>/dev/null || exit 1
    fi
    unset uwoc_bin
else
    export UWOC_ENV=venv
    if [ -z "${UWOC_SKIP_SETUP:-}" ]; then
        bash "$uwoc_root/scripts/setup_env.sh" || return 1 2>/dev/null || exit 1
    fi
    # shellcheck disable=SC1091
    source "${UWOC_VENV:-$uwoc_root/.venv}/bin/activate"
    # The wheels' ament index (message definitions, uwoc_ros's share directory) is the venv.
    case ":${AMENT_PREFIX_PATH:-}:" in
        *":$VIRTUAL_ENV:"*) ;;
        *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
    esac
fi
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_HOME="${ROS_HOME:-$uwoc_root/.ros}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$ROS_HOME/log}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
mkdir -p "$ROS_LOG_DIR"
