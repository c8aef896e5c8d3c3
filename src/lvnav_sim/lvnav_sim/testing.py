"""Helpers for tests that run lvnav executables as real processes over real topics.

Executables are resolved exactly as ``ros2 run PKG EXE`` resolves them: the package's
prefix from the ament index (``AMENT_PREFIX_PATH``), then ``<prefix>/lib/<pkg>/<exe>``.
Nothing here imports rclpy at module import time.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from lvnav_sim.errors import LvnavSimError

LOOPBACK_ENV = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE')


def repo_data(*parts: str) -> Path:
    """``<repository>/data/<parts>``: the real third-party bags the tests read (data/README.md).

    The repository root is ``LVNAV_ROOT`` (tools/ros_env.sh sets it), else found from this
    file (``src/lvnav_sim/lvnav_sim/testing.py``). Road maps are package data instead:
    :func:`lvnav_sim.resources.map_path`."""
    root = os.environ.get('LVNAV_ROOT') or str(Path(__file__).resolve().parents[3])
    return Path(root).resolve() / 'data' / Path(*parts)


class LoopbackGuardError(LvnavSimError, RuntimeError):
    """Raised when a ROS process would start without the loopback-only settings."""


def require_loopback_env(environ: dict[str, str] | None = None) -> None:
    """Refuse to go on unless DDS traffic is confined to loopback (tools/ros_env.sh)."""
    env = os.environ if environ is None else environ
    if env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST':
        raise LoopbackGuardError(
            'ROS_AUTOMATIC_DISCOVERY_RANGE must be LOCALHOST (source tools/ros_env.sh); '
            f'it is {env.get("ROS_AUTOMATIC_DISCOVERY_RANGE")!r}')
    profile = env.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
    if not profile or not Path(profile).is_file():
        raise LoopbackGuardError(
            'FASTRTPS_DEFAULT_PROFILES_FILE must name the loopback Fast DDS profile '
            f'(config/fastdds_loopback.xml); it is {profile!r}')
    if '127.0.0.1' not in Path(profile).read_text(encoding='utf-8'):
        raise LoopbackGuardError(f'{profile} does not restrict UDPv4 to 127.0.0.1')


def resolve_executable(package: str, executable: str) -> Path:
    """Return ``<prefix>/lib/<package>/<executable>`` as ``ros2 run`` finds it."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise FileNotFoundError(f'no executable {executable!r} in package {package!r} ({path})')
    return path


def list_executables(package: str) -> list[str]:
    """Every executable a ``ros2 run <package> <TAB>`` would offer."""
    from ament_index_python.packages import get_package_prefix

    lib = Path(get_package_prefix(package)) / 'lib' / package
    if not lib.is_dir():
        return []
    return sorted(p.name for p in lib.iterdir() if p.is_file() and os.access(p, os.X_OK))


def launch(package: str, executable: str, args: Sequence[str] = (),
           ros_args: Sequence[str] = (), log_path: Path | None = None,
           env: dict[str, str] | None = None,
           cwd: Path | None = None) -> subprocess.Popen:
    """Start ``ros2 run package executable args --ros-args ros_args`` as a process
    (in ``cwd``, where it writes whatever it writes to its working directory)."""
    require_loopback_env(env)
    cmd = [str(resolve_executable(package, executable)), *args]
    if ros_args:
        cmd += ['--ros-args', *ros_args]
    out = open(log_path, 'wb') if log_path else subprocess.DEVNULL  # noqa: SIM115
    return subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                            env=env, cwd=cwd, start_new_session=True)


def stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> int:
    """SIGINT the process (as Ctrl-C would), then SIGKILL if it does not exit."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def wait_until(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.05,
               spin: Callable[[], None] | None = None) -> bool:
    """Poll ``predicate`` (spinning ``spin`` between polls) until true or timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if spin is not None:
            spin()
        if predicate():
            return True
        if spin is None:
            time.sleep(poll_s)
    return False


def write_osm(path: Path, nodes_latlon: dict[int, tuple[float, float]],
              ways: Sequence[tuple[int, Sequence[int], dict[str, str]]],
              digits: int = 10) -> Path:
    """A tiny OSM XML file for tests: nodes by id at ``(lat, lon)`` degrees (``digits``
    decimals), ways as ``(id, node refs, tags)``."""
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", '<osm version="0.6">']
    for nid, (lat, lon) in nodes_latlon.items():
        lines.append(f'  <node id="{nid}" lat="{float(lat):.{digits}f}" '
                     f'lon="{float(lon):.{digits}f}"/>')
    for wid, refs, tags in ways:
        lines.append(f'  <way id="{wid}">')
        lines += [f'    <nd ref="{r}"/>' for r in refs]
        lines += [f'    <tag k="{k}" v="{v}"/>' for k, v in tags.items()]
        lines.append('  </way>')
    lines.append('</osm>')
    path.write_text('\n'.join(lines), encoding='utf-8')
    return path


def set_stamp(msg, t: float) -> None:
    """Set ``msg.header.stamp`` to ``t`` seconds (rounded to the nanosecond)."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(t * 1e9), 10**9)


def stamp_s(msg) -> float:
    """``msg.header.stamp`` in seconds (the inverse of :func:`set_stamp`)."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def probe_node(ros_context, name: str):
    """A plain rclpy node in ``ros_context`` with its own single-threaded executor (the
    tests' publisher/subscriber): ``(node, executor)``."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    node = Node(name, context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    return node, ex
