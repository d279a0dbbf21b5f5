"""etcd v3 through its gRPC gateway (etcd3gw): every call with a timeout, failover across members.

`--journal etcd://HOST:PORT[,HOST:PORT...]/PREFIX` names the cluster's client endpoints
and the key prefix under which this deployment's fleets live; `etcds://` is the same over
TLS, with a CA, a client certificate and an etcd user as `dispatcher.etcd_security` says.
A call goes to the member that answered last; a member that refuses the connection,
times out or answers 5xx (no leader, leader changed) is left for the next one, round
after round, until `retry_s` has passed: a killed member costs one refused connection,
an etcd leader election about a second. A 4xx answer (a request too large, a compacted revision, a
lease not found) is the cluster's verdict and is not retried, and neither is a TLS
handshake that fails on a certificate with every member (waiting does not cure that).

One `EtcdClient` per thread: requests' sessions are not meant to be shared.
"""

from __future__ import annotations

import base64
import re
import time
from dataclasses import dataclass
from typing import Any

from dispatcher.errors import DispatcherError
from dispatcher.etcd_security import PLAIN, EtcdSecurity

REQUEST_S = 2.0  # one HTTP call; loopback answers in 5-20 ms, 250 ms at load 20 (measured)
RETRY_S = 6.0  # failover rounds before giving up: covers an etcd leader election (~1-2 s)
ROUND_PAUSE_S = 0.1  # between rounds once every member failed
API_PATH = "/v3/"  # the gateway's path from etcd 3.4 on (Debian bookworm ships 3.4.23)
_PREFIX_RE = re.compile(r"^[A-Za-z0-9_.-]+(/[A-Za-z0-9_.-]+)*$")


class EtcdError(DispatcherError):
    """etcd refused a request, or the URL naming it is wrong (the message says which)."""


class EtcdUnavailable(EtcdError):
    """No member of the cluster answered within the retry time."""


class EtcdTlsError(EtcdError):
    """Every member refused the TLS handshake, or failed this client's check of it."""


class EtcdAuthError(EtcdError):
    """etcd refused this client's user, password or certificate."""


@dataclass(frozen=True)
class EtcdTarget:
    """Where the journal lives: the members' client endpoints and the key prefix."""

    endpoints: tuple[tuple[str, int], ...]
    prefix: str
    tls: bool = False  # etcds://: HTTPS to every member

    def url(self) -> str:
        return (("etcds://" if self.tls else "etcd://")
                + ",".join(f"{h}:{p}" for h, p in self.endpoints) + "/" + self.prefix)


SCHEMES = ("etcd://", "etcds://")


def is_etcd_url(journal: str | None) -> bool:
    return bool(journal) and str(journal).startswith(SCHEMES)


def parse_etcd_url(url: str) -> EtcdTarget:
    """`etcd[s]://HOST:PORT[,HOST:PORT...]/PREFIX`; EtcdError naming what is wrong."""
    if not url.startswith(SCHEMES):
        raise EtcdError(f"--journal {url!r}: an etcd journal is etcd://HOST:PORT[,...]/PREFIX "
                        "(etcds://... over TLS)")
    scheme = next(s for s in SCHEMES if url.startswith(s))
    hosts, slash, prefix = url[len(scheme):].partition("/")
    if not slash or not _PREFIX_RE.match(prefix):
        raise EtcdError(f"--journal {url!r}: PREFIX must be chunks of [A-Za-z0-9_.-] "
                        "separated by '/' (e.g. etcd://127.0.0.1:2379/antfleet)")
    endpoints = []
    for part in hosts.split(","):
        host, colon, port = part.rpartition(":")
        if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise EtcdError(f"--journal {url!r}: {part!r} is not HOST:PORT")
        endpoints.append((host.strip("[]"), int(port)))
    return EtcdTarget(tuple(endpoints), prefix, tls=scheme == "etcds://")


def b64(data: str | bytes) -> str:
    raw = data.encode() if isinstance(data, str) else data
    return base64.b64encode(raw).decode()


def unb64(text: str | None) -> bytes:
    return base64.b64decode(text) if text else b""


def prefix_end(prefix: str) -> str:
    """The range end that selects every key starting with `prefix` (ASCII prefixes)."""
    return prefix[:-1] + chr(ord(prefix[-1]) + 1)


@dataclass(frozen=True)
class Kv:
    key: str
    value: bytes
    create_revision: int
    mod_revision: int
    lease: int = 0


def kvs_of(response: dict[str, Any]) -> list[Kv]:
    """The key-values of a range response (or a txn's `response_range`)."""
    return [Kv(unb64(kv.get("key")).decode(), unb64(kv.get("value")),
               int(kv.get("create_revision", 0)), int(kv.get("mod_revision", 0)),
               int(kv.get("lease", 0))) for kv in response.get("kvs", ())]


def put_op(key: str, value: bytes, lease: int = 0) -> dict[str, Any]:
    body: dict[str, Any] = {"key": b64(key), "value": b64(value)}
    if lease:
        body["lease"] = str(lease)
    return {"request_put": body}


