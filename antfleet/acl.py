"""Zenoh access control for a fleet: who may publish, subscribe, query and serve which keys.

Pure: builds the `access_control` block (and the TLS / user-password blocks around
it) of a router's Zenoh config from a fleet's name and robot ids; writing files
(private ones 0600) is `deploy/secure/gen_acl.py`'s job. Every config it builds
bounds reassembled messages (`antfleet.router.MAX_MESSAGE_SIZE`).

The policy (Zenoh 1.x ACL, `default_permission: "deny"`):

- a robot (identity `robot-<id>`) publishes only its own `robots/<id>/state` and
  `robots/<id>/events`, holds only its own `robots/<id>/alive` token and serves only
  its own `robots/<id>/pause`; it reads
  plans, robots' states, fleet status and the map and watches the alive tokens;
- the dispatcher alone publishes plans, fleet status, order status and the map,
  and alone serves `orders/submit`, `orders/cancel` and `map`; it reads everything;
- a client (identity `client-<id>`; `client` for the default client `local`) may query
  only its own `orders/submit/<id>` / `orders/cancel/<id>` (the default client also the
  bare keys), so the dispatcher can take the order's owner from the key; it reads
  order and fleet status;
- the VDA 5050 bridge (identity `vda5050-bridge`) speaks for the fleet's robots on MQTT:
  it publishes each robot's `robots/<id>/state` and `robots/<id>/events`, holds its
  `robots/<id>/alive` token and reads its plan (cached: zenoh-ext history) and the
  fleet status; it may not publish plans nor serve orders. With the dispatcher's
  credentials instead, the router would refuse every state, event and token it sends;
- an operator pauses and resumes robots: only the dispatcher and the clients that are
  operators (`operator_ids`: the fleet's `[[clients]]` with `operator = true`, or the
  default client on a fleet that lists none) may query `robots/<id>/pause`, which the
  robot itself serves (its agent, or the bridge for its AGV);
- the recorder reads everything (samples and liveliness) and publishes nothing;
- other routers (identity `router`, the router certificate) pass everything of the fleet.

Flows are seen from the router: `ingress` = from that identity into the router,
`egress` = from the router to it. Under default deny every step of an exchange
must be allowed: a subscriber needs `declare_subscriber` in and `put` out, a
publisher `put` in and `declare_subscriber` out (it sends only once it learns
of a subscriber), a querier `query` in and `reply` out, a queryable
`declare_queryable` in, `query` out and `reply` in.

zenoh-ext advanced publishers (the dispatcher's cached plans) add a cache
queryable and a liveliness token under `<key>/@adv/pub/...`, and advanced
subscribers query and watch it. `@adv` is a verbatim chunk that `*`/`**` never
match, so every key a role publishes or reads gets its `<key>/@adv/**` twin.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

from antfleet.router import MAX_MESSAGE_SIZE
from schemas.keys import DEFAULT_CLIENT, FleetKeys, check_id

Auth = Literal["tls", "usrpwd"]
Flow = Literal["ingress", "egress"]

DISPATCHER = "dispatcher"
RECORDER = "recorder"
VDA5050_BRIDGE = "vda5050-bridge"
CLIENT = "client"
ROUTER = "router"
ROBOT_PREFIX = "robot-"
CLIENT_PREFIX = "client-"

ADV = "@adv"


def robot_identity(robot_id: str) -> str:
    """The certificate common name (or user name) of robot `robot_id`."""
    return ROBOT_PREFIX + check_id(robot_id, "robot_id")


def client_identity(client_id: str) -> str:
    """The certificate common name (or user name) of client `client_id`."""
    check_id(client_id, "client_id")
    return CLIENT if client_id == DEFAULT_CLIENT else f"{CLIENT_PREFIX}{client_id}"


@dataclass(frozen=True)
class Step:
    """One message kind in one direction: a rule of the ACL is a set of these over keys."""

    message: str
    flow: Flow


# What each verb needs from the router, message by message (see the module docstring).
PUBLISH = (Step("put", "ingress"),)
SUBSCRIBE = (Step("declare_subscriber", "ingress"), Step("put", "egress"))
TOKEN = (Step("liveliness_token", "ingress"),)
WATCH = (Step("declare_liveliness_subscriber", "ingress"), Step("liveliness_query", "ingress"),
         Step("liveliness_token", "egress"))
SERVE = (Step("declare_queryable", "ingress"), Step("query", "egress"), Step("reply", "ingress"))
ASK = (Step("query", "ingress"), Step("reply", "egress"))
# Learning which key expressions are subscribed or served. A publisher only sends once it
# knows of a matching subscriber, and the router forwards the subscriber's own expression
# (the recorder's `antfleet/<fleet>/**`, the dispatcher's `robots/*/state`), which the
# publisher's narrow key does not include; so every identity may see the declarations of
# its whole fleet. This reveals key expressions, never data.
DISCOVER = (Step("declare_subscriber", "egress"), Step("declare_queryable", "egress"))
EVERYTHING = tuple(Step(m, f) for m in (
    "put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
    "liveliness_token", "declare_liveliness_subscriber", "liveliness_query",
) for f in ("ingress", "egress"))


@dataclass(frozen=True)
class Role:
    """What one identity may do, as key expressions per verb (already fleet-prefixed)."""

    identity: str
    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    tokens: tuple[str, ...] = ()
    watch: tuple[str, ...] = ()
    serve: tuple[str, ...] = ()
    ask: tuple[str, ...] = ()
    everything: tuple[str, ...] = ()
    discover: tuple[str, ...] = ()

    def grants(self) -> list[tuple[str, tuple[Step, ...], tuple[str, ...]]]:
        """(verb, steps, key expressions) with the zenoh-ext `@adv` twins added."""
        adv = _adv
        out: list[tuple[str, tuple[Step, ...], tuple[str, ...]]] = [
            # An advanced publisher of K serves its cache, holds a token and sends miss-
            # detection heartbeats under K/@adv; the cached samples it replies with
            # carry K itself, so `reply` on K too.
            ("publish", PUBLISH + (Step("reply", "ingress"),), self.publish),
            ("publish-cache", SERVE + TOKEN + PUBLISH, adv(self.publish)),
            # An advanced subscriber of K queries, watches and subscribes to K/@adv
            # (history, late publishers, heartbeats), receives the replies on K, and
            # may announce itself under K/@adv/sub (subscriber detection).
            ("subscribe", SUBSCRIBE + (Step("reply", "egress"),), self.subscribe),
            ("subscribe-history", ASK + WATCH + SUBSCRIBE, adv(self.subscribe)),
            ("subscribe-detect", TOKEN, tuple(f"{k}/{ADV}/sub/**" for k in self.subscribe)),
            ("token", TOKEN, self.tokens),
            ("watch", WATCH, self.watch),
            ("serve", SERVE, self.serve),
            ("ask", ASK, self.ask),
            ("discover", DISCOVER, self.discover + adv(self.discover)),
            ("all", EVERYTHING, self.everything + adv(self.everything)),
        ]
        return [(verb, steps, keys) for verb, steps, keys in out if keys]


def _adv(keys: Iterable[str]) -> tuple[str, ...]:
    return tuple(f"{k}/{ADV}/**" for k in keys)


def fleet_roles(fleet: str, robot_ids: Sequence[str],
                client_ids: Sequence[str] = (DEFAULT_CLIENT,),
                operator_ids: Sequence[str] | None = None) -> list[Role]:
    """The roles of a fleet: dispatcher, recorder, other routers, one per client and robot.

    `operator_ids` (default: the default client if it is a client) may pause robots."""
    k = FleetKeys(fleet)
    operators = set(operator_ids if operator_ids is not None else
                    [c for c in client_ids if c == DEFAULT_CLIENT])
    everything = k.all()
    dispatcher = Role(
        identity=DISPATCHER,
        publish=(k.robot_plan(), k.fleet_status(), k.order_status(), k.map()),
        subscribe=(everything,),
        tokens=(k.dispatcher_alive(),),
        watch=(everything,),
        serve=(k.orders_submit(), k.orders_cancel(), k.orders_submit("*"),
               k.orders_cancel("*"), k.order_status(), k.map()),
        ask=(k.robot_pause(),),
    )
    recorder = Role(identity=RECORDER, subscribe=(everything,), watch=(everything,),
                    ask=(k.map(),))
    clients = [
        Role(
            identity=client_identity(cid),
            subscribe=(k.order_status(), k.fleet_status(), k.robot_state()),
            watch=(k.dispatcher_alive(), k.robot_alive()),
            ask=(*((k.orders_submit(), k.orders_cancel()) if cid == DEFAULT_CLIENT else ()),
                 k.orders_submit(cid), k.orders_cancel(cid), k.order_status(), k.map(),
                 *((k.robot_pause(),) if cid in operators else ())),
        )
        for cid in client_ids
    ]
    bridge = Role(
        identity=VDA5050_BRIDGE,
        publish=tuple(key for rid in robot_ids
                      for key in (k.robot_state(rid), k.robot_events(rid))),
        subscribe=(*(k.robot_plan(rid) for rid in robot_ids), k.fleet_status()),
        tokens=tuple(k.robot_alive(rid) for rid in robot_ids),
        serve=tuple(k.robot_pause(rid) for rid in robot_ids),
    )
    router = Role(identity=ROUTER, everything=(everything,))
    robots = [
        Role(
            identity=robot_identity(rid),
            publish=(k.robot_state(rid), k.robot_events(rid)),
            subscribe=(k.robot_plan(), k.robot_state(), k.fleet_status(), k.map()),
            tokens=(k.robot_alive(rid),),
            serve=(k.robot_pause(rid),),
            watch=(k.robot_alive(), k.dispatcher_alive()),
            ask=(k.map(),),
        )
        for rid in robot_ids
    ]
    return [dataclasses.replace(r, discover=(everything,))
            for r in (dispatcher, recorder, bridge, *clients, router, *robots)]


def access_control(fleet: str, robot_ids: Sequence[str], auth: Auth = "tls",
                   client_ids: Sequence[str] = (DEFAULT_CLIENT,),
                   operator_ids: Sequence[str] | None = None) -> dict[str, object]:
    """The router's `access_control` block: default deny, one subject and policy per identity.

    With `auth="tls"` identities are certificate common names (`cert_common_names`,
    needs mTLS); with `"usrpwd"` they are user names (`usernames`).
    """
    for what, ids in (("robot", robot_ids), ("client", client_ids)):
        dup = sorted({r for r in ids if list(ids).count(r) > 1})
        if dup:
            raise ValueError(f"{what} ids repeated: {dup}")
    match_field = "cert_common_names" if auth == "tls" else "usernames"
    rules: list[dict[str, object]] = []
    subjects: list[dict[str, object]] = []
    policies: list[dict[str, object]] = []
    for role in fleet_roles(fleet, robot_ids, client_ids, operator_ids):
        rule_ids: list[str] = []
        for verb, steps, keys in role.grants():
            for flow in ("ingress", "egress"):
                messages = [s.message for s in steps if s.flow == flow]
                if not messages:
                    continue
                rule_id = f"{role.identity}:{verb}:{flow}"
                rules.append({"id": rule_id, "permission": "allow", "flows": [flow],
                              "messages": sorted(set(messages)), "key_exprs": list(keys)})
                rule_ids.append(rule_id)
        subjects.append({"id": role.identity, match_field: [role.identity]})
        policies.append({"id": role.identity, "rules": rule_ids, "subjects": [role.identity]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def tls_block(root_ca: str, certificate: str, private_key: str, *,
              sides: Sequence[str] = ("connect",)) -> dict[str, object]:
    """`transport/link/tls`: mutual TLS so the router learns each peer's common name.

    `sides` says which links use the certificate: a client only connects; a router
    listens and also connects to the other routers of a multi-site fleet.
    """
    block: dict[str, object] = {"root_ca_certificate": root_ca}
    for side in sides:
        if side not in ("listen", "connect"):
            raise ValueError(f"TLS side {side!r} is neither 'listen' nor 'connect'")
        block[f"{side}_certificate"] = certificate
        block[f"{side}_private_key"] = private_key
    return {
        **block,
        # mTLS: the router demands a client certificate signed by root_ca; its CN is the
        # identity the ACL subjects match.
        "enable_mtls": True,
        # Clients check that the router's certificate names the host they dialled (SAN).
        "verify_name_on_connect": True,
        # Drop a link when its certificate expires instead of keeping it open forever.
        "close_link_on_expiration": True,
    }


def router_config(fleet: str, robot_ids: Sequence[str], listen: Sequence[str], *,
                  peers: Sequence[str] = (), auth: Auth = "tls", cert_dir: str = "certs",
                  credentials_file: str = "credentials.txt",
                  client_ids: Sequence[str] = (DEFAULT_CLIENT,),
                  operator_ids: Sequence[str] | None = None) -> dict[str, object]:
    """A whole router config: router mode, explicit endpoints, TLS or user/password, ACL.

    `peers` are other sites' routers to link with; they authenticate with the router
    certificate (identity `router`), which the ACL lets pass the whole fleet.
    """
    conf: dict[str, object] = {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(peers)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "timestamping": {"enabled": True},
        "access_control": access_control(fleet, robot_ids, auth, client_ids, operator_ids),
    }
    if auth == "tls":
        conf["transport"] = _transport(tls=tls_block(
            f"{cert_dir}/ca.pem", f"{cert_dir}/router.pem", f"{cert_dir}/router.key",
            sides=("listen", "connect")))
    else:
        conf["transport"] = _transport(usrpwd={"dictionary_file": credentials_file})
    return conf


def identity_config(identity: str, connect: Sequence[str], *, auth: Auth = "tls",
                    cert_dir: str = "certs", password: str | None = None) -> dict[str, object]:
    """A client-mode config for one identity (robot, dispatcher, recorder, client)."""
    conf: dict[str, object] = {
        "mode": "client",
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "timestamping": {"enabled": True},
    }
    if auth == "tls":
        conf["transport"] = _transport(tls=tls_block(
            f"{cert_dir}/ca.pem", f"{cert_dir}/{identity}.pem", f"{cert_dir}/{identity}.key"))
    else:
        if password is None:
            raise ValueError(f"identity {identity!r}: usrpwd auth needs a password")
        conf["transport"] = _transport(usrpwd={"user": identity, "password": password})
    return conf


def _transport(*, tls: dict[str, object] | None = None,
               usrpwd: dict[str, object] | None = None) -> dict[str, object]:
    """`transport`: the message-size bound, and the TLS link or the user/password block."""
    link: dict[str, object] = {"rx": {"max_message_size": MAX_MESSAGE_SIZE}}
    if tls is not None:
        link["tls"] = tls
    out: dict[str, object] = {"link": link}
    if usrpwd is not None:
        out["auth"] = {"usrpwd": usrpwd}
    return out


def identities(robot_ids: Sequence[str],
               client_ids: Sequence[str] = (DEFAULT_CLIENT,)) -> list[str]:
    """Every identity that needs credentials, in a stable order."""
    return [DISPATCHER, RECORDER, VDA5050_BRIDGE, *(client_identity(c) for c in client_ids),
            *(robot_identity(r) for r in robot_ids)]


__all__ = [
    "CLIENT", "CLIENT_PREFIX", "DISPATCHER", "RECORDER", "ROBOT_PREFIX", "ROUTER",
    "VDA5050_BRIDGE", "Auth",
    "Role", "Step", "access_control", "client_identity", "fleet_roles", "identities",
    "identity_config", "robot_identity",
    "router_config", "tls_block",
]
