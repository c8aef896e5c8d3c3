"""lvnav_sim.bagio: rosbag2 MCAP bags written, read, recovered (no ROS graph needed)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader

from lvnav_sim import bagio
from lvnav_sim.testing import repo_data

BAGS = repo_data('bags')
HUSKY = BAGS / 'husky_gps_imu_odom'
STORE = bagio.jazzy_typestore()
T = STORE.types


def _vector3_stamped(i: int, volts: float):
    header = T['std_msgs/msg/Header'](T['builtin_interfaces/msg/Time'](i // 100, 0), 'base_link')
    return T['geometry_msgs/msg/Vector3Stamped'](header, T['geometry_msgs/msg/Vector3'](0.0, 0.0,
                                                                                      volts))


def _fix(i: int):
    header = T['std_msgs/msg/Header'](T['builtin_interfaces/msg/Time'](i, 0), 'gps')
    status = T['sensor_msgs/msg/NavSatStatus'](status=0, service=1)
    return T['sensor_msgs/msg/NavSatFix'](header, status, 37.79 + i * 1e-6, -122.41, 10.0,
                                          np.ones(9), 2)


def _write_demo_bag(path: Path, n_gyro: int = 1000, n_fix: int = 10) -> Path:
    with bagio.BagWriter(path) as bag:
        bag.write_config('gps:\n  mode: dgps\n', t_ns=0)
        bag.add_topic('/lvnav/gyro/volts', 'geometry_msgs/msg/Vector3Stamped')
        bag.add_topic('/lvnav/gps/fix', 'sensor_msgs/NavSatFix')
        for i in range(n_gyro):
            bag.write('/lvnav/gyro/volts', 10**9 + i * 10**7, _vector3_stamped(i, 2.5 + 1e-4 * i))
        for i in range(n_fix):
            raw = bytes(STORE.serialize_cdr(_fix(i), 'sensor_msgs/msg/NavSatFix'))
            bag.write('/lvnav/gps/fix', 10**9 + i * 10**9, raw)
    return path


# --- writing and reading back -----------------------------------------------------------

def test_messages_come_back_in_time_order_with_their_values(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b')
    with bagio.BagReader(bag) as r:
        msgs = list(r.messages())
        times = [m.t_ns for m in msgs]
        assert times == sorted(times)
        gyro = [r.deserialize(m.data, m.msgtype) for m in msgs if m.topic == '/lvnav/gyro/volts']
    assert len(gyro) == 1000
    assert [g.vector.z for g in gyro] == [2.5 + 1e-4 * i for i in range(1000)]
    assert gyro[0].header.frame_id == 'base_link'


def test_topic_listing_gives_type_and_count(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b', n_gyro=30, n_fix=4)
    assert bagio.list_topics(bag) == {
        '/lvnav/config': ('std_msgs/msg/String', 1),
        '/lvnav/gyro/volts': ('geometry_msgs/msg/Vector3Stamped', 30),
        '/lvnav/gps/fix': ('sensor_msgs/msg/NavSatFix', 4),
    }


def test_messages_written_out_of_order_across_chunks_are_read_in_time_order(tmp_path):
    # ~3 MiB of strings: several 1 MiB chunks whose time ranges overlap.
    with bagio.BagWriter(tmp_path / 'b', compression=None) as bag:
        bag.add_topic('/a', 'std_msgs/msg/String')
        bag.add_topic('/b', 'std_msgs/msg/String')
        for i in range(3000):
            bag.write('/a', 2 * i, T['std_msgs/msg/String']('x' * 500))
        for i in range(3000):
            bag.write('/b', 2 * i + 1, T['std_msgs/msg/String']('y' * 500))
    with bagio.BagReader(tmp_path / 'b') as r:
        assert len(r._files[0].chunk_index) > 2
        times = [m.t_ns for m in r.messages()]
    assert times == list(range(6000))


def test_time_window_and_topic_selection(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b')
    with bagio.BagReader(bag) as r:
        msgs = list(r.messages(topics=['/lvnav/gps/fix'], start_ns=2 * 10**9, stop_ns=5 * 10**9))
    assert [m.t_ns for m in msgs] == [2 * 10**9, 3 * 10**9, 4 * 10**9]
    assert {m.topic for m in msgs} == {'/lvnav/gps/fix'}


def test_config_text_round_trips_on_the_latched_config_topic(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b')
    assert bagio.read_config(bag) == 'gps:\n  mode: dgps\n'
    with bagio.BagReader(bag) as r:
        qos = r.topics[bagio.CONFIG_TOPIC].qos
    assert qos[0].durability.name == 'TRANSIENT_LOCAL'


def test_a_bag_without_config_has_none(tmp_path):
    with bagio.BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/a', 'std_msgs/msg/String')
    assert bagio.read_config(tmp_path / 'b') is None


def test_metadata_is_rosbag2_version_9_mcap_with_jazzy_type_hashes(tmp_path):
    """The hashes equal those the ROS 2 Jazzy build installed (share/<pkg>/msg/<T>.json)."""
    from ament_index_python.packages import get_package_share_directory

    bag = _write_demo_bag(tmp_path / 'b')
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        pkg, _, name = meta['type'].split('/')
        desc = json.loads((Path(get_package_share_directory(pkg)) / 'msg' / f'{name}.json')
                          .read_text())
        assert meta['type_description_hash'] == desc['type_hashes'][0]['hash_string']


def test_bag_opens_with_rosbags_and_with_mcap_independently(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b', n_gyro=200, n_fix=5)
    with RosbagsReader(bag) as r:
        rb = {c.topic: (c.msgtype, c.msgcount) for c in r.connections}
        assert sum(1 for _ in r.messages()) == 206
    counts: dict[str, int] = {}
    mcap_file = next(bag.glob('*.mcap'))
    with mcap_file.open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], )
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == '/lvnav/gps/fix':
                assert schema.name == 'sensor_msgs/msg/NavSatFix'
                assert decoded.header.frame_id == 'gps'
    assert rb == {'/lvnav/config': ('std_msgs/msg/String', 1),
                  '/lvnav/gyro/volts': ('geometry_msgs/msg/Vector3Stamped', 200),
                  '/lvnav/gps/fix': ('sensor_msgs/msg/NavSatFix', 5)}
    assert counts == {'/lvnav/config': 1, '/lvnav/gyro/volts': 200, '/lvnav/gps/fix': 5}


def test_mcap_library_validates_the_chunk_crcs_we_write(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b')
    with next(bag.glob('*.mcap')).open('rb') as f:
        summary = make_reader(f).get_summary()
        assert summary.chunk_indexes
        f.seek(0)
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) == 1011


# --- writer errors ----------------------------------------------------------------------

def test_writer_never_overwrites_an_existing_bag(tmp_path):
    (tmp_path / 'b').mkdir()
    with pytest.raises(bagio.BagWriteError, match='exists already'):
        bagio.BagWriter(tmp_path / 'b')


def test_writing_to_an_undeclared_topic_is_refused(tmp_path):
    with (bagio.BagWriter(tmp_path / 'b') as bag,
          pytest.raises(bagio.BagWriteError, match="topic '/x' was not added")):
        bag.write('/x', 0, b'\x00\x01\x00\x00')


def test_one_topic_cannot_change_type(tmp_path):
    with bagio.BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/x', 'std_msgs/msg/String')
        bag.add_topic('/x', 'std_msgs/String')  # the same type: a no-op
        with pytest.raises(bagio.BagWriteError, match='already has type std_msgs/msg/String'):
            bag.add_topic('/x', 'sensor_msgs/msg/Imu')


def test_unknown_type_without_definition_is_refused(tmp_path):
    with (bagio.BagWriter(tmp_path / 'b') as bag,
          pytest.raises(bagio.BagTypeError, match='not in the Jazzy typestore')):
        bag.add_topic('/x', 'my_msgs/msg/Thing')


def test_malformed_type_name_is_refused():
    with pytest.raises(bagio.BagTypeError, match='not of the form pkg/msg/Name'):
        bagio.normalize_msgtype('Imu')


# --- damaged bags -----------------------------------------------------------------------

def _copy_husky_truncated(tmp_path: Path, fraction: float) -> tuple[Path, int]:
    src = next(HUSKY.glob('*.mcap'))
    data = src.read_bytes()
    dst = tmp_path / 'husky_cut'
    dst.mkdir()
    cut = int(len(data) * fraction)
    (dst / src.name).write_bytes(data[:cut])
    shutil.copy(HUSKY / 'metadata.yaml', dst / 'metadata.yaml')
    return dst, cut


def test_truncated_real_bag_raises_naming_file_and_offset(tmp_path):
    bag, _ = _copy_husky_truncated(tmp_path, 0.6)
    with pytest.raises(bagio.BagCorruptError,
                       match=r'husky_cut/test1_ros2_mcap\.mcap: truncated bag file .* at byte '
                             r'offset \d+ \(open with recover=True') as err:
        bagio.BagReader(bag).open()
    assert 0 < err.value.offset < int(0.6 * (HUSKY / 'test1_ros2_mcap.mcap').stat().st_size)


def test_recover_yields_the_readable_prefix_of_a_truncated_real_bag(tmp_path):
    bag, _ = _copy_husky_truncated(tmp_path, 0.6)
    with bagio.BagReader(HUSKY) as full:
        original = list(full.messages())
    with bagio.BagReader(bag, recover=True) as r:
        recovered = list(r.messages())
        assert any('truncated' in p for p in r.problems)
    # Whole chunks before the cut: a prefix in file order. The husky bag's chunks do not
    # overlap in time, so the recovered part is the time-ordered prefix of the original.
    assert 0.3 * len(original) < len(recovered) < 0.7 * len(original)
    assert recovered == original[:len(recovered)]


def test_corrupt_chunk_raises_while_reading_and_recover_skips_it(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b', n_gyro=40000)
    mcap_file = next(bag.glob('*.mcap'))
    with mcap_file.open('rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 2
    first = sorted(chunks, key=lambda c: c.chunk_start_offset)[0]
    data = bytearray(mcap_file.read_bytes())
    data[first.chunk_start_offset + first.chunk_length // 2] ^= 0x01
    mcap_file.write_bytes(bytes(data))
    with pytest.raises(bagio.BagCorruptError,
                       match=rf'b\.mcap: corrupt chunk \(.*\) at byte offset '
                             rf'{first.chunk_start_offset} '):
        list(bagio.BagReader(bag).messages())
    with bagio.BagReader(bag, recover=True) as r:
        n = sum(1 for _ in r.messages())
        assert 0 < n < 40011
        assert any('corrupt chunk' in p for p in r.problems)


def test_not_an_mcap_file_is_named(tmp_path):
    (tmp_path / 'b').mkdir()
    (tmp_path / 'b' / 'x.mcap').write_bytes(b'SQLite format 3\x00' + bytes(100))
    with pytest.raises(bagio.BagCorruptError, match=r'x\.mcap: not an MCAP file .* offset 0'):
        bagio.BagReader(tmp_path / 'b', recover=True).open()


def test_missing_bag_is_a_file_not_found_error(tmp_path):
    with pytest.raises(FileNotFoundError, match='no bag at'):
        bagio.BagReader(tmp_path / 'nothing')


def test_a_directory_without_metadata_yaml_is_read_from_its_mcap_files(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b', n_gyro=10, n_fix=2)
    (bag / 'metadata.yaml').unlink()
    assert bagio.list_topics(bag)['/lvnav/gyro/volts'] == ('geometry_msgs/msg/Vector3Stamped', 10)


def test_a_garbage_metadata_yaml_is_named_and_recover_reads_the_mcap(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b', n_gyro=10, n_fix=2)
    (bag / 'metadata.yaml').write_text('{{{ [\n\x00', encoding='utf-8')
    with pytest.raises(bagio.BagCorruptError,
                       match=r'b/metadata\.yaml: does not parse \(ReaderError: [^\n]*\) '
                             r'\(open with recover=True') as err:
        bagio.BagReader(bag)
    assert '\n' not in str(err.value)
    with bagio.BagReader(bag, recover=True) as r:
        assert r.topics['/lvnav/gyro/volts'].count == 10
        assert sum(1 for _ in r.messages()) == 13
        assert any('metadata.yaml: does not parse' in p and 'reading the .mcap files' in p
                   for p in r.problems)


def test_metadata_naming_a_missing_file_and_recover_reads_what_is_there(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b', n_gyro=10, n_fix=2)
    next(bag.glob('*.mcap')).rename(bag / 'other.mcap')
    with pytest.raises(bagio.BagCorruptError, match=r"metadata\.yaml: files listed in it are "
                                                    r"missing: \['.*b/b\.mcap'\] \(open with"):
        bagio.BagReader(bag)
    assert bagio.list_topics(bag, recover=True)['/lvnav/gyro/volts'][1] == 10


@pytest.mark.parametrize(('content', 'reason'), [
    (b'', r'not an MCAP file \(empty, 0 bytes\) at byte offset 0$'),
    (b'hello\n' * 20, r'not an MCAP file \(bad magic bytes at the start\) at byte offset 0$'),
    (b'SQLite format 3\x00' + bytes(100), r'not an MCAP file but a rosbag2 SQLite3 file; '
                                          r'convert it with `rosbags-convert --src .* --dst DIR '
                                          r'--dst-storage mcap`'),
])
def test_a_file_that_is_no_bag_says_what_it_is_and_offers_no_recover(tmp_path, content, reason):
    path = tmp_path / 'x.mcap'
    path.write_bytes(content)
    for recover in (False, True):
        with pytest.raises(bagio.BagCorruptError, match=r'x\.mcap: ' + reason) as err:
            bagio.BagReader(path, recover=recover).open()
        assert not err.value.recoverable


def test_no_bag_is_a_bag_not_found_error_and_a_file_not_found_error(tmp_path):
    (tmp_path / 'empty').mkdir()
    with pytest.raises(bagio.BagNotFoundError, match=r'holds no metadata\.yaml and no \.mcap'):
        bagio.BagReader(tmp_path / 'empty')
    with pytest.raises(FileNotFoundError):
        bagio.BagReader(tmp_path / 'empty')
    assert issubclass(bagio.BagNotFoundError, bagio.BagError)


def test_bytes_that_do_not_decode_are_a_corrupt_bag_error(tmp_path):
    bag = _write_demo_bag(tmp_path / 'b', n_gyro=1, n_fix=1)
    with bagio.BagReader(bag) as r, pytest.raises(
            bagio.BagCorruptError, match=r'b: a sensor_msgs/msg/NavSatFix message does not '
                                         r'decode \(SerdeError: '):
        r.deserialize(b'\x00\x01\x00\x00\x07', 'sensor_msgs/msg/NavSatFix')


# --- ROS 1 bags ---------------------------------------------------------------------------

_ROS1_POINT_MSG = 'float64 x\nfloat64 y\nstring label\n'


def _write_ros1_bag(path: Path) -> Path:
    """A real ROS 1 bag (rosbags' rosbag1 Writer, ROS 1 Noetic definitions): ten fixes,
    a latched string, and a type outside Jazzy defined only by the bag."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ros1 = get_typestore(Stores.ROS1_NOETIC)
    ros1.register(get_types_from_msg(_ROS1_POINT_MSG, 'my_msgs/msg/Point2'))
    R = ros1.types
    with Writer(path) as w:
        fix = w.add_connection('/fix', 'sensor_msgs/msg/NavSatFix', typestore=ros1)
        note = w.add_connection('/note', 'std_msgs/msg/String', typestore=ros1, latching=1)
        point = w.add_connection('/point', 'my_msgs/msg/Point2', typestore=ros1)
        w.write(note, 0, ros1.serialize_ros1(R['std_msgs/msg/String']('hello'),
                                             'std_msgs/msg/String'))
        for i in range(10):
            header = R['std_msgs/msg/Header'](i, R['builtin_interfaces/msg/Time'](i, 5), 'gps')
            msg = R['sensor_msgs/msg/NavSatFix'](
                header, R['sensor_msgs/msg/NavSatStatus'](0, 1), 37.0 + i, -122.0, 1.0,
                np.arange(9.0), 2)
            w.write(fix, i * 10**9, ros1.serialize_ros1(msg, 'sensor_msgs/msg/NavSatFix'))
        w.write(point, 5 * 10**9, ros1.serialize_ros1(
            R['my_msgs/msg/Point2'](1.5, -2.0, 'p'), 'my_msgs/msg/Point2'))
    return path


def test_a_ros1_bag_is_read_as_its_rosbag2_conversion_would_be(tmp_path):
    bag = _write_ros1_bag(tmp_path / 'drive.bag')
    with bagio.BagReader(bag) as r:
        assert {n: (t.msgtype, t.count) for n, t in r.topics.items()} == {
            '/fix': ('sensor_msgs/msg/NavSatFix', 10), '/note': ('std_msgs/msg/String', 1),
            '/point': ('my_msgs/msg/Point2', 1)}
        assert r.topics['/note'].qos == [bagio.QOS_LATCHED]
        assert (r.start_ns, r.end_ns) == (0, 9 * 10**9)
        fixes = [r.deserialize(m.data, m.msgtype) for m in r.messages(topics=['/fix'])]
        assert [f.latitude for f in fixes] == [37.0 + i for i in range(10)]
        assert (fixes[3].header.stamp.sec, fixes[3].header.stamp.nanosec,
                fixes[3].header.frame_id) == (3, 5, 'gps')
        assert list(fixes[3].position_covariance) == list(np.arange(9.0))
        point = next(r.messages(topics=['/point']))
        p = r.deserialize(point.data, point.msgtype)
        assert (p.x, p.y, p.label) == (1.5, -2.0, 'p')
        assert [m.t_ns for m in r.messages(start_ns=4 * 10**9, stop_ns=6 * 10**9)] == \
            [4 * 10**9, 5 * 10**9, 5 * 10**9]


def test_a_ros1_bag_copies_into_a_rosbag2_bag(tmp_path):
    bag = _write_ros1_bag(tmp_path / 'drive.bag')
    n, skipped = bagio.copy_bag(bag, tmp_path / 'copy')
    assert (n, skipped) == (12, {})
    with RosbagsReader(tmp_path / 'copy') as r:
        assert r.message_count == 12


def test_a_cut_ros1_bag_is_named(tmp_path):
    bag = _write_ros1_bag(tmp_path / 'drive.bag')
    cut = tmp_path / 'cut.bag'
    cut.write_bytes(bag.read_bytes()[:600])
    with pytest.raises(bagio.BagCorruptError, match=r'cut\.bag: unreadable ROS 1 bag \('):
        bagio.BagReader(cut).open()


# --- bags written by other tools --------------------------------------------------------

def test_real_husky_bag_lists_its_three_topics():
    assert bagio.list_topics(HUSKY) == {
        '/imu/data': ('sensor_msgs/msg/Imu', 11865),
        '/husky_velocity_controller/odom': ('nav_msgs/msg/Odometry', 3952),
        '/fix': ('sensor_msgs/msg/NavSatFix', 989),
    }


def test_bag_written_by_rosbag2_itself_is_read_completely():
    # rosbags' own Reader yields no message from this bag (channel ids differ from the
    # order of metadata.yaml); we read all 20.
    with bagio.BagReader(BAGS / 'rosbag2_talker') as r:
        msgs = list(r.messages())
        texts = [r.deserialize(m.data, m.msgtype).data for m in msgs if m.topic == '/topic']
    assert len(msgs) == 20
    assert texts == [f'Hello, world! {i}' for i in range(10)]


def test_split_bag_is_read_across_its_files_in_time_order():
    with bagio.BagReader(BAGS / 'rosbag2_wbag') as r:
        assert len(r.files) == 5
        times = [m.t_ns for m in r.messages()]
        assert r.message_count == 6074
    assert len(times) == 6074
    assert times == sorted(times)


def test_types_not_installed_decode_from_the_bags_own_schemas():
    with bagio.BagReader(BAGS / 'rosbag2_cdr_test') as r:
        msg = next(r.messages(topics=['/test_topic']))
        basic = r.deserialize(msg.data, msg.msgtype)
    assert hasattr(basic, 'int32_value')


def test_unparseable_service_event_schema_is_reported_not_fatal():
    with bagio.BagReader(BAGS / 'rosbag2_bag_with_topics_and_service_events') as r:
        assert r.can_decode('test_msgs/msg/Strings')
        assert not r.can_decode('test_msgs/srv/BasicTypes_Event')
        event = next(r.messages(topics=['/test_service1/_service_event']))
        with pytest.raises(bagio.BagTypeError,
                           match=r'cannot decode test_msgs/srv/BasicTypes_Event: its schema'):
            r.deserialize(event.data, event.msgtype)
        assert sum(1 for _ in r.messages()) == 10


def test_flushed_messages_survive_a_writer_that_never_closes(tmp_path):
    """What a SIGKILLed recorder leaves: no summary, no metadata.yaml; recover reads it."""
    bag = bagio.BagWriter(tmp_path / 'b').open()
    bag.add_topic('/lvnav/gyro/volts', 'geometry_msgs/msg/Vector3Stamped')
    for i in range(100):
        bag.write('/lvnav/gyro/volts', i, _vector3_stamped(i, 2.5))
    bag.flush()
    bag.write('/lvnav/gyro/volts', 100, _vector3_stamped(100, 2.5))  # still in memory
    killed = tmp_path / 'killed'
    shutil.copytree(tmp_path / 'b', killed)  # the files as they are on disk now
    bag.close()
    assert not (killed / 'metadata.yaml').exists()
    with pytest.raises(bagio.BagCorruptError, match='truncated bag file'):
        bagio.BagReader(killed).open()
    with bagio.BagReader(killed, recover=True) as r:
        assert [m.t_ns for m in r.messages()] == list(range(100))


def test_copy_with_recover_turns_a_truncated_bag_into_a_finalized_one(tmp_path):
    bag, _ = _copy_husky_truncated(tmp_path, 0.5)
    with bagio.BagReader(bag, recover=True) as r:
        readable = list(r.messages())
    n, skipped = bagio.copy_bag(bag, tmp_path / 'repaired', recover=True)
    assert n == len(readable) > 0
    assert skipped == {}
    with bagio.BagReader(tmp_path / 'repaired') as r:  # strict mode: a healthy bag now
        assert list(r.messages()) == readable
        assert r.problems == []
    with RosbagsReader(tmp_path / 'repaired') as r:
        assert sum(c.msgcount for c in r.connections) == n


def test_copy_keeps_types_we_do_not_have_with_the_bags_schema(tmp_path):
    n, _ = bagio.copy_bag(BAGS / 'rosbag2_cdr_test', tmp_path / 'copy')
    with bagio.BagReader(tmp_path / 'copy') as r:
        assert n == r.message_count == 7
        msg = next(r.messages(topics=['/test_topic']))
        assert hasattr(r.deserialize(msg.data, msg.msgtype), 'int32_value')


def test_copy_keeps_service_events_whose_schema_does_not_parse(tmp_path):
    bag = BAGS / 'rosbag2_bag_with_topics_and_service_events'
    n, skipped = bagio.copy_bag(bag, tmp_path / 'copy')  # metadata.yaml has their hash
    assert (n, skipped) == (10, {})
    assert bagio.list_topics(tmp_path / 'copy') == bagio.list_topics(bag)


def test_copy_leaves_out_what_it_cannot_describe_and_says_why(tmp_path):
    src = tmp_path / 'bare'
    src.mkdir()  # the .mcap alone: no metadata.yaml, so no hash for the service events
    shutil.copy(BAGS / 'rosbag2_bag_with_topics_and_service_events'
                / 'bag_with_topics_and_service_events.mcap', src)
    n, skipped = bagio.copy_bag(src, tmp_path / 'copy')
    assert set(skipped) == {'/test_service1/_service_event', '/test_service2/_service_event'}
    assert 'no type hash and no usable schema' in skipped['/test_service1/_service_event']
    assert n == 2
