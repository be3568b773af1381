"""The link pump: MAVLink between the transport and the session (no clock of its own,
no control law).

It drains the transport, decodes each datagram (every frame into the .tlog),
answers the target at the address its own messages came from (not whoever spoke
last), assembles states (ODOMETRY, or ArduCopter's LOCAL_POSITION_NED +
ATTITUDE_QUATERNION pair, completed by the ACTUATOR_OUTPUT_STATUS or ESC telemetry
of the same time with eq 2's Omega_T) and hands them and the other messages to the
session, which owns the newest state. It sends what the session and
the tick runner produce, each frame into the .tlog too.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from offboard.config import LinkSpec
from offboard.link.autopilot import ArduPilotStateAssembler
from offboard.link.codec import MavCodec
from offboard.link.session import Session
from offboard.link.telemetry import StateSample, decode_odometry, decode_rotor_speeds
from offboard.link.transport import Transport
from offboard.timing.clock import Clock
from quadcore.airframe import Mixer
from quadcore.io.tlog import TlogWriter

ARRIVALS_KEPT = 50  # state arrivals the real-time loop phases its ticks on


class LinkPump:
    def __init__(
        self,
        transport: Transport,
        codec: MavCodec,
        session: Session,
        clock: Clock,
        mixer: Mixer,
        link: LinkSpec,
        unix_time: Callable[[], float],
    ) -> None:
        self.transport, self.codec, self.session = transport, codec, session
        self.clock, self.mixer, self.unix_time = clock, mixer, unix_time
        self.target_sysid = link.target_sysid
        self.actuator_output_is_rpm = link.actuator_output_is_rpm
        self.tlog: TlogWriter | None = None  # set when the run folder is open
        self.rx_count = 0  # messages decoded (from anyone)
        self.invalid_states = 0  # ODOMETRY dropped by decode_odometry (frame, NaN, bounds)
        self.latest_rx_s: float | None = None  # local arrival time of the newest state
        # (local time the state was ready: received and decoded, vehicle time_usec) of
        # the recent states: the phase lock places the ticks after these
        self.arrivals: deque[tuple[float, int]] = deque(maxlen=ARRIVALS_KEPT)
        self.rotor_seen = False  # the vehicle sends rotor speeds (lockstep waits for them)
        self.rotor_stamped = True  # False: ESC_TELEMETRY_1_TO_4 (no time field)
        self.rotor_time_usec = -1
        self.rotor_sum_rad_s = 0.0
        self.ap_state = ArduPilotStateAssembler()  # ArduCopter: LPN + ATTITUDE_QUATERNION

    def send(self, msg) -> None:  # noqa: ANN001 (a pymavlink message)
        frame = self.codec.encode(msg)
        self.transport.send(frame)
        if self.tlog is not None:
            self.tlog.write(self.unix_time(), frame)

    def poll_session(self) -> None:
        """Send what the session has to send now."""
        for m in self.session.poll(self.clock.now_s()):
            self.send(m)

    def receive(self, limit: int | None = None) -> bool:
        """Drain the socket (at most ``limit`` datagrams); True if a new state arrived."""
        new_state = False
        now = self.clock.now_s()
        for data, addr in self.transport.recv_all(limit):
            from_target = False
            for msg in self.codec.decode(data):
                self.rx_count += 1
                if self.tlog is not None:
                    self.tlog.write(self.unix_time(), bytes(msg.get_msgbuf()))
                if msg.get_srcSystem() != self.target_sysid:
                    continue
                if not from_target:  # reply to the vehicle, not to whoever spoke last
                    from_target = True
                    self.transport.set_peer(addr)
                new_state |= self._handle(msg, now)
        return new_state

    def _handle(self, msg, now: float) -> bool:  # noqa: ANN001
        """One message of the target; True if it was a new state."""
        kind = msg.get_type()
        if kind == "ODOMETRY":
            return self._odometry(msg, now)
        if kind in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"):  # ArduCopter
            return self._ardupilot_state(msg, kind, now)
        rs = decode_rotor_speeds(msg, actuator_output_is_rpm=self.actuator_output_is_rpm)
        if rs is None:
            self.session.on_message(msg, now)
            return False
        t_us, w = rs
        self.rotor_seen = True
        self.rotor_stamped = kind != "ESC_TELEMETRY_1_TO_4"
        self.rotor_time_usec = t_us
        self.rotor_sum_rad_s = self.mixer.signed_speed_sum(w)
        self.session.on_rotor_speeds(t_us, self.rotor_sum_rad_s)
        return False

    def _odometry(self, msg, now: float) -> bool:  # noqa: ANN001
        sample = decode_odometry(msg, self.rotor_sum_rad_s)
        if sample is None:
            self.invalid_states += 1
            return False
        return self._on_state(sample, now)

    def _ardupilot_state(self, msg, kind: str, now: float) -> bool:  # noqa: ANN001
        """One half of ArduCopter's state; True if it completed a new one."""
        asm = self.ap_state
        bad = asm.invalid
        pair = (asm.on_local_position(msg) if kind == "LOCAL_POSITION_NED"
                else asm.on_attitude_quaternion(msg))  # fmt: skip
        self.invalid_states += asm.invalid - bad
        if pair is None:
            return False
        t_ms, st = pair
        st = st._replace(rotor_speed_sum_rad_s=self.rotor_sum_rad_s)
        return self._on_state(StateSample(t_ms * 1000, st), now)

    def _on_state(self, sample: StateSample, now: float) -> bool:
        """A decoded state: True if it is new (and now the session's latest)."""
        if not self.session.accept_state_time(sample.time_usec, now):
            return False  # duplicate / reordered / from before a vehicle restart
        self.latest_rx_s = now
        self.arrivals.append((self.clock.now_s(), sample.time_usec))
        self.session.on_state(sample, now)
        return True

    def statistics(self) -> dict:
        return {
            "codec": self.codec.statistics(),
            "transport": self.transport.statistics(),
            "received_messages": self.rx_count,
            "invalid_states": self.invalid_states,
        }
