"""A minimal pymavlink "offboard" process for fault tests: binds the API port, waits
for the vehicle, streams position setpoints (hold where it is) at 50 Hz, switches to
OFFBOARD and prints ``OFFBOARD`` once accepted, then streams until killed.

``python -m tests.integration.setpoint_streamer PORT``
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import sys  # noqa: E402
import time  # noqa: E402

from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
PERIOD_S = 0.02


def main(port: int) -> int:
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=255, source_component=190
    )
    lp = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=10)
    if lp is None:
        return 1
    p = (lp.x, lp.y, lp.z)

    def send() -> None:
        conn.mav.set_position_target_local_ned_send(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FF8, *p, 0, 0, 0, 0, 0, 0, 0, 0
        )

    send()
    conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
    announced = False
    next_t = time.monotonic()
    while True:
        send()
        while (m := conn.recv_match(blocking=False)) is not None:
            if not announced and m.get_type() == "COMMAND_ACK" and m.command == 176:
                print("OFFBOARD" if m.result == 0 else f"REFUSED {m.result}", flush=True)
                announced = True
        next_t += PERIOD_S
        time.sleep(max(0.0, next_t - time.monotonic()))


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1])))
