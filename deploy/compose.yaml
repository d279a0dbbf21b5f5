# Multi-host sketch of an antfleet deployment (documented, not tested here: docker is not
# available on the development machines; the same topology was exercised with the embedded
# router, see deploy/README.md).
#
# Two sites, one zenohd router each, linked router-to-router; robots are Zenoh clients of
# their own site's router; the dispatcher and recorder run at site A.
#
#   docker compose -f deploy/compose.yaml up
#
# On real hosts run each site's services on that site's machine (one compose file per site,
# or the systemd units of deploy/systemd/) and point router-b's --connect at router-a's
# address.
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
  volumes:
    - ./fleet.toml:/etc/antfleet/fleet.toml:ro
    - ./zenoh:/etc/antfleet/zenoh:ro

services:
  # --- site A -------------------------------------------------------------------------
  router-a:
    # Use the zenohd version that matches eclipse-zenoh in the venv (pip show eclipse-zenoh).
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - ./zenoh/router.json5:/etc/zenoh/router.json5:ro
    ports:
      # Robots and the other site's router dial this port.
      - "7447:7447"
    restart: on-failure

  dispatcher:
    <<: *antfleet
    command: ["dispatcher", "--config", "/etc/antfleet/fleet.toml",
              "--journal", "/var/lib/antfleet/journal.db",
              "--connect", "tcp/router-a:7447",
              "--zenoh-config", "/etc/antfleet/zenoh/dispatcher.json5"]
    volumes:
      - ./fleet.toml:/etc/antfleet/fleet.toml:ro
      - ./zenoh:/etc/antfleet/zenoh:ro
      - dispatcher-state:/var/lib/antfleet
    depends_on: [router-a]

  recorder:
    <<: *antfleet
    command: ["record", "--out", "/var/lib/antfleet/recordings/run.mcap",
              "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tcp/router-a:7447",
              "--zenoh-config", "/etc/antfleet/zenoh/recorder.json5"]
    volumes:
      - ./fleet.toml:/etc/antfleet/fleet.toml:ro
      - ./zenoh:/etc/antfleet/zenoh:ro
      - recordings:/var/lib/antfleet/recordings
    depends_on: [router-a]

  agent-r1:
    <<: *antfleet
    command: ["agent", "--id", "r1", "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tcp/router-a:7447",
              "--zenoh-config", "/etc/antfleet/zenoh/agent.json5"]
    depends_on: [router-a]

  agent-r2:
    <<: *antfleet
    command: ["agent", "--id", "r2", "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tcp/router-a:7447",
              "--zenoh-config", "/etc/antfleet/zenoh/agent.json5"]
    depends_on: [router-a]

  # --- site B -------------------------------------------------------------------------
  router-b:
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}
    # Same config; --connect links this router to site A's (zenohd flags override the file).
    command: ["-c", "/etc/zenoh/router.json5", "--connect", "tcp/router-a:7447"]
    volumes:
      - ./zenoh/router.json5:/etc/zenoh/router.json5:ro
    ports:
      - "7448:7447"
    depends_on: [router-a]
    restart: on-failure

  agent-r3:
    <<: *antfleet
    command: ["agent", "--id", "r3", "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tcp/router-b:7447",
              "--zenoh-config", "/etc/antfleet/zenoh/agent.json5"]
    depends_on: [router-b]

  agent-r4:
    <<: *antfleet
    command: ["agent", "--id", "r4", "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tcp/router-b:7447",
              "--zenoh-config", "/etc/antfleet/zenoh/agent.json5"]
    depends_on: [router-b]

volumes:
  dispatcher-state:
  recordings:
