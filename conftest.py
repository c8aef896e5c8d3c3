"""Repository-wide pytest set-up: the loopback guard for every test that starts ROS, and
one ROS domain per pytest-xdist worker (tools/run_tests.sh runs two), so that the nodes
and topics of tests running at the same time never meet."""

import os

import pytest

from lvnav_sim.testing import require_loopback_env

_WORKER = os.environ.get('PYTEST_XDIST_WORKER', '')      # 'gw0', 'gw1', ... or ''
if _WORKER.startswith('gw'):
    # before any rclpy.init: the test's own contexts and every process it launches
    # (they inherit the environment) join this worker's domain
    os.environ['ROS_DOMAIN_ID'] = str(int(os.environ.get('ROS_DOMAIN_ID') or 0) + 1
                                      + int(_WORKER[2:]))


@pytest.fixture(autouse=True)
def _loopback_guard(request):
    """Refuse to run a test marked ``ros`` unless DDS is confined to loopback."""
    if request.node.get_closest_marker('ros') is not None:
        require_loopback_env()


@pytest.fixture
def ros_context():
    """An initialised rclpy context for the test's own probe node, shut down after."""
    import rclpy

    require_loopback_env()
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)
