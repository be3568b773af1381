"""``sim_bridge --backend px4-sitl``: the simulator PX4 SITL's simulator_mavlink
connects to (TCP, sim_bridge listening, as Gazebo classic and jMAVSim do).

One step = 1 / ``px4_sitl.sensor_rate_hz`` (4 ms: n physics steps of the plant):

1. integrate [t_k, t_k+1) with the held rotor commands;
2. send, in one write: HIL_SENSOR stamped t_k+1 (accel + gyro always, MAG and
   BARO at their rates), then HIL_GPS, HIL_STATE_QUATERNION and HEARTBEAT when due;
3. lockstep (after PX4's first HIL_ACTUATOR_CONTROLS, as Gazebo classic's
   mavlink_interface pollForMAVLinkMessages: ``received_first_actuator_ &&
   enable_lockstep_``): wait for the HIL_ACTUATOR_CONTROLS that answers it (at
   most ``lockstep_timeout_s``, then step on and count it). PX4 stamps its answer
   with its clock, which only HIL_SENSOR moves: an answer stamped before the sensor
   just sent (it answers one sent while running free) is applied but does not end
   the wait. Before PX4's first answer, or without lockstep: run on the wall clock,
   one step per period;
4. the newest HIL_ACTUATOR_CONTROLS gives the rotor commands of the next step.

Until PX4's first answer the rotors hold the start speeds (idle when landed). The
first HIL_SENSOR is stamped one step after vehicle time 0, so no stamp is 0
(PX4's "never"). A disconnect ends the session; the vehicle waits for PX4 to
connect again (lockstep restarts with its first answer), until SIGINT/SIGTERM or
``--max-time-s`` of simulated time.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import select  # noqa: E402
import socket  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from sim_bridge.backends import px4_hil  # noqa: E402
from sim_bridge.backends.base import BackendBase, substeps  # noqa: E402
from sim_bridge.backends.motor_order import px4_rotor_for_motor  # noqa: E402
from sim_bridge.backends.sensors import RateSchedule, kinematic_accel_ned_m_s2  # noqa: E402
from sim_bridge.config import SimBridgeConfig  # noqa: E402
from sim_bridge.runner import LOCKSTEP_EPOCH_S  # noqa: E402

M = mavlink
# HIL_GPS UTC time and .tlog stamps: this epoch + simulated time (repeatable)
UTC_EPOCH_S = LOCKSTEP_EPOCH_S
ACCEPT_POLL_S = 0.2
SEND_TIMEOUT_S = 5.0  # PX4 not reading for this long: the session ends


class Px4SitlRunner(BackendBase):
    name = "px4-sitl"

    def __init__(self, cfg: SimBridgeConfig, monotonic: Callable[[], float] = time.monotonic):
        super().__init__(cfg)
        spec = cfg.px4_sitl
        self.spec = spec
        self.monotonic = monotonic
        self.n_sub = substeps(self.vehicle.physics_rate_hz, spec.sensor_rate_hz,
                              "px4_sitl.sensor_rate_hz")  # fmt: skip
        self.step_us = round(1e6 / spec.sensor_rate_hz)
        self.rotor_for_motor = px4_rotor_for_motor(self.vehicle.params)
        self.tx = M.MAVLink(None, srcSystem=px4_hil.SIM_SYSID, srcComponent=px4_hil.SIM_COMPID)
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind((cfg.link.bind_address, spec.tcp_port))  # OSError: exit 2
        self.listener.listen(1)
        self.listener.settimeout(ACCEPT_POLL_S)
        self.stats = {
            "connections": 0, "disconnects": 0, "steps": 0, "lockstep_steps": 0,
            "free_run_steps": 0, "lockstep_timeouts": 0, "hil_sensor": 0, "hil_gps": 0,
            "hil_state_quaternion": 0, "heartbeat_tx": 0, "hil_actuator_controls": 0,
            "heartbeat_rx": 0, "rx_other": 0, "rx_bad": 0, "stale_answers": 0,
            "state_interval_us": None,
        }  # fmt: skip
        self._new_session()
        self.open_logs()

    def _new_session(self) -> None:
        s = self.spec
        self.first_actuator = False
        self.sent_us = 0  # time_usec of the last HIL_SENSOR sent
        self.mag_due = RateSchedule(s.mag_rate_hz)
        self.baro_due = RateSchedule(s.baro_rate_hz)
        self.gps_due = RateSchedule(s.gps_rate_hz)
        self.state_due = RateSchedule(s.state_rate_hz)
        self.hb_due = RateSchedule(s.heartbeat_hz)
        self.rx = M.MAVLink(None)
        self.rx.robust_parsing = True

    def describe(self) -> str:
        a, p = self.listener.getsockname()
        lock = "lockstep" if self.spec.lockstep else "real time"
        start = "landed" if self.vehicle.landed else "airborne"
        return (
            f"sim_bridge: px4-sitl backend listening on tcp {a}:{p} for PX4's simulator_mavlink; "
            f"{lock}, HIL_SENSOR {self.spec.sensor_rate_hz:g} Hz, physics "
            f"{self.vehicle.physics_rate_hz:g} Hz, start {start}"
        )

    # ------------------------------------------------------------------ run
    def run(self, max_time_s: float | None = None) -> None:
        self.max_time_s = max_time_s
        try:
            while not self._done():
                try:
                    conn, _addr = self.listener.accept()
                except TimeoutError:
                    continue
                self.stats["connections"] += 1
                try:
                    self._serve(conn)
                finally:
                    conn.close()
        finally:
            self.close()

    def _done(self) -> bool:
        end = self.max_time_s
        return self.stop or (end is not None and self.vehicle.t_s >= end - 1e-9)

    def _serve(self, conn: socket.socket) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(SEND_TIMEOUT_S)  # reads only after select(); a stuck send ends it
        self._new_session()
        period_s = self.step_us * 1e-6
        wall_next = self.monotonic()
        while not self._done():
            self.step_plant(self.n_sub)
            self.stats["steps"] += 1
            try:
                conn.sendall(self._frames())
            except OSError:
                self.stats["disconnects"] += 1
                return
            if self.logs:
                self.logs.drain()
            if self.spec.lockstep and self.first_actuator:
                got = self._receive(conn, until=self.monotonic() + self.spec.lockstep_timeout_s,
                                    stop_at_actuator=True)  # fmt: skip
                if got is None:
                    return
                self.stats["lockstep_steps"] += 1
                if not got:
                    self.stats["lockstep_timeouts"] += 1
                wall_next = self.monotonic()
            else:
                wall_next += period_s
                if self._receive(conn, until=wall_next, stop_at_actuator=False) is None:
                    return
                self.stats["free_run_steps"] += 1
        if self.logs:
            self.logs.flush()

    def _receive(self, conn: socket.socket, until: float, stop_at_actuator: bool) -> bool | None:
        """Handle what PX4 sends until the monotonic time ``until`` (with
        ``stop_at_actuator``: or until its next HIL_ACTUATOR_CONTROLS, whatever
        else came in the same read handled too). True if one came, None if PX4
        disconnected."""
        got = False
        while True:
            wait_s = until - self.monotonic()
            try:
                readable = select.select([conn], [], [], max(wait_s, 0.0))[0]
            except InterruptedError:
                readable = []
            if not readable:
                if wait_s <= 0.0 or self.stop:
                    return got
                continue
            try:
                data = conn.recv(65536)
            except OSError:
                data = b""
            if not data:
                self.stats["disconnects"] += 1
                return None
            for msg in self._parse(data):
                got |= self._handle(msg)
            if got and stop_at_actuator:
                return True

    def _parse(self, data: bytes) -> list[M.MAVLink_message]:
        errors0 = self.rx.total_receive_errors
        try:
            msgs = self.rx.parse_buffer(data) or []
        except M.MAVError:
            msgs = []
        self.stats["rx_bad"] += self.rx.total_receive_errors - errors0
        return [m for m in msgs if m.get_type() != "BAD_DATA"]

    def _handle(self, msg: M.MAVLink_message) -> bool:
        """True for a HIL_ACTUATOR_CONTROLS (applied from the next step)."""
        mtype = msg.get_type()
        if self.logs:
            self.logs.tlog.write(UTC_EPOCH_S + self.vehicle.t_s, bytes(msg.get_msgbuf()))
        if mtype == "HIL_ACTUATOR_CONTROLS":
            self.stats["hil_actuator_controls"] += 1
            u, armed = px4_hil.motor_controls(msg, self.rotor_for_motor)
            w = self.rotor_command(u)
            if w is not None:
                self.w_cmd, self.armed = w, armed
            self.first_actuator = True
            # PX4's lockstep clock is the HIL_SENSOR time: an answer stamped before the
            # sensor just sent answered an earlier one (sent while running free)
            if msg.flags & px4_hil.FLAG_LOCKSTEP and msg.time_usec < self.sent_us:
                self.stats["stale_answers"] += 1
                return False
            return True
        if mtype == "HEARTBEAT":
            self.stats["heartbeat_rx"] += 1
            return False
        interval = px4_hil.requested_state_interval_us(msg)
        if interval is not None:
            t_us = round(self.vehicle.t_s * 1e6)
            self.state_due.set_interval_us(interval, t_us)
            self.stats["state_interval_us"] = interval
            return False
        self.stats["rx_other"] += 1
        return False

    # ------------------------------------------------------------- sending
    def _frames(self) -> bytes:
        v, sens = self.vehicle, self.sensors
        t_us = round(v.t_s * 1e6)
        truth = v.snapshot()
        noisy = sens.noisy(truth)
        mag = sens.mag_frd_gauss(truth) if self.mag_due.due(t_us) else None
        baro = sens.baro(truth) if self.baro_due.due(t_us) else None
        msgs = [px4_hil.hil_sensor(t_us, sens.imu(noisy), mag, baro)]
        self.sent_us = t_us
        self.stats["hil_sensor"] += 1
        if self.gps_due.due(t_us):
            utc_us = round((UTC_EPOCH_S + v.t_s) * 1e6)
            s = self.spec
            msgs.append(px4_hil.hil_gps(utc_us, sens.gps(noisy), s.gps_eph_m, s.gps_epv_m,
                                        s.gps_satellites))  # fmt: skip
            self.stats["hil_gps"] += 1
        if self.state_due.due(t_us):
            a_ned = kinematic_accel_ned_m_s2(truth, v.params.gravity_m_s2)
            msgs.append(px4_hil.hil_state_quaternion(t_us, truth, sens.latlon_e7(truth),
                                                     sens.alt_amsl_m(truth), a_ned))  # fmt: skip
            self.stats["hil_state_quaternion"] += 1
        if self.hb_due.due(t_us):
            msgs.append(px4_hil.heartbeat())
            self.stats["heartbeat_tx"] += 1
        frames = [self._pack(m) for m in msgs]
        if self.logs:
            for f in frames:
                self.logs.tlog.write(UTC_EPOCH_S + v.t_s, f)
        return b"".join(frames)

    def _pack(self, msg: M.MAVLink_message) -> bytes:
        """One MAVLink 2 frame; the sequence number advances per frame."""
        frame = msg.pack(self.tx)
        self.tx.seq = (self.tx.seq + 1) % 256
        return frame

    def close(self) -> None:
        super().close()
        self.listener.close()

    def statistics(self) -> dict:
        return {**super().statistics(), "px4": dict(self.stats)}
