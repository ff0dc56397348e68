"""What the daemon does not send yet, through a real gRPC server in this process that speaks the
Dynamem service: the grpc-status-details-bin trailer decoded into dynamem.Error, the bearer
token and the dynamem-session header on every call, and TLS (mutual, with a self-signed
certificate). The rest of the client's errors are tested against dynamemd itself."""

from __future__ import annotations

import concurrent.futures
import os
import pickle
import shutil
import subprocess
import tempfile
import threading
import unittest
from typing import List, Tuple

import grpc
from google.protobuf import any_pb2, duration_pb2

import dynamem
from dynamem.v1 import dynamem_pb2 as pb
from dynamem.v1 import dynamem_pb2_grpc as pb_grpc
from dynamem.v1 import errors_pb2


def _packed(message) -> any_pb2.Any:
    packed = any_pb2.Any()
    packed.Pack(message)  # type URL type.googleapis.com/dynamem.v1.<Message>
    return packed


def rich_status() -> errors_pb2.RpcStatus:
    bad = errors_pb2.BadRequest()
    bad.field_violations.add(field="options.model.k", description="must be in [3, 4096], got 1")
    bad.field_violations.add(field="options.state[0].lower", description="must be < upper")
    status = errors_pb2.RpcStatus(code=grpc.StatusCode.INVALID_ARGUMENT.value[0], message="options.model.k: bad")
    status.details.append(_packed(errors_pb2.ErrorInfo(reason="OPTION_OUT_OF_RANGE", domain="dynamem", metadata={"field": "k"})))
    status.details.append(_packed(bad))
    status.details.append(_packed(errors_pb2.RetryInfo(retry_delay=duration_pb2.Duration(seconds=1, nanos=500_000_000))))
    status.details.append(_packed(pb.Stats()))  # a detail of another type is skipped
    return status


class Servicer(pb_grpc.DynamemServicer):
    """GetSession answers, or fails as the session's name says; every call's metadata is kept."""

    def __init__(self) -> None:
        self.metadata: List[Tuple[str, Tuple[Tuple[str, str], ...]]] = []
        self._lock = threading.Lock()

    def _record(self, method: str, context: grpc.ServicerContext) -> None:
        with self._lock:
            self.metadata.append((method, tuple((m.key, m.value) for m in context.invocation_metadata())))

    def GetSession(self, request, context):
        self._record("GetSession", context)
        if request.session.name == "rich":
            context.set_trailing_metadata((("grpc-status-details-bin", rich_status().SerializeToString()),))
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, "options.model.k: bad")
        if request.session.name == "damaged":
            context.set_trailing_metadata((("grpc-status-details-bin", b"\xff\xff\xff"),))
            context.abort(grpc.StatusCode.UNAVAILABLE, "try later")
        return pb.Session(name=request.session.name, id=7)

    def ListSessions(self, request, context):
        self._record("ListSessions", context)
        return pb.ListSessionsResponse()


class InProcessServer:
    def __init__(self, credentials: grpc.ServerCredentials = None) -> None:
        self.servicer = Servicer()
        self.server = grpc.server(concurrent.futures.ThreadPoolExecutor(max_workers=2))
        pb_grpc.add_DynamemServicer_to_server(self.servicer, self.server)
        if credentials is None:
            self.port = self.server.add_insecure_port("127.0.0.1:0")
        else:
            self.port = self.server.add_secure_port("127.0.0.1:0", credentials)
        self.server.start()

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def stop(self) -> None:
        self.server.stop(grace=None)


