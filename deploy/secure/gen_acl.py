r"""Write the secure Zenoh configs of a fleet: a router with mTLS + access control, one client each.

    .venv/bin/python deploy/secure/gen_acl.py deploy/fleet.toml --certs CERT_DIR --out OUT_DIR \
        [--listen tls/127.0.0.1:7447] [--connect tls/127.0.0.1:7447] [--auth tls|usrpwd] \
        [--peer-router tls/site-a.example:7447]
    .venv/bin/python deploy/secure/gen_acl.py --list-robots deploy/fleet.toml
    .venv/bin/python deploy/secure/gen_acl.py --list-clients deploy/fleet.toml

OUT_DIR gets `router.json5` (per-robot and per-client rules built by `antfleet.acl`)
and one client-mode config per identity: `dispatcher.json5`, `recorder.json5`,
`vda5050-bridge.json5` (the VDA 5050 bridge: it publishes for every robot),
`client.json5` (or `client-<id>.json5` per listed `[[clients]]`), `robot-<id>.json5`;
pass each to its process with `--zenoh-config`.
Certificates come from `gen_certs.sh` (same identities); paths are written
absolute so the configs work from any directory. With `--auth usrpwd` (no TLS)
it also writes `credentials.txt` with fresh random passwords.

The router listens on loopback unless `--listen` says otherwise (other hosts:
`--listen tls/0.0.0.0:7447` or the site's address). OUT_DIR is created 0700 and
every file in it 0600 (created so, never chmod-ed after): the usrpwd configs and
`credentials.txt` hold passwords, and the ACL tells who may do what.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import stat
import sys
from pathlib import Path

from antfleet import acl
from schemas.config import load_fleet_config
from schemas.errors import SchemaError

DEFAULT_PORT = 7447


def private_dir(path: Path) -> None:
    """Create `path` (and parents) 0700; warn if it already exists and others may enter it."""
    if path.is_dir():
        if path.stat().st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            print(f"gen_acl: warning: {path} is open to group/others; its files stay 0600",
                  file=sys.stderr)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.mkdir(mode=0o700)
    os.chmod(path, 0o700)  # mkdir's mode is cut by the umask, never widened: make it exact


def write_private(path: Path, text: str) -> None:
    """Write `text` to `path` as a 0600 file, never readable by others even for a moment.

    A fresh file is opened O_EXCL with mode 0600 and renamed over `path`, so an
    existing `path` of a wider mode is replaced, not reused.
    """
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _write(path: Path, conf: dict[str, object], header: str) -> None:
    # JSON is valid JSON5; the comment header is JSON5 only (zenoh reads JSON5).
    write_private(path, f"// {header}\n" + json.dumps(conf, indent=2) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", help="fleet config (TOML or JSON)")
    p.add_argument("--list-robots", action="store_true",
                   help="print the fleet's robot ids, one a line, and exit")
    p.add_argument("--list-clients", action="store_true",
                   help="print the identities (certificate names) of the fleet's clients, "
                        "one a line, and exit")
    p.add_argument("--certs", default="certs", help="directory written by gen_certs.sh")
    p.add_argument("--out", default=None, help="directory for the generated configs")
    p.add_argument("--listen", action="append", default=None,
                   help=f"router endpoint, repeatable (default tls/127.0.0.1:{DEFAULT_PORT}, "
                        "this host only; other hosts: tls/0.0.0.0:7447 or the site's address)")
    p.add_argument("--connect", action="append", default=None,
                   help="endpoint the clients dial, repeatable "
                        f"(default tls/127.0.0.1:{DEFAULT_PORT})")
    p.add_argument("--peer-router", action="append", default=[], metavar="ENDPOINT",
                   help="another site's router to link with, repeatable (multi-site)")
    p.add_argument("--auth", choices=["tls", "usrpwd"], default="tls",
                   help="identify peers by certificate CN (default) or by user name")
    args = p.parse_args(argv)

    try:
        cfg = load_fleet_config(args.config)
    except SchemaError as exc:
        print(f"gen_acl: {exc}", file=sys.stderr)
        return 1
    robot_ids = [r.robot_id for r in cfg.robots]
    client_ids = cfg.client_ids()
    if args.list_robots:
        print("\n".join(robot_ids))
        return 0
    if args.list_clients:
        print("\n".join(acl.client_identity(c) for c in client_ids))
        return 0
    if args.out is None:
        p.error("--out is required unless --list-robots or --list-clients")
    who_all = acl.identities(robot_ids, client_ids)

    out = Path(args.out)
    private_dir(out)
    certs = str(Path(args.certs).resolve())
    scheme = "tls" if args.auth == "tls" else "tcp"
    listen = args.listen or [f"{scheme}/127.0.0.1:{DEFAULT_PORT}"]
    connect = args.connect or [f"{scheme}/127.0.0.1:{DEFAULT_PORT}"]
    header = f"generated by deploy/secure/gen_acl.py from {args.config}; regenerate, don't edit"

    passwords: dict[str, str] = {}
    credentials = out / "credentials.txt"
    if args.auth == "usrpwd":
        passwords = {who: secrets.token_urlsafe(18) for who in who_all}
        # One `user:password` a line: the format of zenoh's usrpwd dictionary_file.
        write_private(credentials, "".join(f"{u}:{pw}\n" for u, pw in passwords.items()))

    _write(out / "router.json5",
           acl.router_config(cfg.fleet, robot_ids, listen, peers=args.peer_router,
                             auth=args.auth, cert_dir=certs,
                             credentials_file=str(credentials.resolve()),
                             client_ids=client_ids, operator_ids=cfg.operator_ids()),
           header)
    for who in who_all:
        _write(out / f"{who}.json5",
               acl.identity_config(who, connect, auth=args.auth, cert_dir=certs,
                                   password=passwords.get(who)), header)
    print(f"wrote router.json5 and {len(who_all)} client configs to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
