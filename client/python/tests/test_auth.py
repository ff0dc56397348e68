"""The Python client against a real dynamemd with bearer tokens and TLS (mutual, in one test):
certificates from a throw-away CA made with the `openssl` command, the token's role and its
session patterns enforced, the refusals as dynamem.Error with their reasons, a control loop
that keeps its token across a reconnect."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import unittest

import grpc

import dynamem
import linear
from daemon import Dynamemd

ADMIN = "admin-token-0123456789"
LAB = "lab-token-0123456789"  # write on lab-*
READER = "read-token-0123456789"


def make_tls_files(directory: str) -> None:
    """ca.pem; server.pem/server.key for 127.0.0.1; client.pem/client.key; all signed by the CA."""
    key = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    with open(os.path.join(directory, "server.ext"), "w") as f:
        f.write("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    commands = [
        ["req", "-x509", *key, "-keyout", "ca.key", "-out", "ca.pem", "-days", "1", "-subj", "/CN=ca"],
        ["req", *key, "-keyout", "server.key", "-out", "server.csr", "-subj", "/CN=localhost"],
        ["x509", "-req", "-in", "server.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
         "-days", "1", "-extfile", "server.ext", "-out", "server.pem"],
        ["req", *key, "-keyout", "client.key", "-out", "client.csr", "-subj", "/CN=robot"],
        ["x509", "-req", "-in", "client.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
         "-days", "1", "-out", "client.pem"],
    ]
    for command in commands:
        subprocess.run(["openssl", *command], cwd=directory, check=True, capture_output=True)


class AuthTest(unittest.TestCase):
    def setUp(self) -> None:
        self.directory = tempfile.mkdtemp(prefix="dynamem-python-auth-")
        self.addCleanup(shutil.rmtree, self.directory, ignore_errors=True)
        make_tls_files(self.directory)
        with open(self.path("tokens"), "w") as f:
            f.write(f"{ADMIN}\n{LAB} write lab-*\n{READER} read\n")

    def path(self, name: str) -> str:
        return os.path.join(self.directory, name)

    def start(self, *extra: str) -> Dynamemd:
        daemon = Dynamemd(
            self.directory,
            extra=["--auth_tokens", self.path("tokens"), "--tls_cert", self.path("server.pem"),
                   "--tls_key", self.path("server.key"), *extra],
        )
        self.addCleanup(daemon.close)
        return daemon

    def connect(self, daemon: Dynamemd, token, **tls) -> dynamem.Client:
        client = dynamem.Client(daemon.address, token=token, tls_ca=self.path("ca.pem"), timeout=10, **tls)
        self.addCleanup(client.close)
        return client

    def test_roles_and_patterns_over_tls(self) -> None:
        daemon = self.start()
        admin = self.connect(daemon, ADMIN)
        admin.create_session("prod", linear.options())
        lab = self.connect(daemon, LAB)
        lab.create_session("lab-1", linear.options())
        self.assertEqual([s.name for s in lab.list_sessions()], ["lab-1"])
        self.assertEqual(sorted(s.name for s in admin.list_sessions()), ["lab-1", "prod"])

        with self.assertRaises(dynamem.Error) as denied:
            lab.stats("prod")
        self.assertEqual(denied.exception.code, grpc.StatusCode.PERMISSION_DENIED)
        self.assertEqual(denied.exception.reason, "ROLE_REQUIRED")
        self.assertIn("'prod'", str(denied.exception))
        with self.assertRaises(dynamem.Error) as not_admin:
            self.connect(daemon, READER).delete_session("prod")
        self.assertEqual(not_admin.exception.code, grpc.StatusCode.PERMISSION_DENIED)
        self.assertIn("needs the role 'admin'", str(not_admin.exception))

        for token, reason in ((None, "MISSING_TOKEN"), ("wrong-token-0123456789", "UNKNOWN_TOKEN")):
            with self.assertRaises(dynamem.Error) as refused:
                self.connect(daemon, token).list_sessions()
            self.assertEqual(refused.exception.code, grpc.StatusCode.UNAUTHENTICATED)
            self.assertEqual(refused.exception.reason, reason)

        # The control loop's stream carries the token, and so does the stream of a reconnect.
        loop = lab.control_loop("lab-1", "robot")
        linear.drive(loop, episodes=2, steps=5, seed=3)
        loop.reconnect()
        linear.drive(loop, episodes=1, steps=5, seed=4)
        loop.close()
        self.assertEqual(lab.stats("lab-1").steps, 15)

        exported = self.path("lab-1.dynamem")
        admin.export_session("lab-1", exported)
        with self.assertRaises(dynamem.Error) as no_export:
            lab.export_session("lab-1", self.path("lab-copy.dynamem"))
        self.assertEqual(no_export.exception.code, grpc.StatusCode.PERMISSION_DENIED)
        self.assertEqual(admin.import_session(exported, "lab-2").name, "lab-2")

    def test_mutual_tls_requires_a_client_certificate(self) -> None:
        daemon = self.start("--tls_client_ca", self.path("ca.pem"))
        with self.assertRaises(dynamem.Error) as refused:
            dynamem.Client(daemon.address, token=ADMIN, tls_ca=self.path("ca.pem"), timeout=2)
        self.assertEqual(refused.exception.code, grpc.StatusCode.UNAVAILABLE)
        client = self.connect(daemon, ADMIN, tls_cert=self.path("client.pem"), tls_key=self.path("client.key"))
        self.assertEqual(client.list_sessions(), [])


if __name__ == "__main__":
    unittest.main()
