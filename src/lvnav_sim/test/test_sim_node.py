"""sim_node in its own process: every topic arrives with its type, frame and sim-time stamp;
bad parameters stop it at start with the key named; it exits cleanly at the end of the run."""

import pytest

from lvnav_sim.testing import launch, stop, wait_until

pytestmark = pytest.mark.ros

SENSOR_TOPICS = {
    '/lvnav/gyro/volts': ('geometry_msgs.msg', 'Vector3Stamped', 'base_link'),
    '/lvnav/gyro/imu': ('sensor_msgs.msg', 'Imu', 'base_link'),
    '/lvnav/odometer/pulses': ('sensor_msgs.msg', 'JointState', 'base_link'),
    '/lvnav/gps/fix': ('sensor_msgs.msg', 'NavSatFix', 'gps'),
    '/lvnav/compass/heading': ('sensor_msgs.msg', 'Imu', 'base_link'),
    '/lvnav/gps/heading': ('sensor_msgs.msg', 'Imu', 'base_link'),
    '/lvnav/truth/fix': ('sensor_msgs.msg', 'NavSatFix', 'gps'),
    '/lvnav/truth/odometry': ('nav_msgs.msg', 'Odometry', 'map'),
    '/lvnav/truth/sensor_errors': ('diagnostic_msgs.msg', 'DiagnosticArray', ''),
}
RUN = ['-p', 'run.duration_s:=30.0', '-p', 'run.real_time_factor:=10.0',
       '-p', 'compass.enabled:=true', '-p', 'gps_heading.enabled:=true',
       '-p', 'gps.mode:=dgps', '-p', 'seed:=7']


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_every_topic_arrives_with_its_type_frame_and_sim_time_stamp(ros_context, tmp_path):
    import importlib

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from lvnav_sim.config import Config

    probe = Node('probe_sim_node', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(probe)
    got: dict[str, list] = {t: [] for t in SENSOR_TOPICS}
    collecting = True
    clocks: list[int] = []
    config: list[str] = []
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    for topic, (module, name, _) in SENSOR_TOPICS.items():
        cls = getattr(importlib.import_module(module), name)
        probe.create_subscription(
            cls, topic, lambda m, t=topic: got[t].append(m) if collecting else None, reliable)
    probe.create_subscription(
        Clock, '/clock', lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 10)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe.create_subscription(String, '/lvnav/config', lambda m: config.append(m.data), latched)
    proc = launch('lvnav_sim', 'sim_node', ros_args=RUN, log_path=tmp_path / 'sim.log')
    try:
        ok = wait_until(lambda: all(len(v) >= 3 for v in got.values()) and config,
                        timeout_s=60.0, spin=lambda: executor.spin_once(timeout_sec=0.05))
        log = (tmp_path / 'sim.log').read_text(errors='replace')
        missing = [t for t, v in got.items() if len(v) < 3]
        assert ok, f'no messages on {missing} (config: {bool(config)}); log:\n{log}'
        # topics are delivered independently: let /clock catch up with what arrived
        collecting = False
        newest = max(_stamp_ns(m) for v in got.values() for m in v)
        wait_until(lambda: clocks and max(clocks) >= newest, timeout_s=20.0,
                   spin=lambda: executor.spin_once(timeout_sec=0.05))
    finally:
        stop(proc)
        executor.shutdown()
        probe.destroy_node()
    for topic, (_, _, frame) in SENSOR_TOPICS.items():
        msgs = got[topic]
        assert {m.header.frame_id for m in msgs} == {frame}, topic
        stamps = [_stamp_ns(m) for m in msgs]
        assert stamps == sorted(stamps), f'{topic}: stamps not in order'
        assert max(stamps) <= max(clocks), f'{topic}: a stamp ahead of every /clock'
        assert all(st % 100_000_000 == 0 for st in stamps), f'{topic}: off the sample grid'
        assert max(stamps) <= 30 * 10**9, f'{topic}: stamp past the run'
    assert got['/lvnav/truth/odometry'][0].child_frame_id == 'base_link'
    assert got['/lvnav/gps/fix'][0].status.status == 1  # SBAS fix for DGPS
    assert got['/lvnav/odometer/pulses'][0].name == ['odometer']
    cfg = Config.from_yaml(config[-1])
    assert cfg['gps.mode'] == 'dgps' and cfg['run.seed'] == 7


@pytest.mark.parametrize(('param', 'needle'), [
    ('gps.noise_rms_m:=-1.0',
     r'gps.noise_rms_m: -1.0 is out of range; allowed range \[0.0, 100.0\] m'),
    ('gps.bogus_key:=1', "unknown configuration key 'gps.bogus_key'"),
    ('datum.latitude_deg:=95.0', r'datum.latitude_deg: 95.0 is out of range'),
    ('compass.disturbance_psd:="3 m"', 'compass.disturbance_psd: .* has the wrong unit'),
    ("wait_for_topics:=['/lvnav/gyro/volts', '/gps/fix']",
     r'wait_for_topics: sim_node publishes no /gps/fix \(its topics: .*/lvnav/gyro/volts'),
])
def test_bad_parameter_stops_the_node_at_start_naming_the_key(tmp_path, param, needle):
    import re

    log_path = tmp_path / 'sim.log'
    proc = launch('lvnav_sim', 'sim_node', ros_args=['-p', param], log_path=log_path)
    try:
        code = proc.wait(timeout=60)
    finally:
        stop(proc)
    log = log_path.read_text(errors='replace')
    assert code == 2, log
    assert re.search(needle, log), log


def test_node_exits_cleanly_at_the_end_of_the_run(tmp_path):
    log_path = tmp_path / 'sim.log'
    proc = launch('lvnav_sim', 'sim_node', log_path=log_path,
                  ros_args=['-p', 'run.duration_s:=3.0', '-p', 'run.real_time_factor:=10.0'])
    try:
        code = proc.wait(timeout=60)
    finally:
        stop(proc)
    log = log_path.read_text(errors='replace')
    assert code == 0, log
    assert 'run complete' in log


def test_parameters_map_onto_configuration_keys_without_ros():
    """The parameter -> configuration step alone (no process): dotted keys, windows as a
    flat double array or YAML text, the seed alias, and unknown keys refused."""
    from lvnav_sim.config import ConfigError
    from lvnav_sim.ros.node_params import config_from_parameters

    cfg, _ = config_from_parameters({'gps.outages': [10.0, 20.0, 30.0, 40.0],
                                     'seed': 5, 'preset': 'sa-off', 'use_sim_time': False})
    assert cfg['gps.outages'] == ((10.0, 20.0), (30.0, 40.0))
    assert cfg['run.seed'] == 5 and cfg['gps.mode'] == 'sa_off'
    cfg, _ = config_from_parameters({'gps.outages': '[[1, 2]]'})
    assert cfg['gps.outages'] == ((1.0, 2.0),)
    with pytest.raises(ConfigError, match='a flat window list needs pairs'):
        config_from_parameters({'gps.outages': [1.0, 2.0, 3.0]})
    with pytest.raises(ConfigError, match=r"unknown configuration key 'noise_rms_m' \(did you "
                                          r'mean gps.noise_rms_m'):
        config_from_parameters({'noise_rms_m': 1.0})


def test_waiting_for_subscribers_loses_not_even_the_first_message(ros_context, tmp_path):
    """With ``wait_for_subscribers``, a subscriber that joins after sim_node started still
    receives the run from its first gyro sample (stamp 0)."""
    import importlib
    import time

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    args = ['-p', 'run.duration_s:=5.0', '-p', 'run.real_time_factor:=50.0',
            '-p', 'wait_for_subscribers:=1', '-p', 'wait_timeout_s:=60.0',
            '-p', 'gps.enabled:=false']
    proc = launch('lvnav_sim', 'sim_node', ros_args=args, log_path=tmp_path / 'sim.log')
    probe = Node('probe_late_subscriber', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(probe)
    published = [t for t in SENSOR_TOPICS
                 if t not in ('/lvnav/gps/fix', '/lvnav/compass/heading', '/lvnav/gps/heading')]
    stamps: dict[str, list[int]] = {t: [] for t in published}
    try:
        time.sleep(2.0)  # join late on purpose: the node must wait for us
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for topic in published:
            module, name, _ = SENSOR_TOPICS[topic]
            cls = getattr(importlib.import_module(module), name)
            probe.create_subscription(
                cls, topic, lambda m, t=topic: stamps[t].append(_stamp_ns(m)), reliable)
        done = wait_until(lambda: proc.poll() is not None, 60.0,
                          spin=lambda: executor.spin_once(timeout_sec=0.05))
        for _ in range(20):
            executor.spin_once(timeout_sec=0.05)
        log = (tmp_path / 'sim.log').read_text(errors='replace')
        assert done, f'sim_node never finished:\n{log}'
        assert 'starting without' not in log, log
        first = {t: min(s) if s else None for t, s in stamps.items()}
        assert first['/lvnav/gyro/volts'] == 0, f'first stamps seen (ns): {first}'
    finally:
        stop(proc)
        executor.shutdown()
        probe.destroy_node()
