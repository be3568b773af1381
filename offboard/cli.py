"""``offboard``: fly a controller over MAVLink (see docs/offboard.md, docs/controllers.md).

Parses arguments, applies them as overrides to the config file (validated by
the same strict loader), and hands over to :func:`offboard.app.run`.
Exit codes: :class:`offboard.link.session.ExitCode`.
"""

from __future__ import annotations

import argparse
import sys

from offboard.config import (
    DEFAULT_CONFIG,
    OUTPUT_LEVELS,
    LinkSpec,
    SchedulerSpec,
    load_offboard_config,
    replace_nested,
)
from offboard.link.phases import ExitCode
from quadcore.config import ConfigError, field_range
from quadcore.io.keyfile import SigningKeyError, load_signing_key


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse exits 2 = ExitCode.USAGE
        self.print_usage(sys.stderr)
        self.exit(int(ExitCode.USAGE), f"offboard: error: {message}\n")


def _in_range(schema: type, name: str, kind: type, what: str, unit: str = ""):
    """An argparse type for ``schema.name``, with the range its spec declares: a bad
    value is a usage error naming the option (exit 2)."""
    lo, hi = field_range(schema, name)

    def parse(v: str):
        try:
            x = kind(v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a {what}: {v!r}") from None
        if not lo <= x <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo:g}, {hi:g}]{unit}, got {v}")
        return x

    return parse


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="offboard",
        description="Fly a controller (the paper's IBS / IBS-CF, SE(3), a PX4-style cascade or "
        "your own, docs/controllers.md) over MAVLink 2 / UDP at a fixed "
        "rate, as a companion computer would. By default it starts the bundled software "
        "vehicle (sim_bridge) on the port and flies the paper's helix.",
        epilog="Exit codes: "
        + ", ".join(f"{c.value} {c.name.lower()}" for c in ExitCode)
        + ". See docs/offboard.md.",
    )
    ap.add_argument("--controller", metavar="NAME",
                    help="ibs, ibs_cf, se3, px4_cascade, an installed plug-in's name, or "
                    "pkg.module:Class (default: from --config)")  # fmt: skip
    ap.add_argument("--list-controllers", action="store_true",
                    help="list the controllers found (built-in, installed) and exit")  # fmt: skip
    ap.add_argument("--vehicle-config", metavar="FILE",
                    help="airframe YAML (configs/vehicle/): the controller's nominal vehicle "
                    "and the bundled vehicle's physics")  # fmt: skip
    ap.add_argument("--udp", type=_in_range(LinkSpec, "port", int, "port number"),
                    metavar="PORT", help="UDP port to bind (14540)")  # fmt: skip
    ap.add_argument("--vehicle", choices=("bundled", "external"), help="default bundled")
    ap.add_argument("--output", choices=OUTPUT_LEVELS, help="output level (default motors)")
    ap.add_argument(
        "--rate-hz",
        type=_in_range(SchedulerSpec, "rate_hz", float, "number", " Hz"),
        help="control rate (default: the scenario's)",
    )
    ap.add_argument("--scenario", metavar="FILE", help="scenario YAML (paper_helix.yaml)")
    ap.add_argument("--config", metavar="FILE", help=f"offboard YAML ({DEFAULT_CONFIG.name})")
    ap.add_argument("--controller-config", metavar="FILE", help="controller gains YAML")
    ap.add_argument("--lockstep", action=argparse.BooleanOptionalAction, default=None)
    ap.add_argument("--compensate", action=argparse.BooleanOptionalAction, default=None,
                    help="latency compensation (predict the state forward)")  # fmt: skip
    ap.add_argument("--compensation-latency-ms", type=float,
                    help="latency the compensator assumes (default: measured)")  # fmt: skip
    ap.add_argument("--latency-ms", type=float, help="bundled vehicle: injected link latency")
    ap.add_argument("--jitter-ms", type=float, help="bundled vehicle: uniform extra delay")
    ap.add_argument("--loss", type=float, help="bundled vehicle: datagram loss probability")
    ap.add_argument("--start", choices=("landed", "hover"),
                    help="bundled vehicle start (hover: airborne at the start)")  # fmt: skip
    ap.add_argument("--start-mode", choices=("hold", "offboard"),
                    help="bundled vehicle: mode when starting airborne")  # fmt: skip
    ap.add_argument("--persona", choices=("px4", "ardupilot"),
                    help="bundled vehicle: speak as PX4 (default) or as ArduCopter")  # fmt: skip
    ap.add_argument("--end", choices=("land", "hold"), help="after the flight (default land)")
    ap.add_argument("--log-dir", metavar="DIR", help="parent of the run folder (runs/)")
    ap.add_argument("--no-figures", action="store_true", help="skip the figures")
    ap.add_argument("--heartbeat-timeout-s", type=float, help="wait this long for a vehicle")
    ap.add_argument("--phase-lock", action=argparse.BooleanOptionalAction, default=None,
                    help="real time: lock the ticks to the state arrivals (default)")  # fmt: skip
    ap.add_argument("--spin-us", type=float,
                    help="real time: poll this long before each deadline, not sleep")  # fmt: skip
    ap.add_argument("--fifo-priority", type=int, metavar="N",
                    help="real time: SCHED_FIFO priority of offboard and the bundled vehicle "
                    "when allowed (default 20); 0: the normal scheduler")  # fmt: skip
    ap.add_argument("--signing-key-file", metavar="FILE",
                    help="MAVLink 2 signing: 64 hex digits or a passphrase (SHA-256), mode 600; "
                    "sign all sent, verify all received (default off)")  # fmt: skip
    return ap


