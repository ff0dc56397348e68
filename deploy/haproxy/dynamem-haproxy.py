#!/usr/bin/python3
"""Writes the HAProxy configuration of a fleet of dynamemd replicas (docs/scaling.md).

    dynamem-haproxy.py --listen 127.0.0.1:50050 --replicas A:P,B:P,C:P [--out FILE] [--check]

Replica i of the list serves the sessions whose name's CRC-32 modulo the list's length is i:
the proxy computes it from the `dynamem-session` request metadata with HAProxy's own `crc32`
converter (zlib's CRC-32, as dynamemd and `dynamem` compute it, proto/convert/replica.h) and
sends the call to that replica's backend. Each backend has one server and no `redispatch`: a
call for a session whose replica is down answers UNAVAILABLE (HAProxy's 503), never another
replica's NOT_FOUND. A call without the metadata (ListSessions, ListSnapshots, DeleteSnapshot,
a session named by id) goes to replica 0.

HTTP/2 end to end (`proto h2` on the bind and on every server). Health: HAProxy 2.6's HTTP
checks cannot send a gRPC request body (their body strings stop at the first NUL byte, and a
gRPC message starts with one), so each server is checked with a tcp-check that sends a
hand-encoded HTTP/2 request of grpc.health.v1.Health/Check and expects the SERVING answer's
bytes: a daemon that stops (SIGTERM sets NOT_SERVING) or does not answer is taken out.
`--check` validates the written file with `haproxy -c`.
"""

import argparse
import os
import subprocess
import sys

HAPROXY = "/usr/sbin/haproxy"


def _frame(kind, flags, stream, payload):
    header = len(payload).to_bytes(3, "big") + bytes([kind, flags]) + stream.to_bytes(4, "big")
    return header + payload


def _literal(name, value):
    """An HPACK literal header without indexing: `name` an index of the static table (< 15)
    or a string; no Huffman coding."""
    value = value.encode()
    if isinstance(name, int):
        return bytes([name, len(value)]) + value
    name = name.encode()
    return bytes([0, len(name)]) + name + bytes([len(value)]) + value


def health_request_hex():
    """The client side of one HTTP/2 connection that calls grpc.health.v1.Health/Check with an
    empty HealthCheckRequest (the server's overall status), as hex for tcp-check send-binary."""
    headers = (
        b"\x83\x86"  # :method POST, :scheme http (HPACK static table 3 and 6)
        + _literal(4, "/grpc.health.v1.Health/Check")  # :path
        + _literal(1, "localhost")  # :authority
        + b"\x0f\x10" + bytes([16]) + b"application/grpc"  # content-type (static 31)
        + _literal("te", "trailers"))
    message = b"\x00\x00\x00\x00\x00"  # not compressed, length 0: an empty HealthCheckRequest
    preface = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"
    return (preface + _frame(0x4, 0, 0, b"")  # SETTINGS, none changed
            + _frame(0x1, 0x4, 1, headers)  # HEADERS, END_HEADERS, stream 1
            + _frame(0x0, 0x1, 1, message)).hex()  # DATA, END_STREAM


# The answer's gRPC message: not compressed, 2 bytes, HealthCheckResponse{status: SERVING (1)}.
SERVING_HEX = "00000000020801"


