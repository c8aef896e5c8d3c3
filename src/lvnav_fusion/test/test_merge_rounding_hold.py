"""ekf_node's input merge releases a record stamped exactly at another input's horizon
(its last stamp + 98 % of its period) when it comes: the float rounding of stamps from
integer nanoseconds put the gyro sample 0.98 s after a 1 Hz fix an ulp above the
horizon, and it waited for the next fix (~20 ms late, once per run of bench_latency)."""

import pytest

from lvnav_fusion.ros.input_merge import InputMerge


@pytest.mark.parametrize('start_ns', [10**9, 1_765_000_000 * 10**9])   # sim and wall time
def test_every_gyro_sample_is_released_on_arrival_with_1hz_fixes_and_a_10hz_count(start_ns):
    merge = InputMerge(2.0, 0.5)
    held = []
    for k in range(2000):                       # 40 s at 50 Hz
        t = (start_ns + k * 20_000_000) * 1e-9
        if k % 50 == 0:
            merge.add('compass', t, ('compass', t))
            merge.add('gps', t, ('gps', t))
        if k % 5 == 0:
            merge.add('odometer', t, ('odometer', t))
        merge.add('gyro', t, ('gyro', t))
        released = list(merge.release(merge.horizon()))
        if ('gyro', t) not in released:
            held.append(k)
    assert held == []
