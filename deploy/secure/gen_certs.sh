#!/usr/bin/env bash
# Generate TEST certificates for the antfleet TLS + access-control example.
#
#   deploy/secure/gen_certs.sh OUT_DIR [FLEET_CONFIG]
#
# Writes into OUT_DIR (PEM, keys are PKCS#8 EC P-256, valid 30 days):
#   ca.pem / ca.key                 a throw-away test CA (never use it in production)
#   router.pem / router.key         the router's certificate, SAN = 127.0.0.1, ::1, localhost
#                                   (plus $ROUTER_SANS, e.g. ROUTER_SANS="DNS:site-a,IP:10.0.0.5")
#   dispatcher.pem / .key           CN = dispatcher
#   recorder.pem / .key             CN = recorder
#   vda5050-bridge.pem / .key       CN = vda5050-bridge (antfleet vda5050-bridge)
#   client.pem / .key               CN = client   (the default client 'local': antfleet
#                                   submit/status/cancel, FleetClient) when the fleet config
#                                   lists no [[clients]]; else one per listed client:
#   client-<id>.pem / .key          CN = client-<id> (pass --client <id> to the CLI)
#   robot-<id>.pem / .key           CN = robot-<id>, one per robot of FLEET_CONFIG
#                                   (default deploy/fleet.toml)
# and, for the hot standby's etcd cluster, under a CA of its own (etcd-ca.pem / .key), so
# that no Zenoh identity (a robot's certificate above all) can open etcd:
#   etcd.pem / etcd.key             the members' certificate, server and peer: SAN = 127.0.0.1,
#                                   ::1, localhost (plus $ETCD_SANS, e.g.
#                                   ETCD_SANS="DNS:etcd-1.example,IP:10.0.0.11")
#   etcd-client.pem / .key          the dispatchers' client certificate (antfleet dispatcher
#                                   --etcd-cert/--etcd-key). No common name: etcd's gRPC
#                                   gateway, which the dispatchers use, refuses a client
#                                   certificate with one once etcd's user auth is on
#                                   (SAN DNS:antfleet-dispatcher names it instead).
#
# OUT_DIR is created 0700 and every file in it 0600 (umask 077 before anything is
# written: a key is never readable by others, not even between creation and a chmod).
#
# The router's access_control matches these common names (cert_common_names), so the
# CN *is* the identity: deploy/secure/gen_acl.py writes the rules for the same names.
# Needs openssl (1.1.1 or 3.x) and, to read the fleet config, the project venv's python
# ($PYTHON, default .venv/bin/python next to this repo, else python3).
set -euo pipefail

usage() { echo "usage: $0 OUT_DIR [FLEET_CONFIG]" >&2; exit 2; }
[ $# -ge 1 ] && [ $# -le 2 ] || usage

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
out="$1"
config="${2:-$repo/deploy/fleet.toml}"
if [ -z "${PYTHON:-}" ]; then
  if [ -x "$repo/.venv/bin/python" ]; then PYTHON="$repo/.venv/bin/python"; else PYTHON=python3; fi
fi
command -v openssl >/dev/null || { echo "$0: openssl not found" >&2; exit 3; }

# Robot ids come from the validated fleet config (one place that parses it).
robots="$(cd "$repo" && "$PYTHON" "$here/gen_acl.py" --list-robots "$config")"
clients="$(cd "$repo" && "$PYTHON" "$here/gen_acl.py" --list-clients "$config")"

# Private from the first byte: directories 0700, files (keys above all) 0600.
umask 077
if [ -d "$out" ] && [ -n "$(find "$out" -maxdepth 0 -perm /077)" ]; then
  echo "$0: warning: $out is open to group/others; the files written into it are 0600" >&2
fi
mkdir -p "$out"
cd "$out"
days=30

# rm first: openssl would keep the mode of an existing file; a new one gets the umask's 0600.
newkey() { rm -f "$1.key"; openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1.key" 2>/dev/null; }

# sign NAME CN EXTFILE_CONTENT [CA]: a leaf certificate signed by the test CA (or CA);
# an empty CN gives a subject without a common name.
sign() {
  local name="$1" cn="$2" ext="$3" ca="${4:-ca}"
  newkey "$name"
  openssl req -new -key "$name.key" -subj "/O=antfleet test${cn:+/CN=$cn}" -out "$name.csr" 2>/dev/null
  printf '%s\n' "$ext" > "$name.ext"
  openssl x509 -req -in "$name.csr" -CA "$ca.pem" -CAkey "$ca.key" -CAcreateserial \
    -days "$days" -sha256 -extfile "$name.ext" -out "$name.pem" 2>/dev/null
  rm -f "$name.csr" "$name.ext"
}

# newca NAME CN: a CA with basicConstraints CA:TRUE and keyCertSign, which rustls (zenoh's
# TLS) insists on.
newca() {
  newkey "$1"
  openssl req -x509 -new -key "$1.key" -sha256 -days "$days" -subj "/O=antfleet test/CN=$2" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out "$1.pem" 2>/dev/null
}
newca ca "antfleet test CA"

leaf_ext="basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature"

# The router presents this to clients (serverAuth) and to other routers it connects to (clientAuth).
sans="DNS:localhost,IP:127.0.0.1,IP:::1${ROUTER_SANS:+,$ROUTER_SANS}"
sign router router "$leaf_ext
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=$sans"

client_ext="$leaf_ext
extendedKeyUsage=clientAuth"
for who in dispatcher recorder vda5050-bridge $clients; do
  sign "$who" "$who" "$client_ext"
done
for rid in $robots; do
  sign "robot-$rid" "robot-$rid" "$client_ext"
done

# etcd: members present etcd.pem to clients (serverAuth) and to each other (peer TLS,
# clientAuth too); the dispatchers present etcd-client.pem.
newca etcd-ca "antfleet test etcd CA"
etcd_sans="DNS:localhost,IP:127.0.0.1,IP:::1${ETCD_SANS:+,$ETCD_SANS}"
sign etcd etcd "$leaf_ext
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=$etcd_sans" etcd-ca
sign etcd-client "" "$client_ext
subjectAltName=DNS:antfleet-dispatcher" etcd-ca
rm -f ca.srl etcd-ca.srl

echo "certificates for router, etcd (members, client), dispatcher, recorder, vda5050-bridge, clients: $(echo $clients) and robots: $(echo $robots) in $out"