def range_op(key: str, end: str | None = None, limit: int = 0) -> dict[str, Any]:
    body: dict[str, Any] = {"key": b64(key)}
    if end is not None:
        body["range_end"] = b64(end)
    if limit:
        body["limit"] = str(limit)
    return {"request_range": body}


def delete_op(key: str, end: str | None = None) -> dict[str, Any]:
    body: dict[str, Any] = {"key": b64(key)}
    if end is not None:
        body["range_end"] = b64(end)
    return {"request_delete_range": body}


def created_at(key: str, revision: int) -> dict[str, Any]:
    """A txn compare: `key` was created at `revision` (0: it does not exist)."""
    return {"key": b64(key), "result": "EQUAL", "target": "CREATE",
            "create_revision": str(revision)}


@dataclass
class _Member:
    """One member's client, and this client's auth token there (etcd users only)."""

    where: str
    api: Any  # etcd3gw.Etcd3Client
    token: str | None = None


# What a TLS refusal says in requests' SSLError (verification failed, the member wants a
# certificate or rejects ours, or it speaks plain HTTP): waiting does not cure any of it.
_TLS_REFUSALS = ("certificate", "unknown ca", "wrong_version_number", "wrong version number")


def _tls_refused(text: str) -> bool:
    low = text.lower()
    return "sslerror" in low and any(m in low for m in _TLS_REFUSALS)


class EtcdClient:
    """The cluster, as one client that fails over between its members."""

    def __init__(self, endpoints: tuple[tuple[str, int], ...], timeout: float = REQUEST_S,
                 retry_s: float = RETRY_S, security: EtcdSecurity = PLAIN) -> None:
        import etcd3gw

        if not endpoints:
            raise EtcdError("no etcd endpoints given")
        self.endpoints = endpoints
        self.retry_s = retry_s
        self.security = security
        protocol = "https" if security.tls else "http"
        self._members = [_Member(f"{h}:{p}", etcd3gw.Etcd3Client(
            host=h, port=p, protocol=protocol, timeout=timeout, api_path=API_PATH,
            session=security.session())) for h, p in endpoints]
        self._current = 0
        self.failovers = 0
        self.authentications = 0

    def post(self, path: str, body: dict[str, Any], retry_s: float | None = None
             ) -> dict[str, Any]:
        """POST `body` to the gateway's `path`, failing over; the JSON answer."""
        from etcd3gw import exceptions as ex

        deadline = time.monotonic() + (self.retry_s if retry_s is None else retry_s)
        last = ""
        while True:
            refused = 0  # members that refused the TLS handshake this round
            for _ in range(len(self._members)):
                member = self._members[self._current]
                try:
                    return self._post(member, path, body)
                except (ex.ConnectionFailedError, ex.ConnectionTimeoutError,
                        ex.InternalServerError) as exc:
                    text = exc.detail_text or ""
                    last = f"{member.where}: {type(exc).__name__} {text}".strip()
                    refused += _tls_refused(text)
                    self._current = (self._current + 1) % len(self._members)
                    self.failovers += 1
                except ex.Etcd3Exception as exc:
                    raise refusal(path, exc, self.security) from None
            if refused == len(self._members):
                raise EtcdTlsError(f"TLS with every etcd member failed ({_tls_hint(last)}); "
                                   f"last: {last[:300]}")
            if time.monotonic() >= deadline:
                raise EtcdUnavailable(f"no etcd member answered {path} (tried "
                                      f"{len(self._members)} for {self.retry_s:g} s; last: "
                                      f"{last[:300]}){self._scheme_hint(last)}")
            time.sleep(ROUND_PAUSE_S)

    def _post(self, member: _Member, path: str, body: dict[str, Any]) -> dict[str, Any]:
        """One request to one member, authenticated first when an etcd user is set; an
        expired token (etcd forgets one unused for --auth-token-ttl) is renewed once."""
        from etcd3gw import exceptions as ex

        if self.security.user and member.token is None:
            self._authenticate(member)
        api = member.api
        try:
            return dict(api.post(api.get_url(path), json=body))
        except ex.Etcd3Exception as exc:
            if member.token is None or "invalid auth token" not in (exc.detail_text or ""):
                raise
        self._authenticate(member)
        return dict(api.post(api.get_url(path), json=body))

    def _authenticate(self, member: _Member) -> None:
        from etcd3gw import exceptions as ex

        api = member.api
        api.session.headers.pop("Authorization", None)
        member.token = None
        try:
            r = api.post(api.get_url("auth/authenticate"),
                         json={"name": self.security.user, "password": self.security.password})
        except (ex.ConnectionFailedError, ex.ConnectionTimeoutError, ex.InternalServerError):
            raise  # the member is down: the caller fails over
        except ex.Etcd3Exception as exc:
            raise EtcdAuthError(f"etcd at {member.where} refused --etcd-user "
                                f"{self.security.user!r}: {reason(exc)}") from None
        member.token = str(r.get("token", ""))
        api.session.headers["Authorization"] = member.token
        self.authentications += 1

    def _scheme_hint(self, last: str) -> str:
        """A member speaking the other protocol looks like one that hangs up: say so."""
        if not self.security.tls and "RemoteDisconnected" in last:
            return " (a member serving TLS hangs up on plain HTTP like this: etcds://?)"
        if self.security.tls and "UNEXPECTED_EOF" in last:
            return " (a member serving plain HTTP hangs up on TLS like this: etcd://?)"
        return ""

    def txn(self, compare: list[dict[str, Any]], success: list[dict[str, Any]],
            failure: list[dict[str, Any]] | None = None) -> tuple[bool, list[Any], int]:
        """(succeeded, the branch's responses, the revision after it)."""
        r = self.post("kv/txn", {"compare": compare, "success": success,
                                 "failure": failure or []})
        return (bool(r.get("succeeded", False)), list(r.get("responses", [])),
                int(r.get("header", {}).get("revision", 0)))

    def range(self, key: str, end: str | None = None, limit: int = 0, revision: int = 0
              ) -> tuple[list[Kv], bool, int]:
        """(key-values in key order, whether more follow, the revision read at)."""
        body = range_op(key, end, limit)["request_range"]
        if revision:
            body["revision"] = str(revision)
        r = self.post("kv/range", body)
        return kvs_of(r), bool(r.get("more", False)), int(r.get("header", {}).get("revision", 0))

    def grant(self, ttl: int) -> tuple[int, int]:
        """A new lease: (id, granted TTL seconds)."""
        r = self.post("lease/grant", {"TTL": str(ttl), "ID": "0"})
        return int(r["ID"]), int(r.get("TTL", ttl))

    def keepalive(self, lease: int, retry_s: float | None = None) -> int:
        """Renew `lease`: its TTL again, or 0 when it is gone (expired or revoked)."""
        r = self.post("lease/keepalive", {"ID": str(lease)}, retry_s)
        return max(0, int(r.get("result", {}).get("TTL", 0)))

    def revoke(self, lease: int, retry_s: float | None = None) -> None:
        """Revoke `lease` (its keys go at once); a lease already gone is fine."""
        try:
            self.post("kv/lease/revoke", {"ID": str(lease)}, retry_s)
        except EtcdError as exc:
            if "lease not found" not in str(exc):
                raise

    def compact(self, revision: int) -> None:
        """Drop the key history before `revision` (current keys stay; see etcd_journal)."""
        try:
            self.post("kv/compaction", {"revision": str(revision)})
        except EtcdError as exc:
            if "compacted" not in str(exc):  # someone compacted further already: fine
                raise

    def close(self) -> None:
        for m in self._members:
            m.api.session.close()


