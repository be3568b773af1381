"""``sim_bridge --backend ardupilot-json`` against a peer that sends servo packets
and reads state as ArduPilot SITL's SIM_JSON does (tests/integration/ardupilot_peer.py),
over real UDP between real processes: both packet sizes, the frame_count rules, the
motor order and the signs of what comes back."""

from __future__ import annotations

import json
import math
import socket

import pytest

from tests.helpers import SimBridge, free_udp_port
from tests.integration.ardupilot_peer import ArduPilotPeer

G = 9.81  # px4_quad_x.yaml gravity_m_s2
Q_LEVEL_EAST = (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))  # hover.yaml's yaw: NED heading 90 deg
PWM_HOVER = 1000 + round(1000 * math.sqrt(2.25 * 9.81 / 64.8))  # u = w_h / w_max, linear PWM


@pytest.fixture
def backend():
    """Factory: ``make(*cli_args) -> (SimBridge, ArduPilotPeer)``; stopped at teardown."""
    started = []

    def make(*args: str, channels: int = 16):
        port = free_udp_port()
        sim = SimBridge("--backend", "ardupilot-json", "--ardupilot-port", str(port), *args)
        assert f"ardupilot-json backend listening on udp 127.0.0.1:{port}" in sim.banner
        peer = ArduPilotPeer(port, channels=channels)
        started.append((sim, peer))
        return sim, peer

    yield make
    for sim, peer in started:
        peer.close()
        assert sim.stop() == 0, sim.stats_line


def _stats(sim: SimBridge) -> dict:
    return json.loads(sim.stats_line.split("sim_bridge: stats ", 1)[1])


def test_both_packet_sizes_landed_state_and_time(backend):
    sim, peer = backend("--start", "landed")
    times = []
    for _ in range(20):
        s = peer.exchange([1000] * 4)  # motors stopped (MOT_PWM_MIN)
        times.append(s["timestamp"])
        assert s["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -G], abs=1e-9)  # specific force
        assert s["imu"]["gyro"] == pytest.approx([0.0] * 3, abs=1e-12)
        assert s["position"] == pytest.approx([0.0] * 3, abs=1e-12)  # NED from home
        assert s["velocity"] == pytest.approx([0.0] * 3, abs=1e-12)
        assert s["quaternion"] == pytest.approx(Q_LEVEL_EAST, abs=1e-12)  # [w, x, y, z] FRD->NED
    peer.channels = 32  # SERVO_32_ENABLE: magic 29569, 72 bytes, frame_count goes on
    for _ in range(20):
        times.append(peer.exchange([1000] * 4 + [1500] * 28)["timestamp"])
    # one frame = one physics step at frame_rate 1000 Hz: the timestamp is the physics time
    assert times == pytest.approx([k * 1e-3 for k in range(1, 41)], abs=1e-12)
    climb = [peer.exchange([1900] * 4) for _ in range(300)]  # all motors near full: climb
    assert climb[-1]["position"][2] < -0.3 and climb[-1]["velocity"][2] < -1.0
    assert climb[100]["imu"]["accel_body"][2] < -G - 1.0  # thrust beyond weight, along -z body
    sim.stop()
    st = _stats(sim)["ardupilot"]
    assert st["frames"] == 340 and st["replies"] == 340 and st["bad_packets"] == 0


def test_frame_count_repeated_skipped_reset_and_bad_packets(backend):
    sim, peer = backend("--start", "landed")
    for _ in range(200):
        last = peer.exchange([1800] * 4)  # climbing
    assert last["position"][2] < -0.05
    # repeated frame (SITL re-sends when it got no answer): the same state, no step
    n = peer.frame_counter - 1
    peer.send_raw(peer.packet([1800] * 4, frame_count=n))
    again = peer.receive()
    assert peer.replies[-1] == peer.replies[-2] and again["timestamp"] == last["timestamp"]
    peer.frame_counter = n + 1  # SITL: the answer to the re-sent frame n moves it to n + 1
    # frames missed: one step, whatever the gap
    peer.frame_counter += 2
    after_gap = peer.exchange([1800] * 4)
    assert after_gap["timestamp"] == pytest.approx(last["timestamp"] + 1e-3, abs=1e-12)
    # not servo packets: no answer
    peer.send_raw(b"\x00" * 40)  # wrong magic
    peer.send_raw(peer.packet([1000] * 4)[:-2])  # wrong size
    with pytest.raises(socket.timeout):
        peer.receive(timeout_s=0.3)
    # frame_count back to 0: SITL restarted, the vehicle starts over at time 0
    peer.frame_counter = 0
    reset = peer.exchange([1000] * 4)
    assert reset["timestamp"] == pytest.approx(1e-3, abs=1e-12)
    assert reset["position"] == pytest.approx([0.0] * 3, abs=1e-12)
    sim.stop()
    st = _stats(sim)["ardupilot"]
    assert (st["repeated"], st["missed"], st["resets"], st["bad_packets"]) == (1, 2, 1, 2)


def test_motor_order_and_body_rate_signs(backend):
    """ArduPilot QUAD X motor order (AP_MotorsMatrix setup_quad_matrix): servo
    channel i = motor i+1; the body rate that follows has the sign an FRD gyro shows.
    Each case starts from hover: frame_count 0 resets the vehicle (a SITL restart)."""
    _sim, peer = backend("--start", "hover")
    cases = (
        ((0, 3), 0, +1),  # motors 1, 4 (front-right, rear-right) slower: roll right
        ((0, 2), 1, -1),  # motors 1, 3 (front-right, front-left) slower: nose down
        ((2, 3), 2, +1),  # CW motors 3, 4 slower (CCW 1, 2 dominate): yaw right
    )
    for channels_slow, axis, sign in cases:
        peer.frame_counter = 0
        pwm = [PWM_HOVER] * 4
        for ch in channels_slow:
            pwm[ch] -= 30
        for _ in range(80):
            s = peer.exchange(pwm)
        assert s["timestamp"] == pytest.approx(0.080, abs=1e-9)  # restarted from hover
        gyro = s["imu"]["gyro"]
        assert sign * gyro[axis] > 0.005, (channels_slow, gyro)  # rad/s after 80 ms
        others = [abs(g) for i, g in enumerate(gyro) if i != axis]
        assert max(others) < 0.2 * abs(gyro[axis]), (channels_slow, gyro)
