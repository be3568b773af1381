"""The PX4 simulator protocol (simulator_mavlink), sans I/O: MAVLink messages from
sensor samples and rotor commands from HIL_ACTUATOR_CONTROLS, through pymavlink.

What PX4 reads, from src/modules/simulation/simulator_mavlink/SimulatorMavlink.cpp
and .hpp (PX4/PX4-Autopilot @ 002cb24e474fef08ba0c0fe47d656b4c4146ea41):

- HIL_SENSOR (handle_message_hil_sensor, update_sensors): a group is used only
  when all its bits of ``fields_updated`` are set (``(fields_updated & ACCEL) ==
  ACCEL``): ACCEL 0b111, GYRO 0b111000, MAG 0b111000000, BARO 0b1101000000000
  (abs_pressure, pressure_alt, temperature), DIFF_PRESS 0b10000000000. ``id`` 0
  is the primary IMU: its ``time_usec`` sets PX4's clock (px4_clock_settime) and
  advances lockstep (px4_lockstep_progress); ids >= 3 are rejected. Accelerometer
  [m/s^2] and gyro [rad/s] body FRD, id 0 as a FIFO sample (scale g/2048, range
  +-16 g; scale and range 2000 deg/s); mag [gauss]; abs_pressure [hPa] (x100 to
  Pa); temperature [degC], taken only with BARO.
- HIL_GPS: lat, lon [degE7], alt [mm] (as MSL and ellipsoid), eph, epv [cm],
  vel, vn, ve, vd [cm/s], cog [cdeg] (65535: unknown), fix_type,
  satellites_visible, id (one sensor_gps instance per id); time_usec is taken as
  UTC time.
- HIL_STATE_QUATERNION: ground truth only (vehicle_*_groundtruth topics):
  attitude_quaternion (body FRD -> NED), roll/pitch/yawspeed [rad/s] FRD, lat,
  lon [degE7], alt [mm], vx, vy, vz [cm/s] NED, and xacc, yacc, zacc divided by
  1000 into vehicle_local_position ax, ay, az [m/s^2] (NED). MAVLink documents
  these as mG; PX4 reads mm/s^2, and Gazebo classic sends 1000 x m/s^2: we send
  what PX4 reads, the NED kinematic acceleration x 1000.
- HIL_ACTUATOR_CONTROLS (actuator_controls_from_outputs): controls[i] =
  actuator_outputs_sim output i (motors scaled to [0, 1] by pwm_out_sim,
  PWMSim.cpp @ 171b2508c5c21bedfaa18c2efcdbd4629ff313c7), all 0 while disarmed;
  mode = 1 | 128 when armed; flags bit 0 set with the lockstep scheduler.
- PX4 sends a HEARTBEAT first (autopilot 12) and a COMMAND_LONG
  SET_MESSAGE_INTERVAL(HIL_STATE_QUATERNION, 5000 us).

Units at this edge: time_usec [us] of the simulated clock; the rest as above.
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from quadcore.rotations import quat_conj, quat_rotate  # noqa: E402
from sim_bridge.backends.sensors import BaroSample, GpsSample, ImuSample  # noqa: E402
from sim_bridge.vehicle import Snapshot  # noqa: E402

M = mavlink
# SimulatorMavlink.hpp: enum class SensorSource
ACCEL = 0b111
GYRO = 0b111000
MAG = 0b111000000
BARO = 0b1101000000000
DIFF_PRESS = 0b10000000000
PRIMARY_IMU_ID = 0  # sets PX4's clock and lockstep
MODE_FLAG_ARMED = 128  # HIL_ACTUATOR_CONTROLS.mode (mode_flag_armed)
FLAG_LOCKSTEP = 1  # HIL_ACTUATOR_CONTROLS.flags bit 0
COG_UNKNOWN = 65535
# ids of the simulator's frames: Gazebo classic's mavlink_interface uses (1, 200)
SIM_SYSID, SIM_COMPID = 1, 200
_I16 = 32767
_U16 = 65535


def _i16(v: float) -> int:
    return max(-_I16, min(_I16, round(v)))


def _u16(v: float) -> int:
    return max(0, min(_U16 - 1, round(v)))


def hil_sensor(
    time_usec: int,
    imu: ImuSample,
    mag_frd_gauss: tuple[float, float, float] | None = None,
    baro: BaroSample | None = None,
) -> M.MAVLink_hil_sensor_message:
    """IMU every call; MAG and BARO fields (and their bits) only when given."""
    ax, ay, az = imu.accel_frd_m_s2
    gx, gy, gz = imu.gyro_frd_rad_s
    fields = ACCEL | GYRO
    mx = my = mz = 0.0
    p_hpa = alt_m = 0.0
    temp_degc = 0.0
    if mag_frd_gauss is not None:
        mx, my, mz = mag_frd_gauss
        fields |= MAG
    if baro is not None:
        p_hpa, temp_degc, alt_m = baro.pressure_hpa, baro.temperature_degc, baro.pressure_alt_m
        fields |= BARO
    return M.MAVLink_hil_sensor_message(
        time_usec, ax, ay, az, gx, gy, gz, mx, my, mz, p_hpa, 0.0, alt_m, temp_degc, fields,
        PRIMARY_IMU_ID,
    )  # fmt: skip


def hil_gps(
    utc_usec: int, gps: GpsSample, eph_m: float, epv_m: float, satellites: int
) -> M.MAVLink_hil_gps_message:
    """A 3D fix. time_usec carries ``utc_usec``: PX4 takes it as the UTC time
    (the sample's own time is the HIL_SENSOR clock, which PX4 runs on)."""
    vn, ve, vd = gps.vel_ned_m_s
    speed_cm_s = math.hypot(vn, ve) * 100.0
    cog = COG_UNKNOWN
    if speed_cm_s >= 1.0:
        cog = round(math.degrees(math.atan2(ve, vn)) * 100.0) % 36000
    return M.MAVLink_hil_gps_message(
        utc_usec, 3, gps.lat_e7, gps.lon_e7, round(gps.alt_amsl_m * 1000.0),
        _u16(eph_m * 100.0), _u16(epv_m * 100.0), _u16(speed_cm_s),
        _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0), cog, satellites, 0, 0,
    )  # fmt: skip


