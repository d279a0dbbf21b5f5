"""The effective fleet config of a launch: a file or the built-in fleet, with overrides."""

from __future__ import annotations

from pathlib import Path

from schemas.config import FleetConfig, RobotConfig, default_fleet, load_fleet_config
from schemas.mapspec import WarehouseMapSpec


def effective_config(path: str | None, robots: int | None, speed: float | None) -> FleetConfig:
    """Load `path` (or the built-in fleet) and apply `--robots` / `--speed`.

    More robots than the config lists are added with the first robot's
    kinematics and footprint, starting at further docks of a warehouse map.
    """
    cfg = load_fleet_config(path) if path else default_fleet(robots or 4)
    updates: dict[str, object] = {}
    if speed is not None:
        updates["speed"] = speed
    if robots is not None and robots != len(cfg.robots):
        if robots < len(cfg.robots):
            updates["robots"] = cfg.robots[:robots]
        else:
            base = cfg.robots[0]
            extra = [RobotConfig(robot_id=f"r{i + 1}", start=f"dock{i + 1}",
                                 kinematics=base.kinematics, footprint=base.footprint)
                     for i in range(len(cfg.robots), robots)]
            updates["robots"] = [*cfg.robots, *extra]
            if isinstance(cfg.map, WarehouseMapSpec) and cfg.map.docks < robots:
                updates["map"] = cfg.map.model_copy(update={"docks": robots})
    if not updates:
        return cfg
    return FleetConfig.model_validate({**cfg.model_dump(), **{
        k: (v.model_dump() if hasattr(v, "model_dump") else
            [r.model_dump() for r in v] if isinstance(v, list) else v)
        for k, v in updates.items()}})


def write_config(cfg: FleetConfig, run_dir: Path) -> Path:
    """Write the effective config as JSON for the children to read."""
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / "fleet.json"
    path.write_text(cfg.model_dump_json(indent=2))
    return path
