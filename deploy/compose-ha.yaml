# Hot-standby sketch: 3 etcd members, 2 zenohd routers (two sites), 2 dispatchers on the
# etcd journal (one leads, the other stands by), robots at both sites. Documented, not
# tested here (no docker on the development machines); the same arrangement of real
# processes runs in tests/ha/test_failover.py and benchmarks/failover.py (`up --ha 2`).
#
# Make the Zenoh keys and configs first, exactly as for compose.yaml (see its header):
# gen_certs.sh and gen_acl.py for site-a and site-b into $ANTFLEET_SECURE. gen_certs.sh
# also makes the etcd CA and certificates (etcd-ca.pem, etcd.pem, etcd-client.pem); the
# members' certificate must name them:
#   ETCD_SANS="DNS:etcd-1,DNS:etcd-2,DNS:etcd-3" deploy/secure/gen_certs.sh $ANTFLEET_SECURE/certs
# Then
#   docker compose -f deploy/compose-ha.yaml up
#
# The etcd members serve clients and each other over TLS and want a certificate signed
# by the etcd CA (mutual TLS): only the dispatchers, which present etcd-client.pem, get
# in. They also sit on a network of their own that only the dispatchers join. On real
# hosts, one member per host (three hosts, deploy/etcd/member.env.example), and the
# client port firewalled to the dispatcher hosts.

x-antfleet: &antfleet
  image: ${ANTFLEET_IMAGE:-antfleet:latest}
  stop_signal: SIGINT
  stop_grace_period: 30s
  restart: on-failure

x-etcd: &etcd
  # The etcd project's own image; any 3.4 or later serves the gRPC gateway at /v3/.
  image: ${ETCD_IMAGE:-gcr.io/etcd-development/etcd:v3.5.17}
  networks: [etcd]
  restart: on-failure
  environment: &etcd-env
    ETCD_INITIAL_CLUSTER: etcd-1=https://etcd-1:2380,etcd-2=https://etcd-2:2380,etcd-3=https://etcd-3:2380
    ETCD_INITIAL_CLUSTER_STATE: new
    ETCD_INITIAL_CLUSTER_TOKEN: antfleet
    ETCD_LISTEN_PEER_URLS: https://0.0.0.0:2380
    ETCD_LISTEN_CLIENT_URLS: https://0.0.0.0:2379
    ETCD_DATA_DIR: /var/lib/etcd
    ETCD_CERT_FILE: /etc/antfleet/certs/etcd.pem
    ETCD_KEY_FILE: /etc/antfleet/certs/etcd.key
    ETCD_TRUSTED_CA_FILE: /etc/antfleet/certs/etcd-ca.pem
    ETCD_CLIENT_CERT_AUTH: "true"
    ETCD_PEER_CERT_FILE: /etc/antfleet/certs/etcd.pem
    ETCD_PEER_KEY_FILE: /etc/antfleet/certs/etcd.key
    ETCD_PEER_TRUSTED_CA_FILE: /etc/antfleet/certs/etcd-ca.pem
    ETCD_PEER_CLIENT_CERT_AUTH: "true"

x-dispatcher: &dispatcher
  <<: *antfleet
  restart: always
  networks: [zenoh, etcd]
  depends_on: [router-a, etcd-1, etcd-2, etcd-3]
  command: ["dispatcher", "--config", "/etc/antfleet/fleet.toml",
            "--journal", "etcds://etcd-1:2379,etcd-2:2379,etcd-3:2379/antfleet", "--standby",
            "--etcd-ca", "/etc/antfleet/certs/etcd-ca.pem",
            "--etcd-cert", "/etc/antfleet/certs/etcd-client.pem",
            "--etcd-key", "/etc/antfleet/certs/etcd-client.key",
            "--connect", "tls/router-a:7447",
            "--zenoh-config", "/etc/antfleet/secure/dispatcher.json5"]

