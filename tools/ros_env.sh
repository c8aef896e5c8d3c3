# shellcheck shell=bash
# The one place that sets up the ROS environment for lvnav: every make target, test,
# the demo and CI source this file. It keeps DDS traffic on loopback (README, "Keeping
# ROS traffic on the machine"): discovery limited to localhost and a Fast DDS profile
# that binds UDP to 127.0.0.1 plus shared memory.
LVNAV_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export LVNAV_ROOT
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export FASTRTPS_DEFAULT_PROFILES_FILE="$LVNAV_ROOT/config/fastdds_loopback.xml"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export ROS_LOG_DIR="${ROS_LOG_DIR:-$LVNAV_ROOT/.ros/log}"
export ROS_HOME="${ROS_HOME:-$LVNAV_ROOT/.ros}"
export MPLBACKEND=Agg
export DASK_TEMPORARY_DIRECTORY="${DASK_TEMPORARY_DIRECTORY:-$LVNAV_ROOT/.dask}"
export DASK_DISTRIBUTED__WORKER__DAEMON=False
if [ -f "$LVNAV_ROOT/ros_ws/install/setup.bash" ]; then
  # colcon's setup scripts reference unset variables: relax nounset while sourcing.
  case $- in *u*) _lvnav_u=1; set +u ;; *) _lvnav_u=0 ;; esac
  # shellcheck disable=SC1091
  COLCON_TRACE="" . "$LVNAV_ROOT/ros_ws/install/setup.bash"
  [ "$_lvnav_u" = 1 ] && set -u
  unset _lvnav_u
fi
# The ROS wheels register their packages in the venv's own ament index.
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$LVNAV_ROOT/.venv:"*) ;;
  *) export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$LVNAV_ROOT/.venv" ;;
esac
export PATH="$LVNAV_ROOT/.venv/bin:$PATH"