def config(listen, replicas, tls_cert="", backend_ca="", cluster_dns=False, hard_stop_after=30):
    n = len(replicas)
    bind_tls = f" ssl crt {tls_cert} alpn h2" if tls_cert else ""
    server_tls = (f" ssl verify required ca-file {backend_ca} alpn h2 check-ssl check-alpn h2"
                  if backend_ca else "")
    # In a cluster the replicas' names resolve once their pods run: the proxy starts without
    # them and follows their addresses (the resolvers of /etc/resolv.conf).
    server_dns = " resolvers cluster init-addr none" if cluster_dns else ""
    lines = [
        f"# The dynamem fleet of {n} replicas behind one proxy, written by",
        "# deploy/haproxy/dynamem-haproxy.py (docs/scaling.md); regenerate it, do not edit it.",
        "global",
        "  log stderr format raw local0 notice",
        "  maxconn 4096",
        "  # After a reload (a new replica list), the old process keeps its connections, and",
        "  # routes them by the old list, for at most this long; their clients then reconnect",
        "  # through the new one. `dynamem rebalance --settle-seconds` waits longer than this.",
        f"  hard-stop-after {hard_stop_after}s",
        "",
        "defaults",
        "  mode http",
        "  log global",
        "  option httplog",
        "  timeout connect 5s",
        "  # A Control or Ingest stream stays open for as long as its robot runs, idle while it",
        "  # pauses: the client and server sides and tunnels wait an hour, not the usual seconds.",
        "  timeout client 1h",
        "  timeout server 1h",
        "  timeout tunnel 1h",
        "  timeout http-request 10s",
        "  timeout check 2s",
        "  # No failover: a replica's sessions live on it alone (no `option redispatch`).",
        "  retries 1",
        "",
    ]
    if cluster_dns:
        lines += ["resolvers cluster", "  parse-resolv-conf", "  hold valid 10s", ""]
    lines += [
        "frontend dynamem",
        f"  bind {listen} proto h2{bind_tls}",
        "  # The owner of the session the call names: CRC-32 of the whole metadata value",
        "  # (req.fhdr: a session name may hold commas) modulo the number of replicas.",
        "  http-request set-var(txn.replica) req.fhdr(dynamem-session),crc32,mod("
        f"{n}) if {{ req.fhdr(dynamem-session) -m found }}",
    ]
    for i in range(n):
        lines.append(f"  use_backend replica{i} if {{ var(txn.replica) -m int {i} }}")
    lines += ["  # A call that names no one session.", "  default_backend replica0", ""]
    for i, address in enumerate(replicas):
        lines += [
            f"backend replica{i}",
            "  option tcp-check",
            "  tcp-check connect",
            f"  tcp-check send-binary {health_request_hex()}",
            f"  tcp-check expect binary {SERVING_HEX}",
            f"  server replica{i} {address} proto h2 check inter 1s fall 2 rise 1{server_tls}"
            f"{server_dns}",
            "",
        ]
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--listen", required=True, help="HOST:PORT of the proxy")
    parser.add_argument("--replicas", required=True,
                        help="HOST:PORT of every replica, comma-separated, in replica order")
    parser.add_argument("--out", default="-", help="the file to write (default: stdout)")
    parser.add_argument("--tls-cert", default="",
                        help="PEM of the proxy's certificate and key: serve TLS to clients")
    parser.add_argument("--backend-ca", default="",
                        help="PEM of the CAs of the replicas' certificates: TLS to the replicas")
    parser.add_argument("--cluster-dns", action="store_true",
                        help="resolve the replicas' names at run time (Kubernetes pods)")
    parser.add_argument("--hard-stop-after", type=int, default=30,
                        help="seconds an old process lives on after a reload (default 30)")
    parser.add_argument("--check", action="store_true",
                        help=f"validate the written file with {HAPROXY} -c")
    args = parser.parse_args()
    replicas = [r for r in args.replicas.split(",") if r]
    if not replicas or len(replicas) > 1024:
        sys.exit("dynamem-haproxy.py: --replicas must list 1 to 1024 HOST:PORT")
    text = config(args.listen, replicas, args.tls_cert, args.backend_ca, args.cluster_dns,
                  args.hard_stop_after)
    if args.out == "-":
        sys.stdout.write(text)
    else:
        with open(args.out + ".tmp", "w") as f:
            f.write(text)
        os.replace(args.out + ".tmp", args.out)
    if args.check:
        if args.out == "-":
            sys.exit("dynamem-haproxy.py: --check needs --out")
        result = subprocess.run([HAPROXY, "-c", "-q", "-f", args.out], capture_output=True,
                                text=True)
        if result.returncode != 0:
            sys.exit(f"dynamem-haproxy.py: haproxy -c refused {args.out}: {result.stderr.strip()}")


if __name__ == "__main__":
    main()