OVERRIDES = (
    ("controller", "controller"),
    ("controller_config", "controller_config"),
    ("vehicle_config", "vehicle_config"),
    ("udp", "link.port"),
    ("vehicle", "vehicle"),
    ("output", "output"),
    ("rate_hz", "scheduler.rate_hz"),
    ("scenario", "scenario_config"),
    ("lockstep", "lockstep"),
    ("compensate", "compensation.enabled"),
    ("start", "bundled.start_condition"),
    ("start_mode", "bundled.start_mode"),
    ("persona", "bundled.persona"),
    ("end", "session.end_action"),
    ("log_dir", "log.directory"),
    ("heartbeat_timeout_s", "session.heartbeat_timeout_s"),
    ("signing_key_file", "link.signing_key_file"),
    ("phase_lock", "scheduler.align_to_state"),
    ("fifo_priority", "scheduler.fifo_priority"),
)


def load(args: argparse.Namespace):
    cfg = load_offboard_config(args.config)
    for attr, key in OVERRIDES:
        v = getattr(args, attr)
        if v is not None:
            cfg = replace_nested(cfg, key, v)
    if args.latency_ms is not None:
        cfg = replace_nested(cfg, "bundled.latency_s", args.latency_ms * 1e-3)
    if args.compensation_latency_ms is not None:
        cfg = replace_nested(cfg, "compensation.latency_s", args.compensation_latency_ms * 1e-3)
    if args.jitter_ms is not None:
        cfg = replace_nested(cfg, "bundled.jitter_s", args.jitter_ms * 1e-3)
    if args.loss is not None:
        cfg = replace_nested(cfg, "bundled.loss_prob", args.loss)
    if args.spin_us is not None:
        cfg = replace_nested(cfg, "scheduler.spin_s", args.spin_us * 1e-6)
    if args.no_figures:
        cfg = replace_nested(cfg, "log.figures", False)
    return cfg


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.list_controllers:
        from offboard.controllers.registry import available_controllers, format_controller_list

        print(format_controller_list(available_controllers()))
        return int(ExitCode.OK)
    try:
        cfg = load(args)
        key = None
        if cfg.link.signing_key_file is not None:  # checked before anything starts
            key = load_signing_key(cfg.link.signing_key_file)
        # the configs, the port and the bundled vehicle first: the vehicle starts up
        # while offboard imports the rest (offboard/launch.py)
        from offboard.launch import Launch

        launch = Launch.begin(cfg)
        try:
            from offboard.app import format_summary, run
        except BaseException:
            launch.abandon()
            raise
        result = run(cfg, signing_key=key, launch=launch)
    except ConfigError as exc:
        print(f"offboard: bad configuration: {exc}", file=sys.stderr)
        return int(ExitCode.USAGE)
    except SigningKeyError as exc:
        print(f"offboard: bad signing key (link.signing_key_file): {exc}", file=sys.stderr)
        return int(ExitCode.USAGE)
    except OSError as exc:
        print(f"offboard: {exc}", file=sys.stderr)
        return int(ExitCode.USAGE)
    print(format_summary(result.summary), flush=True)
    if result.run_dir is not None:
        print(f"offboard: run folder {result.run_dir}", flush=True)
    if result.exit_code is not ExitCode.OK:
        print(f"offboard: {result.reason}", file=sys.stderr, flush=True)
    return int(result.exit_code)


if __name__ == "__main__":
    sys.exit(main())
