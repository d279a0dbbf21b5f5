"""The etcd TLS and user options, as `dispatcher`, `up --ha` and the benchmark take them."""

from __future__ import annotations

import argparse
from pathlib import Path

from dispatcher.etcd_security import EtcdConfigError, EtcdSecurity, load_security

# (option, attribute, metavar, help)
OPTIONS = (
    ("--etcd-ca", "etcd_ca", "FILE",
     "with an etcds:// journal (required): the CA that signed the etcd members' certificates"),
    ("--etcd-cert", "etcd_cert", "FILE",
     "with etcds://: this dispatcher's client certificate, for members that want one "
     "(--client-cert-auth); with --etcd-key"),
    ("--etcd-key", "etcd_key", "FILE", "the private key of --etcd-cert (no pass phrase)"),
    ("--etcd-user", "etcd_user", "NAME",
     "with etcds://: the etcd user to authenticate as (etcd's auth on); with "
     "--etcd-password-file"),
    ("--etcd-password-file", "etcd_password_file", "FILE",
     "the password of --etcd-user: the file's first line (mode 0600)"),
)


def add_etcd_security_args(p: argparse.ArgumentParser) -> None:
    for flag, dest, metavar, text in OPTIONS:
        p.add_argument(flag, dest=dest, metavar=metavar, default=None, help=text)


def given(args: argparse.Namespace) -> list[str]:
    """The etcd security options given, by name."""
    return [flag for flag, dest, _, _ in OPTIONS if getattr(args, dest, None) is not None]


def etcd_security(args: argparse.Namespace, tls: bool) -> EtcdSecurity:
    """The options, checked against the journal's scheme and their files (EtcdConfigError
    naming the option)."""
    return load_security(tls, args.etcd_ca, args.etcd_cert, args.etcd_key, args.etcd_user,
                         args.etcd_password_file)


def security_argv(args: argparse.Namespace) -> list[str]:
    """The options again, for a child dispatcher: paths absolute (children start elsewhere),
    the password by its file, never on a command line."""
    out: list[str] = []
    for flag, dest, _, _ in OPTIONS:
        value = getattr(args, dest, None)
        if value is not None:
            out += [flag, value if dest == "etcd_user" else str(Path(value).absolute())]
    return out


def certs_dir_argv(certs: Path) -> list[str]:
    """A dispatcher's options for a cluster whose certificates `gen_certs.sh` made in
    `certs`: trust etcd-ca.pem, present etcd-client.pem."""
    d = certs.absolute()
    return ["--etcd-ca", str(d / "etcd-ca.pem"), "--etcd-cert", str(d / "etcd-client.pem"),
            "--etcd-key", str(d / "etcd-client.key")]


__all__ = ["EtcdConfigError", "add_etcd_security_args", "certs_dir_argv", "etcd_security",
           "given", "security_argv"]
