"""``sim_bridge``: a PX4-like software vehicle on MAVLink 2 / UDP, or (``--backend``)
the simulator a real PX4 / ArduPilot SITL flies (sim_bridge/backends/).

Parses arguments, applies them as overrides to the config file (validated
by the same strict loader), and hands over to the runner.
"""

from __future__ import annotations

import argparse
import signal
import sys
import traceback
from typing import Any

from quadcore.config import ConfigError, from_mapping, load_yaml, resolve_path, shipped_config
from quadcore.io.keyfile import SigningKeyError
from quadcore.io.sockets import signal_wakeup
from sim_bridge.config import SimBridgeConfig

DEFAULT_CONFIG = shipped_config("sim_bridge/default.yaml")

# (flag, dotted config key(s), type, help)
OVERRIDES: list[tuple[str, tuple[str, ...], Any, str]] = [
    ("--backend", ("backend",), str,
     "mavlink (default: the PX4-like MAVLink vehicle), px4-sitl (the simulator of a real "
     "PX4 SITL: TCP, HIL messages, lockstep) or ardupilot-json (the physics of ArduPilot "
     "SITL --model JSON); see docs/autopilots.md"),
    ("--persona", ("persona",), str,
     "mavlink backend: px4 (default: speak as PX4) or ardupilot (speak as ArduCopter: "
     "ArduCopter mode numbers, GUIDED, SRn_ streams, ArduPilot parameters)"),
    ("--px4-port", ("px4_sitl.tcp_port",), int,
     "px4-sitl: TCP port to listen on for PX4's simulator_mavlink (4560)"),
    ("--ardupilot-port", ("ardupilot_json.udp_port",), int,
     "ardupilot-json: UDP port to listen on for SITL's servo packets (9002)"),
    ("--udp", ("link.api_port",), int,
     "offboard/API port on the peer address to send to (PX4: 14540)"),
    ("--gcs-port", ("link.gcs_port",), int, "GCS port to send to (14550); 0 disables the GCS link"),
    ("--bind", ("link.bind_address",), str, "local address to bind (default loopback 127.0.0.1)"),
    ("--bind-port", ("link.bind_port",), int, "local UDP port to listen on (default 14580)"),
    ("--peer-address", ("link.peer_address",), str, "address the API/GCS ports are on"),
    ("--vehicle", ("vehicle_config",), str, "vehicle YAML (configs/vehicle/px4_quad_x.yaml)"),
    ("--scenario", ("scenario_config",), str,
     "scenario YAML: physics/control rates, start point, disturbances, seed"),
    ("--lockstep-rate-hz", ("lockstep.rate_hz",), float,
     "lockstep control period rate (default: the scenario's control_rate_hz)"),
    ("--lockstep-spin-s", ("lockstep.spin_s",), float,
     "lockstep: poll this long for the answer before sleeping; use only when the "
     "vehicle has a CPU of its own (default 0: sleep at once)"),
    ("--fifo-priority", ("realtime.fifo_priority",), int,
     "real time: SCHED_FIFO priority of the vehicle's loop when allowed (default 0: the "
     "normal scheduler; offboard passes its scheduler.fifo_priority to its bundled vehicle)"),
    ("--latency-s", ("impairment.uplink.latency_s", "impairment.downlink.latency_s"), float,
     "link latency [s], both directions"),
    ("--jitter-s", ("impairment.uplink.jitter_s", "impairment.downlink.jitter_s"), float,
     "extra uniform delay in [0, jitter] [s], both directions"),
    ("--loss-prob", ("impairment.uplink.loss_prob", "impairment.downlink.loss_prob"), float,
     "probability that a datagram/message is lost, both directions"),
    ("--impairment-seed", ("impairment.seed",), int, "seed of the link impairment"),
    ("--noise-seed", ("noise.seed",), int, "seed of the state noise"),
    ("--odometry-hz", ("telemetry.odometry_hz",), float, "default ODOMETRY rate [Hz]"),
    ("--offboard-loss-timeout-s", ("fc.offboard_loss_timeout_s",), float,
     "COM_OF_LOSS_T: offboard setpoint timeout [s]"),
    ("--offboard-loss-action", ("fc.offboard_loss_action",), str,
     "failsafe on offboard loss: hold or land"),
    ("--disarm-preflight-s", ("fc.disarm_preflight_s",), float,
     "COM_DISARM_PRFLT: disarm when armed on the ground without takeoff [s]; 0 off"),
    ("--disarm-land-s", ("fc.disarm_after_land_s",), float,
     "COM_DISARM_LAND: disarm this long after landing [s]; 0 off"),
    ("--log", ("log.directory",), str, "write sim_bridge.tlog and truth.csv into this directory"),
    ("--signing-key-file", ("link.signing_key_file",), str,
     "MAVLink 2 signing: key file (64 hex digits, or a passphrase hashed with SHA-256 as "
     "MAVProxy does; must not be accessible by others). Signs all it sends, drops unsigned "
     "(except HEARTBEAT, RADIO_STATUS), wrongly signed and replayed frames"),
]  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="sim_bridge",
        description="A PX4-like software quadrotor speaking MAVLink 2 over UDP "
        "(sysid 1, compid 1), or with --backend px4-sitl / ardupilot-json the same "
        "physics under a real PX4 / ArduPilot SITL. Settings come from --config; each "
        "option below overrides one key of it. Runs until SIGINT/SIGTERM.",
    )
    ap.add_argument("--config", default=DEFAULT_CONFIG, help="sim_bridge YAML (shipped default)")
    for flag, _keys, tp, help_text in OVERRIDES:
        ap.add_argument(flag, type=tp, default=None, help=help_text)
    ap.add_argument("--start", choices=("hover", "landed", "scenario"), default=None,
                    help="start landed, airborne in hover, or as the scenario says")  # fmt: skip
    ap.add_argument("--lockstep", action="store_true", default=None,
                    help="lockstep mode: the vehicle advances one control period per "
                    "setpoint it receives (see docs/sim_bridge.md)")  # fmt: skip
    ap.add_argument("--noise", action=argparse.BooleanOptionalAction, default=None,
                    help="seeded Gaussian noise on the published state")  # fmt: skip
    ap.add_argument("--max-time-s", type=float, default=None,
                    help="stop after this much simulated time")  # fmt: skip
    for direction in ("uplink", "downlink"):
        ap.add_argument(f"--{direction}-outage", action="append", default=None,
                        metavar="START:DURATION",
                        help=f"{direction} outage: everything lost during [START, START + "
                        "DURATION) s of vehicle time; repeatable")  # fmt: skip
    ap.add_argument("--fail-at-s", type=float, default=None, metavar="S",
                    help="fault injection: raise an internal error at vehicle time S "
                    "(tests the error exit: logs flushed, exit code 1)")  # fmt: skip
    return ap