def hil_state_quaternion(
    time_usec: int,
    truth: Snapshot,
    lat_lon_e7: tuple[int, int],
    alt_amsl_m: float,
    accel_ned_m_s2: tuple[float, float, float],
) -> M.MAVLink_hil_state_quaternion_message:
    """Ground truth. Airspeeds without wind: true = |v|, indicated = forward body speed."""
    vn, ve, vd = truth.vel_ned_m_s
    v_frd = quat_rotate(quat_conj(truth.q_ned_frd), truth.vel_ned_m_s)
    p, q, r = truth.omega_frd_rad_s
    return M.MAVLink_hil_state_quaternion_message(
        time_usec, list(truth.q_ned_frd), p, q, r, lat_lon_e7[0], lat_lon_e7[1],
        round(alt_amsl_m * 1000.0), _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0),
        _u16(max(v_frd[0], 0.0) * 100.0), _u16(math.sqrt(vn * vn + ve * ve + vd * vd) * 100.0),
        *(_i16(a * 1000.0) for a in accel_ned_m_s2),
    )  # fmt: skip


def heartbeat() -> M.MAVLink_heartbeat_message:
    """The simulator's heartbeat (a generic, non-autopilot component)."""
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GENERIC, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def requested_state_interval_us(msg: M.MAVLink_message) -> int | None:
    """PX4's SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION: the interval [us]
    (-1 off; 0 is 'default' and returned as None), else None."""
    if msg.get_type() != "COMMAND_LONG" or msg.command != M.MAV_CMD_SET_MESSAGE_INTERVAL:
        return None
    if round(msg.param1) != M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
        return None
    if not math.isfinite(msg.param2) or msg.param2 == 0:
        return None
    return -1 if msg.param2 < 0 else round(msg.param2)


def motor_controls(
    msg: M.MAVLink_hil_actuator_controls_message, rotor_for_motor: tuple[int, ...]
) -> tuple[list[float], bool]:
    """controls[i] (motor i+1, [0, 1]) rearranged into our rotor order, and the
    armed flag. Validation and the speed mapping are the vehicle's own
    (sim_bridge.fc.setpoints.motors_from_hil_actuator_controls)."""
    u = [0.0] * len(rotor_for_motor)
    for i, rotor in enumerate(rotor_for_motor):
        u[rotor] = msg.controls[i]
    return u, bool(msg.mode & MODE_FLAG_ARMED)
