"""``analysis_node``: the error budget of a recorded drive, as a ROS 2 node.

    ros2 run lvnav_fusion analysis_node --ros-args -p bag:=bags/run1 -p output_dir:=report

It replays the bag offline (no DDS traffic from the bag: :func:`lvnav_fusion.budget.
compute_bag` reads it with ``lvnav_sim.bagio``): the configuration recorded on
``/lvnav/config``, the nominal trajectory (``/lvnav/truth/odometry`` if recorded, else
``/lvnav/fusion/odometry``) and the measurement schedule (message stamps; gaps are
outages). It writes the report to ``output_dir`` (default ``<bag>_analysis``):
``budget.json`` (the ``lvnav budget`` contract, at ``at_s``; default the last step),
``budget.md``, ``budget.csv`` (time histories) and ``budget.png`` (RMS error against
time with each group's contribution, as Figures 6.1-6.12). It then publishes

- ``/lvnav/analysis/summary`` (``std_msgs/String``, transient-local: late subscribers
  get it): the JSON snapshot;
- ``/diagnostics`` every second: OK with the report's path and the RMS of each state,
  or ERROR with the reason (a missing or unreadable bag does not stop the node).

Parameters: ``bag`` (str), ``output_dir`` (str, '' = ``<bag>_analysis``), ``report_dir``
(str, an alias of ``output_dir``; it wins when both are set), ``at_s`` (float, < 0 = last
step), ``plot_from_s`` (float, < 0 = the whole drive), ``set`` (string array of
``KEY=VALUE`` overrides, as ``lvnav budget --set``), ``exit_when_done`` (bool, default
false: exit 0 once the report is written, 1 if it failed; what ``make demo`` uses).

Besides the budget files it writes the full report of :mod:`lvnav_fusion.report`
(``report.md``, ``report.html``, figures, ``summary.json``) and its progress, a number
0-100, in ``<output_dir>/progress.txt``. SIGINT at any time ends it with exit 0.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

# rclpy (and the Node class, lvnav_fusion.nodes.analysis_node) is imported inside main():
# a SIGINT that arrives while it loads, before rclpy has installed its handler, is then
# caught and ends the node with exit 0 instead of -2.

NODE_NAME = 'analysis_node'
SUMMARY_TOPIC = '/lvnav/analysis/summary'

__all__ = ['NODE_NAME', 'SUMMARY_TOPIC', 'main', 'parse_sets', 'write_report']  # + AnalysisNode


def write_report(bag: str, output_dir: str, at_s: float | None = None,
                 plot_from_s: float | None = None,
                 overrides: dict | None = None, progress=None) -> dict:
    """Compute the budget of ``bag`` and write the report files; returns the snapshot.

    ``progress(percent)`` (optional) is called as the work advances (0-100)."""
    from lvnav_fusion.budget import compute_bag, snapshot, to_csv, to_markdown, write_plot
    from lvnav_fusion.report import write_full_report

    def tick(pct: float) -> None:
        if progress is not None:
            progress(pct)

    tick(0)
    budget = compute_bag(bag, overrides)
    tick(40)
    snap = snapshot(budget, at=at_s)
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'budget.json').write_text(json.dumps(snap, indent=2) + '\n', encoding='utf-8')
    (out / 'budget.md').write_text(to_markdown(snap), encoding='utf-8')
    (out / 'budget.csv').write_text(to_csv(budget), encoding='utf-8')
    write_plot(budget, str(out / 'budget.png'), t_from=plot_from_s)
    tick(50)
    write_full_report(bag, out, budget=budget,
                      progress=lambda f: tick(50 + 50 * f))
    tick(100)
    return snap


def __getattr__(name: str):
    if name == 'AnalysisNode':
        from lvnav_fusion.nodes.analysis_node import AnalysisNode

        return AnalysisNode
    raise AttributeError(name)


def parse_sets(items: list[str]) -> dict:
    """The ``set`` parameter (``KEY=VALUE`` strings, '' ignored) as overrides."""
    from lvnav_sim.config import parse_set_arguments

    return parse_set_arguments([i for i in items if i])


def _run(node) -> int:
    """With ``exit_when_done``: 0 once the report is written, 1 if it failed; else spin."""
    import rclpy

    if node.exit_when_done:
        # let a latched subscriber already matched get the summary, briefly
        rclpy.spin_once(node, timeout_sec=0.2)
        return 0 if node.snapshot is not None else 1
    rclpy.spin(node)
    return 0


def main(args=None) -> int:
    """Run the node (``node_runner.run_node``); with ``exit_when_done`` return once the
    report is written. A SIGINT or SIGTERM while rclpy loads, during the (long)
    construction or while spinning ends it with exit 0; a parameter of the wrong type
    with one line and exit 2."""
    try:
        from lvnav_fusion.nodes.analysis_node import AnalysisNode
        from lvnav_sim.node_runner import run_node

        return run_node(AnalysisNode, NODE_NAME, args, run=_run)
    except KeyboardInterrupt:  # before rclpy installed its handler
        return 0


if __name__ == '__main__':
    sys.exit(main())
