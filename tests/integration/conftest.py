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
