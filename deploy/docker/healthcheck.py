#!/usr/bin/python3
"""The container's HEALTHCHECK: asks dynamemd's gRPC health service (grpc.health.v1.Health/Check)
and exits 0 if it is SERVING, 1 otherwise, with one line saying why.

    dynamemd-healthcheck [HOST:PORT [SERVICE]]

The address defaults to DYNAMEM_HEALTH_ADDRESS, else 127.0.0.1:50051; the service to
DYNAMEM_HEALTH_SERVICE, else "dynamem.v1.Dynamem": readiness, SERVING once every session is
loaded. The service "" is liveness, SERVING from the daemon's start.

With DYNAMEM_TLS_CERT set (the daemon serves TLS) it connects over TLS, checking the daemon's
certificate against DYNAMEM_HEALTH_TLS_CA (default: the system's roots; the address must then be
a name the certificate is valid for) and, for mutual TLS, presenting DYNAMEM_HEALTH_TLS_CERT and
DYNAMEM_HEALTH_TLS_KEY. Debian's python3-grpcio has no health stubs: the two messages are
encoded here (a HealthCheckRequest's field 1 is the service's name; the answer's field 1 is the status,
SERVING = 1)."""

import os
import sys

import grpc


def _read(variable):
    path = os.environ.get(variable)
    if not path:
        return None
    with open(path, "rb") as f:
        return f.read()


def main():
    address = sys.argv[1] if len(sys.argv) > 1 else os.environ.get(
        "DYNAMEM_HEALTH_ADDRESS", "127.0.0.1:50051")
    service = (sys.argv[2] if len(sys.argv) > 2 else os.environ.get(
        "DYNAMEM_HEALTH_SERVICE", "dynamem.v1.Dynamem")).encode()
    if len(service) > 127:
        print("dynamemd-healthcheck: the service name is over 127 bytes")
        return 1
    request = b"\x0a" + bytes([len(service)]) + service if service else b""
    if os.environ.get("DYNAMEM_TLS_CERT"):
        credentials = grpc.ssl_channel_credentials(
            root_certificates=_read("DYNAMEM_HEALTH_TLS_CA"),
            private_key=_read("DYNAMEM_HEALTH_TLS_KEY"),
            certificate_chain=_read("DYNAMEM_HEALTH_TLS_CERT"))
        channel = grpc.secure_channel(address, credentials)
    else:
        channel = grpc.insecure_channel(address)
    check = channel.unary_unary("/grpc.health.v1.Health/Check")
    try:
        answer = check(request, timeout=float(os.environ.get("DYNAMEM_HEALTH_TIMEOUT_S", "3")))
    except grpc.RpcError as e:
        print(f"dynamemd-healthcheck: {address} '{service.decode()}': {e.code().name}: {e.details()}")
        return 1
    finally:
        channel.close()
    status = answer[1] if len(answer) == 2 and answer[0] == 0x08 else 0
    names = {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}
    print(f"dynamemd-healthcheck: {address} '{service.decode()}': {names.get(status, status)}")
    return 0 if status == 1 else 1


if __name__ == "__main__":
    sys.exit(main())
