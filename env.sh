# Environment of this workspace: source it (bash) after `make setup`.
#   source env.sh
# Puts the pinned virtual environment and the colcon install/ on the paths, and keeps DDS
# discovery on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in a domain of its own.
_jam_ws="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
export VIRTUAL_ENV="$_jam_ws/.venv"
case ":$PATH:" in *":$VIRTUAL_ENV/bin:"*) ;; *) export PATH="$VIRTUAL_ENV/bin:$PATH" ;; esac
# The ROS 2 wheels install their ament index and CMake configs into the venv prefix.
case ":${AMENT_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
case ":${CMAKE_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *) export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;; esac
case ":${LD_LIBRARY_PATH:-}:" in *":$VIRTUAL_ENV/lib:"*) ;; *) export LD_LIBRARY_PATH="$VIRTUAL_ENV/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ;; esac
if [ -f "$_jam_ws/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  . "$_jam_ws/install/setup.bash"
fi
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Network rule: discovery stays on loopback, in a domain id of this shell's own (0..101 are
# valid with the default port mapping; tests pick their own per session).
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 90) + 10 ))}"
export PYTHONDONTWRITEBYTECODE=1
unset _jam_ws
