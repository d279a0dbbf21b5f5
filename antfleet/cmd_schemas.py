"""`antfleet schemas` and `antfleet validate`."""

from __future__ import annotations

import argparse

from schemas.export import export_schemas
from schemas.validate import validate_file


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("schemas", help="export the JSON Schema of every message and file")
    p.add_argument("--out", required=True, metavar="DIR")
    p.set_defaults(func=_schemas)

    v = sub.add_parser("validate", help="check an order, fleet config or map file")
    v.add_argument("kind", choices=["order", "config", "map"])
    v.add_argument("file")
    v.set_defaults(func=_validate)


def _schemas(args: argparse.Namespace) -> int:
    paths = export_schemas(args.out)
    print(f"wrote {len(paths)} schemas to {args.out}")
    return 0


def _validate(args: argparse.Namespace) -> int:
    problems = validate_file(args.kind, args.file)
    if not problems:
        print("OK")
        return 0
    for line in problems:
        print(line)
    return 1