class DetailsTest(unittest.TestCase):
    def setUp(self) -> None:
        self.server = InProcessServer()
        self.addCleanup(self.server.stop)
        self.client = dynamem.Client(self.server.address, token="s3cret")
        self.addCleanup(self.client.close)

    def test_the_trailer_fills_reason_violations_and_retry_delay(self) -> None:
        with self.assertRaises(dynamem.Error) as caught:
            self.client.get_session("rich")
        error = caught.exception
        self.assertEqual(error.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertEqual(error.message, "options.model.k: bad")
        self.assertEqual(error.reason, "OPTION_OUT_OF_RANGE")
        self.assertEqual(error.domain, "dynamem")
        self.assertEqual(error.metadata, {"field": "k"})
        self.assertEqual(
            error.field_violations,
            (
                dynamem.FieldViolation("options.model.k", "must be in [3, 4096], got 1"),
                dynamem.FieldViolation("options.state[0].lower", "must be < upper"),
            ),
        )
        self.assertEqual(error.retry_delay, 1.5)
        self.assertEqual(repr(pickle.loads(pickle.dumps(error))), repr(error))
        self.assertEqual(pickle.loads(pickle.dumps(error)).metadata, {"field": "k"})

    def test_a_damaged_trailer_leaves_the_status(self) -> None:
        with self.assertRaises(dynamem.Error) as caught:
            self.client.get_session("damaged")
        self.assertEqual(caught.exception.code, grpc.StatusCode.UNAVAILABLE)
        self.assertEqual(caught.exception.message, "try later")
        self.assertEqual((caught.exception.reason, caught.exception.field_violations), ("", ()))

    def test_every_call_carries_the_token_and_session_calls_the_session(self) -> None:
        self.client.get_session("arm")
        self.client.get_session("bras articulé")
        self.client.list_sessions()
        calls = [(method, dict(metadata)) for method, metadata in self.server.servicer.metadata]
        self.assertEqual([m for m, _ in calls], ["GetSession", "GetSession", "ListSessions"])
        for _, metadata in calls:
            self.assertEqual(metadata["authorization"], "Bearer s3cret")
        self.assertEqual(calls[0][1]["dynamem-session"], "arm")
        # A name that is not one (outside printable ASCII without spaces) goes without it: the
        # daemon refuses the name itself.
        self.assertNotIn("dynamem-session", calls[1][1])
        self.assertNotIn("dynamem-session", calls[2][1])

    def test_a_token_must_be_printable_ascii(self) -> None:
        with self.assertRaisesRegex(ValueError, "token must be non-empty printable ASCII"):
            dynamem.Client(self.server.address, token="line\nbreak")


@unittest.skipUnless(shutil.which("openssl"), "openssl makes the test certificate")
class TlsTest(unittest.TestCase):
    def setUp(self) -> None:
        self.directory = tempfile.mkdtemp(prefix="dynamem-tls-")
        self.addCleanup(shutil.rmtree, self.directory, ignore_errors=True)
        self.cert, self.key = os.path.join(self.directory, "cert.pem"), os.path.join(self.directory, "key.pem")
        subprocess.run(
            ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=localhost",
             "-addext", "subjectAltName=IP:127.0.0.1,DNS:localhost", "-keyout", self.key, "-out", self.cert],
            check=True, capture_output=True, timeout=30,
        )
        with open(self.cert, "rb") as c, open(self.key, "rb") as k:
            pem_cert, pem_key = c.read(), k.read()
        # Mutual TLS: the one self-signed certificate is the server's, the client's and the CA.
        credentials = grpc.ssl_server_credentials([(pem_key, pem_cert)], root_certificates=pem_cert,
                                                  require_client_auth=True)
        self.server = InProcessServer(credentials)
        self.addCleanup(self.server.stop)

    def test_mutual_tls_from_files(self) -> None:
        with dynamem.Client(self.server.address, token="t", tls_ca=self.cert, tls_cert=self.cert, tls_key=self.key) as client:
            self.assertEqual(client.get_session("arm").id, 7)
        self.assertEqual(dict(self.server.servicer.metadata[0][1])["authorization"], "Bearer t")

    def test_without_the_client_certificate_the_server_refuses(self) -> None:
        with self.assertRaises(dynamem.Error) as caught:
            dynamem.Client(self.server.address, tls_ca=self.cert, timeout=1)
        self.assertEqual(caught.exception.code, grpc.StatusCode.UNAVAILABLE)

    def test_cert_and_key_go_together(self) -> None:
        with self.assertRaisesRegex(ValueError, "tls_cert and tls_key go together"):
            dynamem.Client(self.server.address, tls_cert=self.cert)


if __name__ == "__main__":
    unittest.main()
