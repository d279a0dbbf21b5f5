# Multi-host sketch of an antfleet deployment, secured: mutual TLS + per-robot access
# control (documented, not tested here: docker is not available on the development
# machines; the same topology, with the same generated configs, runs in
# tests/e2e/test_access_control.py with the embedded router, see deploy/README.md).
#
# Two sites, one zenohd router each, linked router-to-router over mTLS; robots are Zenoh
# clients of their own site's router, each with its own certificate; the dispatcher and
# recorder run at site A. Every process is authenticated by its certificate's common name
# and the routers let it publish, subscribe and serve only what its role allows.
#
# Before `up`, make the keys and configs OUTSIDE the repository (files 0600, dirs 0700):
#
#   export ANTFLEET_SECURE=~/antfleet-secure
#   ROUTER_SANS="DNS:router-a,DNS:router-b" \
#       deploy/secure/gen_certs.sh "$ANTFLEET_SECURE/certs" deploy/fleet.toml
#   .venv/bin/python deploy/secure/gen_acl.py deploy/fleet.toml --certs /etc/antfleet/certs \
#       --out "$ANTFLEET_SECURE/site-a" --listen tls/0.0.0.0:7447 --connect tls/router-a:7447
#   .venv/bin/python deploy/secure/gen_acl.py deploy/fleet.toml --certs /etc/antfleet/certs \
#       --out "$ANTFLEET_SECURE/site-b" --listen tls/0.0.0.0:7447 --connect tls/router-b:7447 \
#       --peer-router tls/router-a:7447
#   docker compose -f deploy/compose.yaml up
#
# (--certs names the path inside the containers, where $ANTFLEET_SECURE/certs is mounted.
# The routers listen on 0.0.0.0 inside their containers so that the other containers and,
# through the published ports, the robots on other hosts reach them: over TLS, with ACL.
# The files are 0600: run rootful docker, rootless docker as their owner, or set `user:`.)
#
# There is deliberately no plain-TCP variant of this file. Plain TCP without access control
# is only for ONE trusted machine, on 127.0.0.1 (`antfleet up`, deploy/zenoh/*.json5).
#
# On real hosts run each site's services on that site's machine (one compose file per site,
# or the systemd units of deploy/systemd/); router-b's config links to router-a's address
# (gen_acl.py --peer-router), which must be in the router certificate (ROUTER_SANS).
#
# The antfleet image is not published: build one from this repository, e.g. a Dockerfile
#   FROM python:3.12-slim
#   COPY . /opt/antfleet
#   RUN pip install --no-cache-dir /opt/antfleet
#   ENTRYPOINT ["antfleet"]
# and `docker build -t antfleet:latest .`.

x-antfleet: &antfleet
  image: ${ANTFLEET_IMAGE:-antfleet:latest}
  # antfleet processes shut down cleanly on SIGINT (the recorder finalises its MCAP).
  stop_signal: SIGINT
  stop_grace_period: 30s
  restart: on-failure

services:
  # --- site A -------------------------------------------------------------------------
  router-a:
    # Use the zenohd version that matches eclipse-zenoh in the venv (pip show eclipse-zenoh).
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}
    # The generated router config: tls/ listener, mTLS, default-deny ACL, 10 MiB messages.
    command: ["-c", "/etc/antfleet/secure/router.json5"]
    volumes:
      - &certs ${ANTFLEET_SECURE:?run deploy/secure/gen_certs.sh and gen_acl.py, see the header}/certs:/etc/antfleet/certs:ro
      - &site-a ${ANTFLEET_SECURE:?see the header}/site-a:/etc/antfleet/secure:ro
    ports:
      # Robots and the other site's router dial this port (TLS only).
      - "7447:7447"
    restart: on-failure

  dispatcher:
    <<: *antfleet
    command: ["dispatcher", "--config", "/etc/antfleet/fleet.toml",
              "--journal", "/var/lib/antfleet/journal.db",
              "--connect", "tls/router-a:7447",
              "--zenoh-config", "/etc/antfleet/secure/dispatcher.json5"]
    volumes:
      - &fleet ./fleet.toml:/etc/antfleet/fleet.toml:ro
      - *certs
      - *site-a
      - dispatcher-state:/var/lib/antfleet
    depends_on: [router-a]

  recorder:
    <<: *antfleet
    command: ["record", "--out", "/var/lib/antfleet/recordings/run.mcap",
              "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tls/router-a:7447",
              "--zenoh-config", "/etc/antfleet/secure/recorder.json5"]
    volumes:
      - *fleet
      - *certs
      - *site-a
      - recordings:/var/lib/antfleet/recordings
    depends_on: [router-a]

  agent-r1:
    <<: *antfleet
    command: ["agent", "--id", "r1", "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tls/router-a:7447",
              "--zenoh-config", "/etc/antfleet/secure/robot-r1.json5"]
    volumes: [*fleet, *certs, *site-a]
    depends_on: [router-a]

  agent-r2:
    <<: *antfleet
    command: ["agent", "--id", "r2", "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tls/router-a:7447",
              "--zenoh-config", "/etc/antfleet/secure/robot-r2.json5"]
    volumes: [*fleet, *certs, *site-a]
    depends_on: [router-a]

  # --- site B -------------------------------------------------------------------------
  router-b:
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}
    # Site B's generated config links to router-a over mTLS (gen_acl.py --peer-router).
    command: ["-c", "/etc/antfleet/secure/router.json5"]
    volumes:
      - *certs
      - &site-b ${ANTFLEET_SECURE:?see the header}/site-b:/etc/antfleet/secure:ro
    ports:
      - "7448:7447"
    depends_on: [router-a]
    restart: on-failure

  agent-r3:
    <<: *antfleet
    command: ["agent", "--id", "r3", "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tls/router-b:7447",
              "--zenoh-config", "/etc/antfleet/secure/robot-r3.json5"]
    volumes: [*fleet, *certs, *site-b]
    depends_on: [router-b]

  agent-r4:
    <<: *antfleet
    command: ["agent", "--id", "r4", "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tls/router-b:7447",
              "--zenoh-config", "/etc/antfleet/secure/robot-r4.json5"]
    volumes: [*fleet, *certs, *site-b]
    depends_on: [router-b]

volumes:
  dispatcher-state:
  recordings:
