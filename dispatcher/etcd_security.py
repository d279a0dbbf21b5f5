"""How a dispatcher talks to etcd safely: TLS (the members checked, itself by certificate)
and etcd's own users.

`etcds://HOST:PORT[,...]/PREFIX` is the TLS form of the journal URL; the files come as
options, named here as the command line spells them:

- `--etcd-ca FILE` (required with etcds://): the CA that signed the members' certificates;
  no other CA is trusted, and the environment's `REQUESTS_CA_BUNDLE` and proxies are
  ignored (requests would let them override a session's CA: psf/requests#3829);
- `--etcd-cert FILE` and `--etcd-key FILE` (together): the client certificate, for members
  started with `--client-cert-auth` (mutual TLS);
- `--etcd-user NAME` and `--etcd-password-file FILE` (together, TLS only): an etcd user, for
  a cluster with `etcdctl auth enable`, where roles confine it to its prefix.

etcd3gw takes a CA and a client certificate but knows nothing of etcd's users, so the
client here authenticates itself (`/v3/auth/authenticate`, the token then in every
request's `Authorization` header, as etcd's gateway reads it). etcd's gateway cannot use a
certificate's common name as the user, and once auth is on it refuses a client
certificate that has one: the dispatcher's etcd certificate has none (`gen_certs.sh`).
"""

from __future__ import annotations

import os
import ssl
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dispatcher.errors import DispatcherError

PASSWORD_MAX = 4096  # bytes of a password file read


class EtcdConfigError(DispatcherError):
    """An etcd TLS or user option is wrong (the message names it and why)."""


@dataclass(frozen=True)
class EtcdSecurity:
    """TLS files and an etcd user; the default is plain HTTP without a user."""

    tls: bool = False
    ca: str | None = None
    cert: str | None = None
    key: str | None = None
    user: str | None = None
    password: str | None = field(default=None, repr=False)

    def session(self) -> Any:
        """A requests session that trusts only `ca` and presents `cert`/`key`."""
        import requests

        s = requests.Session()
        s.trust_env = False  # no REQUESTS_CA_BUNDLE over our CA, no proxy in between
        if self.tls:
            s.verify = self.ca if self.ca else True
            if self.cert and self.key:
                s.cert = (self.cert, self.key)
        return s


PLAIN = EtcdSecurity()


def load_security(tls: bool, ca: str | None = None, cert: str | None = None,
                  key: str | None = None, user: str | None = None,
                  password_file: str | None = None) -> EtcdSecurity:
    """Check the options against the URL's scheme and the files; EtcdConfigError naming
    the option and the problem."""
    given = [n for n, v in (("--etcd-ca", ca), ("--etcd-cert", cert), ("--etcd-key", key),
                            ("--etcd-user", user), ("--etcd-password-file", password_file))
             if v is not None]
    if not tls:
        if given:
            raise EtcdConfigError(f"{', '.join(given)}: only with a TLS journal, etcds://HOST:"
                                  "PORT[,...]/PREFIX (etcd:// is plain HTTP)")
        return PLAIN
    if ca is None:
        raise EtcdConfigError("etcds:// needs --etcd-ca FILE: the CA that signed the etcd "
                              "members' certificates")
    if (cert is None) != (key is None):
        raise EtcdConfigError("--etcd-cert and --etcd-key go together (got only "
                              f"{'--etcd-cert' if cert else '--etcd-key'})")
    if (user is None) != (password_file is None):
        raise EtcdConfigError("--etcd-user and --etcd-password-file go together (got only "
                              f"{'--etcd-user' if user else '--etcd-password-file'})")
    if user is not None and not user.strip():
        raise EtcdConfigError("--etcd-user: empty user name")
    _check_ca(ca)
    if cert is not None and key is not None:
        _check_pair(cert, key)
    password = _read_password(password_file) if password_file is not None else None
    return EtcdSecurity(True, ca, cert, key, user, password)


def _readable(option: str, path: str) -> None:
    p = Path(path)
    if not p.is_file():
        raise EtcdConfigError(f"{option} {path}: no such file")
    if not os.access(p, os.R_OK):
        raise EtcdConfigError(f"{option} {path}: not readable by this user")


def _check_ca(ca: str) -> None:
    _readable("--etcd-ca", ca)
    try:
        ssl.create_default_context(cafile=ca)
    except ssl.SSLError as exc:
        raise EtcdConfigError(f"--etcd-ca {ca}: not a PEM CA certificate ({exc.reason})") from None


def _check_pair(cert: str, key: str) -> None:
    _readable("--etcd-cert", cert)
    _readable("--etcd-key", key)
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    try:
        # A key with a pass phrase cannot be used: requests has no way to ask for it.
        ctx.load_cert_chain(cert, key, password=lambda: b"")
    except ssl.SSLError as exc:
        why = ("the key does not belong to the certificate"
               if exc.reason == "KEY_VALUES_MISMATCH" else
               f"cannot load them ({exc.reason or exc}; a key with a pass phrase is not "
               "supported)")
        raise EtcdConfigError(f"--etcd-cert {cert} / --etcd-key {key}: {why}") from None


def _read_password(path: str) -> str:
    _readable("--etcd-password-file", path)
    mode = os.stat(path).st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise EtcdConfigError(f"--etcd-password-file {path}: open to group or others (mode "
                              f"{stat.S_IMODE(mode):04o}); chmod 600 it")
    with open(path, "rb") as fh:
        raw = fh.read(PASSWORD_MAX + 1)
    try:
        lines = raw.decode("utf-8").splitlines()
    except UnicodeDecodeError:
        lines = []
    if len(raw) > PASSWORD_MAX or not lines or not lines[0]:
        raise EtcdConfigError(f"--etcd-password-file {path}: the password must be its first "
                              f"line, 1 to {PASSWORD_MAX} bytes of UTF-8")
    return lines[0]


__all__ = ["EtcdConfigError", "EtcdSecurity", "PLAIN", "load_security"]
