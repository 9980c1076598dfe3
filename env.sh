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
# Network rule: discovery stays on loopback. One ROS_DOMAIN_ID per workspace, so every shell
# that sources this file sees the same nodes: picked once (10..99; 0..101 are valid with the
# default port mapping), kept in .ros_domain_id (git-ignored; edit it to choose another).
# The test session takes a domain of its own (tests/conftest.py).
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_LOCALHOST_ONLY
_jam_domain_file="$_jam_ws/.ros_domain_id"
if [ ! -s "$_jam_domain_file" ]; then
  echo "$(( (${RANDOM:-$$} % 90) + 10 ))" > "$_jam_domain_file"
fi
ROS_DOMAIN_ID="$(tr -dc '0-9' < "$_jam_domain_file")"
export ROS_DOMAIN_ID
unset _jam_domain_file
export PYTHONDONTWRITEBYTECODE=1
unset _jam_ws