def reason(exc: Any) -> str:
    """etcd's own message from a gateway error (its JSON body), else the raw text."""
    import json

    text = str(getattr(exc, "detail_text", "") or exc).strip()
    try:
        doc = json.loads(text)
    except ValueError:
        doc = None
    if isinstance(doc, dict):
        text = str(doc.get("message") or doc.get("error") or text)
    return text[:300]


# etcd's refusals that a configuration causes, and what to change.
_HINTS = (
    ("user name is empty", "etcd's auth is on: give --etcd-user and --etcd-password-file"),
    ("permission denied", "the etcd user needs a read-write role on the journal's prefix"),
    ("CommonName of client", "etcd's auth is on and its gateway refuses a client "
     "certificate with a common name: use one without (gen_certs.sh's etcd-client.pem)"),
)


def refusal(path: str, exc: Any, security: EtcdSecurity) -> EtcdError:
    """The error for etcd's verdict on `path`: an EtcdAuthError when credentials cause it."""
    why = reason(exc)
    hint = next((h for marker, h in _HINTS if marker in why), None)
    if hint is None:
        return EtcdError(f"etcd refused {path}: {why}")
    user = f" (user {security.user!r})" if security.user else ""
    return EtcdAuthError(f"etcd refused {path}{user}: {why}; {hint}")


def _tls_hint(last: str) -> str:
    low = last.lower()
    if "wrong version number" in low or "wrong_version_number" in low:
        return "the members speak plain HTTP: etcd://"
    if "verify failed" in low:
        return "their certificates are not signed by --etcd-ca, or do not name the host"
    if "certificate required" in low or "bad certificate" in low or "unknown ca" in low:
        return ("they want a client certificate signed by their CA: --etcd-cert and "
                "--etcd-key")
    return "see the error"


__all__ = ["EtcdAuthError", "EtcdClient", "EtcdError", "EtcdTarget", "EtcdTlsError",
           "EtcdUnavailable", "Kv", "SCHEMES", "b64",
           "created_at", "delete_op", "is_etcd_url", "kvs_of", "parse_etcd_url", "prefix_end",
           "put_op", "range_op", "unb64"]
