"""Fixtures for sim_bridge process tests: a vehicle on free ports and a client."""

from __future__ import annotations

import pytest

from tests.helpers import Client, SimBridge
from tests.integration.offboard_run import Result, run_offboard, short_scenario


@pytest.fixture
def vehicle_and_client():
    """Factory: ``make(*cli_args) -> (SimBridge, Client)``; stopped at teardown (rc 0)."""
    started = []

    def make(*args: str):
        sim = SimBridge(*args)
        client = Client(sim.api_port)
        started.append((sim, client))
        assert client.wait_heartbeat(5.0) is not None, "no heartbeat from sim_bridge"
        return sim, client

    yield make
    for sim, client in started:
        client.close()
        rc = sim.stop()
        assert rc == 0, f"sim_bridge exit code {rc}: {sim.stats_line}"


@pytest.fixture(scope="session")
def ground_session_lockstep(tmp_path_factory) -> Result:  # noqa: ANN001
    """The main command's whole session in lockstep, as a user starts it (defaults:
    ibs_cf, motors, figures; the bundled vehicle, landed): arm, takeoff, settle, 3 s
    of the paper helix, land, disarm. Flown once for the tests that read different
    things of the same run: its phases and tracking (test_offboard_lockstep.py) and
    the vehicle's ULog (test_sim_bridge_ulog.py)."""
    tmp = tmp_path_factory.mktemp("ground_session")
    sc = short_scenario(tmp, 3.0)
    return run_offboard("--lockstep", "--scenario", str(sc), log_dir=tmp / "runs")


# Slow like every module of this folder (real processes, seconds per test), but
# marked here rather than in the file while another change rewrites these two
# modules; move the mark into them (pytestmark) once both changes are merged.
SLOW_MODULES_MARKED_HERE = ("test_offboard_signing.py", "test_sim_bridge_signing.py")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in SLOW_MODULES_MARKED_HERE:
            item.add_marker(pytest.mark.slow)
