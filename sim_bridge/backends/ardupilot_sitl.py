"""``sim_bridge --backend ardupilot-json``: the physics of ArduPilot SITL
``--model JSON`` (UDP, sim_bridge listening on 9002, answering each servo packet).

Lockstep on frame_count (ardupilot_json.FrameCounter): a new frame integrates one
frame (n physics steps, n = round(physics rate / frame_rate), at least 1) with the
motor PWM of the packet and answers the state at its end; a repeated frame is
answered with the same state (no step: SITL re-sends a frame whose answer it did
not get); a frame_count lower than the last resets the vehicle to its start and
time to 0 (SITL restarted), then steps. The state's timestamp is the vehicle time,
which SITL follows. No wall clock: SITL sets the pace.

``imu`` is what the vehicle's sensors measure (sensors.py, with ``noise.*``);
position, velocity and quaternion are the truth, from which SITL simulates its own
GPS, compass and barometer (with its SIM_* noise parameters). The position is
measured from the start point on the ground (Vehicle.home_ned_m), SITL's home.
"""

from __future__ import annotations

import socket

from quadcore.config import ConfigError
from sim_bridge.backends import ardupilot_json as aj
from sim_bridge.backends.base import BackendBase
from sim_bridge.backends.motor_order import ardupilot_rotor_for_channel
from sim_bridge.config import SimBridgeConfig

RECV_POLL_S = 0.2


class ArduPilotJsonRunner(BackendBase):
    name = "ardupilot-json"

    def __init__(self, cfg: SimBridgeConfig) -> None:
        super().__init__(cfg)
        self.spec = cfg.ardupilot_json
        try:
            self.rotor_for_channel = ardupilot_rotor_for_channel(self.vehicle.params)
        except ValueError as exc:  # a layout ArduPilot has no quad frame for
            raise ConfigError(f"{cfg.vehicle_config}: {exc}") from None
        self.frames = aj.FrameCounter()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((cfg.link.bind_address, self.spec.udp_port))  # OSError: exit 2
        self.sock.settimeout(RECV_POLL_S)
        self.last_reply: bytes | None = None
        self.replies = 0
        self.sitl_address: tuple[str, int] | None = None
        self.open_logs()

    def describe(self) -> str:
        a, p = self.sock.getsockname()
        return (
            f"sim_bridge: ardupilot-json backend listening on udp {a}:{p} for ArduPilot SITL "
            f"--model JSON; lockstep on frame_count, physics {self.vehicle.physics_rate_hz:g} "
            f"Hz, start {'landed' if self.vehicle.landed else 'airborne'}"
        )

    def run(self, max_time_s: float | None = None) -> None:
        try:
            while not self.stop:
                if max_time_s is not None and self.vehicle.t_s >= max_time_s - 1e-9:
                    break
                try:
                    data, addr = self.sock.recvfrom(4096)
                except TimeoutError:
                    continue
                reply = self.handle(data)
                if reply is not None:
                    self.sock.sendto(reply, addr)
                    self.sitl_address = addr
                    self.replies += 1
                if self.logs:
                    self.logs.drain()
        finally:
            self.close()

    def handle(self, data: bytes) -> bytes | None:
        """The answer to one datagram (None: not a servo packet, dropped)."""
        pkt = aj.decode_servo_packet(data)
        if pkt is None:
            self.frames.stats.bad_packets += 1
            return None
        action = self.frames.classify(pkt.frame_count)
        if action == aj.REPEAT and self.last_reply is not None:
            return self.last_reply
        if action == aj.RESET:
            self.reset_vehicle()
        u = aj.pwm_to_norm(pkt.pwm_us, self.rotor_for_channel, self.spec.pwm_min_us,
                           self.spec.pwm_max_us)  # fmt: skip
        w = self.rotor_command(u)
        if w is not None:
            self.w_cmd = w
            self.armed = any(x > 0.0 for x in u)
        rate = pkt.frame_rate_hz if pkt.frame_rate_hz > 0 else self.vehicle.physics_rate_hz
        self.step_plant(max(1, round(self.vehicle.physics_rate_hz / rate)))
        self.last_reply = self._state()
        return self.last_reply

    def _state(self) -> bytes:
        v = self.vehicle
        truth = v.snapshot()
        imu = self.sensors.imu(self.sensors.noisy(truth))
        # from SITL's origin, its home: the start point on the ground (Vehicle.home_ned_m)
        pos = tuple(p - h for p, h in zip(truth.pos_ned_m, v.home_ned_m, strict=True))
        return aj.state_line(v.t_s, imu.gyro_frd_rad_s, imu.accel_frd_m_s2, pos,
                             truth.vel_ned_m_s, truth.q_ned_frd)  # fmt: skip

    def close(self) -> None:
        super().close()
        self.sock.close()

    def statistics(self) -> dict:
        return {
            **super().statistics(),
            "ardupilot": {**vars(self.frames.stats), "replies": self.replies},
        }
