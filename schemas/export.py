"""Export the JSON Schema of every model (the wire, log and file formats)."""

from __future__ import annotations

import json
from pathlib import Path

from schemas.registry import all_models


def json_schema(model_name: str) -> dict[str, object]:
    return all_models()[model_name].model_json_schema()


def export_schemas(out_dir: str | Path) -> list[Path]:
    """Write `<Model>.schema.json` for every model into `out_dir`; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, model in sorted(all_models().items()):
        path = out / f"{name}.schema.json"
        path.write_text(json.dumps(model.model_json_schema(), indent=2, sort_keys=True) + "\n")
        written.append(path)
    return written


__all__ = ["export_schemas", "json_schema"]