def _outages(flag: str, values: list[str]) -> list[dict]:
    out = []
    for v in values:
        try:
            start, duration = (float(x) for x in v.split(":"))
        except ValueError:
            raise ConfigError(f"{flag}: expected START:DURATION in seconds, got {v!r}") from None
        out.append({"start_s": start, "duration_s": duration})
    return out


def _set(data: dict, dotted: str, value: Any) -> None:
    *heads, last = dotted.split(".")
    for h in heads:
        nxt = data.get(h)
        if not isinstance(nxt, dict):
            nxt = {}
            data[h] = nxt
        data = nxt
    data[last] = value


def load(args: argparse.Namespace) -> SimBridgeConfig:
    path = resolve_path(args.config)
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping")
    for flag, keys, _tp, _h in OVERRIDES:
        value = getattr(args, flag.lstrip("-").replace("-", "_"))
        if value is not None:
            for k in keys:
                _set(data, k, value)
    if args.start is not None:
        _set(data, "start_condition", None if args.start == "scenario" else args.start)
    if args.lockstep:
        _set(data, "lockstep.enabled", True)
    if args.noise is not None:
        _set(data, "noise.enabled", args.noise)
    for direction in ("uplink", "downlink"):
        values = getattr(args, f"{direction}_outage")
        if values:
            _set(data, f"impairment.{direction}.outages", _outages(f"--{direction}-outage", values))
    return from_mapping(data, SimBridgeConfig, source=f"{path} (with command-line overrides)")


EXIT_OK, EXIT_ERROR, EXIT_CONFIG = 0, 1, 2


def main(argv: list[str] | None = None) -> int:
    """Exit codes: 0 stopped (SIGINT/SIGTERM, --max-time-s), 1 internal error while
    running (logs flushed and closed first), 2 bad config/CLI/key (nothing started)."""
    args = build_parser().parse_args(argv)
    try:
        cfg = load(args)
        if cfg.backend == "mavlink":
            from sim_bridge.runner import Runner

            runner = Runner(cfg)
        else:
            from sim_bridge.backends import make_runner

            runner = make_runner(cfg)
    except (ConfigError, SigningKeyError, OSError) as exc:
        print(f"sim_bridge: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    runner.fail_at_s = args.fail_at_s

    def on_signal(_signum: int, _frame: object) -> None:
        runner.stop = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if cfg.backend == "mavlink":
        runner.signal_wake = signal_wakeup()
    print(runner.describe(), flush=True)
    code = EXIT_OK
    try:
        if cfg.backend != "mavlink":
            runner.run(max_time_s=args.max_time_s)  # closes (flushes) the logs
        elif args.max_time_s is not None:
            max_steps = round(args.max_time_s * runner.vehicle.physics_rate_hz)
            try:
                if runner.lockstep:
                    runner.run_lockstep(max_steps=max(1, max_steps // runner.lockstep_substeps))
                else:
                    runner.run_realtime(max_steps=max_steps)
            finally:
                runner.close()
        else:
            runner.run()  # closes (flushes) the logs whatever happens
    except Exception as exc:  # an error exit: logs are already closed by the finally
        print(f"sim_bridge: error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        traceback.print_exc(file=sys.stderr)
        code = EXIT_ERROR
    print(f"sim_bridge: stats {runner.statistics_json()}", file=sys.stderr, flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
