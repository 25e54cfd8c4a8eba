#!/usr/bin/env bash
# A private CA and one certificate per node, for Zenoh mutual TLS (scripts/zenoh-tls.json5).
#   scripts/make-certs.sh /etc/coego/tls go2.local dog human voice
# The first name after the folder goes into every certificate's subjectAltName (with
# localhost and 127.0.0.1): it is the host name the other nodes connect to (the Go2's).
# Keep ca-key.pem off the robot; copy ca.pem plus one node's pair to each device.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 DIR HOSTNAME NODE [NODE ...]" >&2
  exit 2
fi
dir=$1 host=$2
shift 2
mkdir -p "$dir"
cd "$dir"
if [ ! -f ca.pem ]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 825 \
    -subj "/CN=coego-ca" -keyout ca-key.pem -out ca.pem 2>/dev/null
fi
for node in "$@"; do
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=$node" \
    -keyout "$node-key.pem" -out "$node.csr" 2>/dev/null
  printf "subjectAltName=DNS:%s,DNS:localhost,IP:127.0.0.1\nextendedKeyUsage=serverAuth,clientAuth\n" \
    "$host" > "$node.ext"
  openssl x509 -req -in "$node.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 825 \
    -extfile "$node.ext" -out "$node.pem" 2>/dev/null
  rm -f "$node.csr" "$node.ext"
  chmod 600 "$node-key.pem"
  echo "$dir/$node.pem"
done