services:
  etcd-1:
    <<: *etcd
    environment:
      <<: *etcd-env
      ETCD_NAME: etcd-1
      ETCD_ADVERTISE_CLIENT_URLS: https://etcd-1:2379
      ETCD_INITIAL_ADVERTISE_PEER_URLS: https://etcd-1:2380
    volumes:  # only the etcd files: a member never sees the Zenoh CA or anyone's key
      - etcd-1:/var/lib/etcd
      - &etcd-ca ${ANTFLEET_SECURE:?make the keys and configs first, see compose.yaml}/certs/etcd-ca.pem:/etc/antfleet/certs/etcd-ca.pem:ro
      - &etcd-pem ${ANTFLEET_SECURE:?see compose.yaml}/certs/etcd.pem:/etc/antfleet/certs/etcd.pem:ro
      - &etcd-key ${ANTFLEET_SECURE:?see compose.yaml}/certs/etcd.key:/etc/antfleet/certs/etcd.key:ro
  etcd-2:
    <<: *etcd
    environment:
      <<: *etcd-env
      ETCD_NAME: etcd-2
      ETCD_ADVERTISE_CLIENT_URLS: https://etcd-2:2379
      ETCD_INITIAL_ADVERTISE_PEER_URLS: https://etcd-2:2380
    volumes: [etcd-2:/var/lib/etcd, *etcd-ca, *etcd-pem, *etcd-key]
  etcd-3:
    <<: *etcd
    environment:
      <<: *etcd-env
      ETCD_NAME: etcd-3
      ETCD_ADVERTISE_CLIENT_URLS: https://etcd-3:2379
      ETCD_INITIAL_ADVERTISE_PEER_URLS: https://etcd-3:2380
    volumes: [etcd-3:/var/lib/etcd, *etcd-ca, *etcd-pem, *etcd-key]

  router-a:
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}
    command: ["-c", "/etc/antfleet/secure/router.json5"]
    networks: [zenoh]
    volumes:
      - &certs ${ANTFLEET_SECURE:?make the keys and configs first, see compose.yaml}/certs:/etc/antfleet/certs:ro
      - &site-a ${ANTFLEET_SECURE:?see compose.yaml}/site-a:/etc/antfleet/secure:ro
    ports: ["7447:7447"]
    restart: on-failure
  router-b:
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}
    command: ["-c", "/etc/antfleet/secure/router.json5"]  # site B's: --peer-router router-a
    networks: [zenoh]
    volumes:
      - *certs
      - &site-b ${ANTFLEET_SECURE:?see compose.yaml}/site-b:/etc/antfleet/secure:ro
    ports: ["7448:7447"]
    depends_on: [router-a]
    restart: on-failure

  # Two dispatchers, the same command: the first to win the election leads.
  dispatcher-1:
    <<: *dispatcher
    volumes: [&fleet ./fleet.toml:/etc/antfleet/fleet.toml:ro, *certs, *site-a]
  dispatcher-2:
    <<: *dispatcher
    volumes: [*fleet, *certs, *site-a]

  agent-r1:
    <<: *antfleet
    networks: [zenoh]
    command: ["agent", "--id", "r1", "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tls/router-a:7447",
              "--zenoh-config", "/etc/antfleet/secure/robot-r1.json5"]
    volumes: [*fleet, *certs, *site-a]
    depends_on: [router-a]
  agent-r3:
    <<: *antfleet
    networks: [zenoh]
    command: ["agent", "--id", "r3", "--config", "/etc/antfleet/fleet.toml",
              "--connect", "tls/router-b:7447",
              "--zenoh-config", "/etc/antfleet/secure/robot-r3.json5"]
    volumes: [*fleet, *certs, *site-b]
    depends_on: [router-b]

networks:
  zenoh:
  etcd:
    internal: true  # no route out: only the members and the dispatchers are on it

volumes:
  etcd-1:
  etcd-2:
  etcd-3:
