"""``make demo``: the main job, from simulated sensors to the error budget.

1. ``bag_record``, ``ekf_node``, ``mapmatch_node`` and ``sim_node`` start as separate
   processes (resolved through the ament index, as ``ros2 run`` does) and talk over DDS
   on loopback, on sim time, faster than real time.
2. When the drive ends, the nodes are stopped (SIGINT) and the bag is finalized.
3. ``analysis_node`` replays the bag and writes ``<out>/report/`` (report.md, report.html,
   figures, summary.json).
4. With map matching on (the default preset: the loop closed), ``lvnav fuse`` replays the
   bag without the map (the open loop) and ``tools/demo_loop.py`` compares the two
   (appended to report.md, ``report/loop.json``).
A terminal shows a progress bar for the drive (from ``/clock``) and for the analysis,
and ends with the summary table and the report's path.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from tqdm import tqdm

from lvnav_sim.config import load_config
from lvnav_sim.resources import resolve_path
from lvnav_sim.testing import launch, require_loopback_env, stop, wait_until

ROOT = Path(__file__).resolve().parent.parent
#: mapmatch_node takes one estimate per GPS period (2 Hz): the rate of new position
#: information; ekf_node publishes 20-30 estimates per second of data, more than the
#: matcher keeps up with at 10x real time (docs/demo.md, "Closing the loop").
MATCH_PERIOD_S = 0.5
#: ... and only the newest estimates matter to it: a short keep-last queue drops the
#: backlog of a starved matcher in DDS (counted ``dropped``) instead of working it off
#: seconds late (with 1000: pose lag p50 2.9 s, max 12.7 s of sim time, load 10-12).
MATCH_QUEUE_DEPTH = 10


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='make demo', description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', default='default', help='preset of the drive')
    parser.add_argument('--out', default=str(ROOT / 'bags' / 'demo'), help='output folder')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    parser.add_argument('--real-time-factor', type=float, default=None,
                        help='sim seconds per wall second (default: the preset)')
    return parser.parse_args(argv)


class ClockWatcher:
    """The demo's own probe node: follows /clock and counts the graph's nodes."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('demo_probe', context=self.context)
        self.sim_time_s = 0.0
        self.node.create_subscription(Clock, '/clock', self._on_clock, 10)
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_clock(self, msg) -> None:
        self.sim_time_s = msg.clock.sec + msg.clock.nanosec * 1e-9

    def spin(self, timeout_s: float = 0.1) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def has_nodes(self, names: list[str]) -> bool:
        present = set(self.node.get_node_names())
        return all(n in present for n in names)

    def has_subscribers(self, wanted: dict[str, int]) -> bool:
        """Every topic has at least its number of subscriptions on the graph."""
        return all(self.node.count_subscribers(t) >= n for t, n in wanted.items())

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def run_drive(cfg_file: Path, duration_s: float, bag_dir: Path, logs: Path,
              rtf: float | None) -> None:
    """Steps 1-2: the nodes over DDS until the simulated drive ends."""
    cfg = load_config(file=str(cfg_file))
    map_file = cfg['trajectory.map_file']
    common = ['-p', 'use_sim_time:=true']
    procs = {}
    watcher = ClockWatcher()
    try:
        procs['bag_record'] = launch('lvnav_sim', 'bag_record',
                                     args=['-o', str(bag_dir)], ros_args=common,
                                     log_path=logs / 'bag_record.log')
        procs['ekf_node'] = launch('lvnav_fusion', 'ekf_node', ros_args=[
            *common, '-p', f'config_file:={cfg_file}'], log_path=logs / 'ekf_node.log')
        if map_file:
            procs['mapmatch_node'] = launch('lvnav_mapmatch', 'mapmatch_node', ros_args=[
                *common, '-p', f'map_file:={map_file}',
                '-p', f'datum_lat_deg:={cfg["datum.latitude_deg"]}',
                '-p', f'datum_lon_deg:={cfg["datum.longitude_deg"]}',
                '-p', f'match_period_s:={MATCH_PERIOD_S}',
                '-p', f'queue_depth:={MATCH_QUEUE_DEPTH}'],
                log_path=logs / 'mapmatch_node.log')
        listeners = list(procs)
        if not wait_until(lambda: watcher.has_nodes(listeners), 30.0, spin=watcher.spin):
            raise RuntimeError(f'nodes did not come up: {listeners}; logs in {logs}')
        # A node is on the graph before it has created its subscriptions: wait for those
        # too (the recorder's and the filter's on its inputs, the matcher's on the
        # estimate), or the filter misses the first seconds of gyro and diverges.
        from lvnav_fusion.ros.adapters import input_topics

        wanted = {t: 2 for t in input_topics(cfg)}
        if 'mapmatch_node' in procs:
            wanted['/lvnav/fusion/odometry'] = 2
        if not wait_until(lambda: watcher.has_subscribers(wanted), 30.0, spin=watcher.spin):
            raise RuntimeError(f'subscriptions missing on {wanted}; logs in {logs}')
        sim_args = ['-p', f'config_file:={cfg_file}', '-p', 'wait_for_subscribers:=1']
        if rtf is not None:
            sim_args += ['-p', f'run.real_time_factor:={rtf}']
        procs['sim_node'] = launch('lvnav_sim', 'sim_node', ros_args=sim_args,
                                   log_path=logs / 'sim_node.log')
        with tqdm(total=round(duration_s), unit='sim s', desc='drive   ',
                  disable=None) as bar:
            while procs['sim_node'].poll() is None:
                watcher.spin(0.1)
                now = min(round(watcher.sim_time_s), bar.total)
                if now != bar.n:
                    bar.update(now - bar.n)
                for name, proc in procs.items():
                    if proc.poll() is not None and name != 'sim_node':
                        raise RuntimeError(f'{name} exited ({proc.returncode}); '
                                           f'see {logs / (name + ".log")}')
            bar.update(bar.total - bar.n)
        if procs['sim_node'].returncode != 0:
            raise RuntimeError(f'sim_node failed; see {logs / "sim_node.log"}')
        end = time.monotonic() + 2.0  # let the last messages reach the filter and the bag
        while time.monotonic() < end:
            watcher.spin(0.1)
    finally:
        for name in ('sim_node', 'mapmatch_node', 'ekf_node', 'bag_record'):
            if name in procs:
                stop(procs[name], timeout_s=20.0)
        watcher.close()


def run_analysis(bag_dir: Path, report_dir: Path, logs: Path) -> dict:
    """Step 3: the analysis node replays the bag and writes the report."""
    proc = launch('lvnav_fusion', 'analysis_node', ros_args=[
        '-p', f'bag:={bag_dir}', '-p', f'report_dir:={report_dir}', '-p', 'exit_when_done:=true'],
        log_path=logs / 'analysis_node.log')
    with tqdm(total=100, unit='%', desc='analysis', disable=None) as bar:
        progress = report_dir / 'progress.txt'
        while proc.poll() is None:
            time.sleep(0.2)
            if progress.is_file():
                try:
                    now = int(float(progress.read_text() or 0))
                except (ValueError, OSError):
                    continue
                if now > bar.n:
                    bar.update(now - bar.n)
        bar.update(100 - bar.n)
    if proc.returncode != 0:
        log = (logs / 'analysis_node.log').read_text(errors='replace')
        raise RuntimeError(f'analysis_node failed ({proc.returncode}):\n{log[-3000:]}')
    return json.loads((report_dir / 'summary.json').read_text())


def compare_loops(bag_dir: Path, out: Path, report_dir: Path, logs: Path, cfg) -> dict:
    """Step 4: the open loop (``lvnav fuse`` on the bag without the map) against the live
    closed loop; appended to report.md, in report/loop.json (tools/demo_loop.py)."""
    import demo_loop

    open_bag = demo_loop.open_loop_bag(bag_dir, out / 'open_loop', logs / 'open_loop.log')
    loop = demo_loop.compare(bag_dir, open_bag, cfg)
    (report_dir / 'loop.json').write_text(json.dumps(loop, indent=2) + '\n', encoding='utf-8')
    with (report_dir / 'report.md').open('a', encoding='utf-8') as f:
        f.write('\n' + loop['markdown'])
    return loop


def main(argv: list[str] | None = None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    require_loopback_env()
    from lvnav_sim.config import parse_set_arguments

    cfg = load_config(args.scenario, parse_set_arguments(args.set))
    if cfg['trajectory.map_file']:  # the nodes get an absolute path
        map_path = resolve_path(cfg['trajectory.map_file']).resolve()
        cfg = cfg.replace(**{'trajectory.map_file': str(map_path)})
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    logs = out / 'logs'
    logs.mkdir(parents=True)
    cfg_file = out / 'config.yaml'
    cfg_file.write_text(cfg.to_yaml(), encoding='utf-8')
    bag_dir = out / 'bag'
    report_dir = out / 'report'
    print(f'lvnav demo: scenario {args.scenario!r}, {cfg["run.duration_s"]:.0f} s of driving '
          f'({cfg["trajectory.kind"]}, GPS {cfg["gps.mode"]}), output {out}')
    start = time.monotonic()
    run_drive(cfg_file, cfg['run.duration_s'], bag_dir, logs, args.real_time_factor)
    drive_s = time.monotonic() - start
    summary = run_analysis(bag_dir, report_dir, logs)
    loop = None
    if cfg['map_matching.enabled']:
        loop = compare_loops(bag_dir, out, report_dir, logs, cfg)
    print()
    if loop is not None:
        print(loop['markdown'])
    print(summary.get('markdown', ''))
    print(f'drive {drive_s:.0f} s wall, total {time.monotonic() - start:.0f} s wall')
    print(f'report: {report_dir / "report.md"} (and report.html, figures)')
    return 0


if __name__ == '__main__':
    try:
        sys.exit(main())
    except (RuntimeError, subprocess.SubprocessError) as exc:
        print(f'demo failed: {exc}', file=sys.stderr)
        sys.exit(1)
