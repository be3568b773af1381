"""Fixtures for sim_bridge process tests: a vehicle on free ports and a client."""

from __future__ import annotations

import pytest

from tests.helpers import Client, SimBridge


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


# Slow like every module of this folder (real processes, seconds per test), but
# marked here rather than in the file while another change rewrites these two
# modules; move the mark into them (pytestmark) once both changes are merged.
SLOW_MODULES_MARKED_HERE = ("test_offboard_signing.py", "test_sim_bridge_signing.py")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in SLOW_MODULES_MARKED_HERE:
            item.add_marker(pytest.mark.slow)
