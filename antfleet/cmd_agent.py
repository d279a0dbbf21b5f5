"""`antfleet agent`: one simulated robot process on the bus."""

from __future__ import annotations

import argparse
from pathlib import Path

from antfleet.cli import CliError
from antfleet.common_args import add_bus_args, check_clock_args, fleet_config, session_settings
from antfleet.signals import stop_event
from schemas.config import FleetConfig
from schemas.robot import Pose2D


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "agent", help="run one simulated robot (plans in, state and events out)",
        description="One simulated robot: follows its plan from robots/<id>/plan, publishes "
                    "its state at agent.state_rate_hz of fleet time (at most 50 Hz wall), "
                    "events, and a liveliness token; yields and asks for a replan on a "
                    "predicted conflict. SIGINT/SIGTERM stop it cleanly (exit 0); an "
                    "injected crash exits 3.")
    p.add_argument("--id", required=True, dest="robot_id", metavar="ROBOT",
                   help="robot id (must be in the fleet config)")
    p.add_argument("--config", metavar="fleet.toml", default=None,
                   help="fleet config (default: the built-in fleet)")
    add_bus_args(p)
    p.add_argument("--start", metavar="X,Y[,THETA]", default=None,
                   help="start pose (default: the robot's start in the config)")
    p.add_argument("--faults", metavar="SPEC", default=None,
                   help="inject faults, e.g. slowdown=0.5,stall=12:5,crash=30,drop_state=0.1")
    p.add_argument("--epoch", type=float, default=None, metavar="UNIX_SECONDS",
                   help="fleet epoch (default: from the first fleet/status)")
    p.add_argument("--speed", type=float, default=None,
                   help="fleet speed factor (default: the config's, or fleet/status's)")
    p.add_argument("--vda5050", metavar="mqtt://HOST:PORT", default=None,
                   help="be a VDA 5050 AGV on this MQTT broker instead (no Zenoh: pair it "
                        "with antfleet vda5050-bridge; --epoch defaults to now, --faults "
                        "is not supported)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from robot_agent.errors import AgentError
    from robot_agent.faults import parse_faults
    from robot_agent.service import AgentOptions, resolve_start, run_agent

    config = fleet_config(args)
    check_clock_args(args)
    try:
        config.robot(args.robot_id)
        faults = parse_faults(args.faults)
        base = Path(args.config).parent if args.config else None
        start = resolve_start(config, args.robot_id, args.start, base)
        if args.vda5050 is not None:
            return _run_vda(args, config, start)
        opts = AgentOptions(robot_id=args.robot_id, config=config,
                            settings=session_settings(args, config.endpoint), start=start,
                            faults=faults, epoch=args.epoch, speed=args.speed)
        return run_agent(opts, stop_event())
    except AgentError as exc:
        raise CliError(str(exc)) from None


def _run_vda(args: argparse.Namespace, config: FleetConfig, start: Pose2D) -> int:
    from vda5050_bridge.agv_service import VdaAgentOptions, run_vda_agent
    from vda5050_bridge.mqtt import parse_broker

    if args.faults:
        raise CliError("--faults is not supported with --vda5050")
    opts = VdaAgentOptions(robot_id=args.robot_id, config=config,
                           broker=parse_broker(args.vda5050), start=start, epoch=args.epoch,
                           speed=args.speed)
    return run_vda_agent(opts, stop_event())
