#!/usr/bin/python3
"""Parses every manifest of deploy/k8s and checks the fields that must agree: names, ports,
probes, volume mounts, Secrets and ConfigMaps referenced, the daemon's memory budget tied to its
container's memory limit through the image's entrypoint, the replica count of the StatefulSet,
its daemons' --replicas and the proxy's backends, that the proxy's ConfigMap is what
deploy/k8s/proxy-config.sh generates (checked by haproxy -c when haproxy is installed), and the
plan deploy/k8s/scale-down.sh prints in a dry run (its edit of the StatefulSet applied to a
copy)."""

import os
import re
import shutil
import subprocess
import sys
import tempfile
import unittest

import yaml

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
K8S = os.path.join(ROOT, "deploy", "k8s")


def load(path):
    with open(path) as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


def manifests():
    out = {}
    for folder, _, files in os.walk(K8S):
        for name in sorted(files):
            if name.endswith(".yaml"):
                out[os.path.relpath(os.path.join(folder, name), K8S)] = load(
                    os.path.join(folder, name))
    return out


def by_kind(docs, kind, name):
    found = [d for d in docs if d["kind"] == kind and d["metadata"]["name"] == name]
    assert len(found) == 1, f"{kind}/{name}: {len(found)} found"
    return found[0]


def flag(args, name):
    values = [a.split("=", 1)[1] for a in args if a.startswith(f"--{name}=")]
    assert len(values) == 1, f"--{name}: {values}"
    return values[0]


def quantity(text):
    """Bytes of a Kubernetes memory quantity ("4Gi", "512Mi", "1G", "1000")."""
    units = {"Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "Ti": 2**40, "k": 10**3, "M": 10**6,
             "G": 10**9, "T": 10**12}
    match = re.fullmatch(r"([0-9]+)([A-Za-z]*)", str(text))
    assert match and (match.group(2) == "" or match.group(2) in units), text
    return int(match.group(1)) * units.get(match.group(2), 1)


class K8sManifestsTest(unittest.TestCase):
    def setUp(self):
        self.files = manifests()
        base = load(os.path.join(K8S, "kustomization.yaml"))[0]["resources"]
        self.docs = [d for f in base for d in self.files[f]]
        self.sts = by_kind(self.docs, "StatefulSet", "dynamemd")
        self.daemon = self.sts["spec"]["template"]["spec"]["containers"][0]
        self.port = self.daemon["ports"][0]["containerPort"]

    def test_every_manifest_parses_with_kind_and_name(self):
        for name, docs in self.files.items():
            for d in docs:
                self.assertIn("kind", d, name)
                if d["kind"] not in ("Kustomization", "Component"):
                    self.assertIn("name", d["metadata"], name)
                    if d["kind"] != "Namespace":
                        self.assertEqual(d["metadata"]["namespace"], "dynamem", name)

    def test_statefulset_service_ports_and_probes_agree(self):
        svc = by_kind(self.docs, "Service", self.sts["spec"]["serviceName"])
        self.assertEqual(svc["spec"]["clusterIP"], "None")
        labels = self.sts["spec"]["template"]["metadata"]["labels"]
        self.assertEqual(self.sts["spec"]["selector"]["matchLabels"], labels)
        self.assertEqual(svc["spec"]["selector"], labels)
        self.assertEqual(svc["spec"]["ports"][0]["targetPort"], self.daemon["ports"][0]["name"])
        self.assertEqual(svc["spec"]["ports"][0]["port"], self.port)
        self.assertEqual(flag(self.daemon["args"], "address"), f"0.0.0.0:{self.port}")
        for probe in ("readinessProbe", "livenessProbe", "startupProbe"):
            self.assertEqual(self.daemon[probe]["grpc"], {"port": self.port}, probe)
        policy = by_kind(self.docs, "NetworkPolicy", "dynamemd")
        self.assertEqual(policy["spec"]["podSelector"]["matchLabels"], labels)
        self.assertEqual(policy["spec"]["ingress"][0]["ports"][0]["port"], self.port)

    def test_memory_budget_follows_the_memory_limit(self):
        # The Downward API hands the container's own limit to the image's entrypoint, which sets
        # --memory_budget_bytes to DYNAMEM_MEMORY_PERCENT of it; no flag overrides it.
        env = {e["name"]: e for e in self.daemon["env"]}
        ref = env["DYNAMEM_MEMORY_LIMIT_BYTES"]["valueFrom"]["resourceFieldRef"]
        self.assertEqual(ref["containerName"], self.daemon["name"])
        self.assertEqual(ref["resource"], "limits.memory")
        self.assertEqual(str(ref.get("divisor", "1")), "1")
        self.assertFalse([a for a in self.daemon["args"] if a.startswith("--memory_budget_bytes")])
        self.assertNotIn("command", self.daemon)  # the image's entrypoint runs
        with open(os.path.join(ROOT, "deploy", "docker", "Dockerfile")) as f:
            dockerfile = f.read()
        self.assertIn('ENTRYPOINT ["/usr/local/bin/dynamemd-entrypoint"]', dockerfile)
        self.assertRegex(dockerfile, r"COPY .*deploy/docker/entrypoint\.sh "
                                     r"/usr/local/bin/dynamemd-entrypoint")
        with open(os.path.join(ROOT, "deploy", "docker", "entrypoint.sh")) as f:
            entrypoint = f.read()
        self.assertIn("DYNAMEM_MEMORY_LIMIT_BYTES", entrypoint)
        percent = int(env["DYNAMEM_MEMORY_PERCENT"]["value"])
        self.assertTrue(1 <= percent <= 100, percent)
        resources = self.daemon["resources"]
        limit = quantity(resources["limits"]["memory"])
        budget = limit * percent // 100
        # The budget leaves room below the limit and is no smaller than what the pod requests
        # for the sessions it is scheduled with.
        self.assertLess(budget, limit)
        self.assertGreaterEqual(budget, quantity(resources["requests"]["memory"]))

    def test_scale_down_dry_run_prints_the_plan_and_changes_nothing(self):
        script = os.path.join(K8S, "scale-down.sh")
        def contents():
            out = {}
            for f in self.files:
                with open(os.path.join(K8S, f)) as text:
                    out[f] = text.read()
            return out

        before = contents()
        run = subprocess.run([script, "--dry-run", "--from", "3", "2", "--", "--token_file", "t"],
                             capture_output=True, text=True, timeout=30,
                             env=dict(os.environ, KUBECTL="/nonexistent/kubectl"))
        self.assertEqual(run.returncode, 0, run.stderr)
        steps = [line[2:] for line in run.stdout.splitlines() if line.startswith("+ ")]
        for i in range(3):
            self.assertIn(f"port-forward pod/dynamemd-{i} {15051 + i}:50051", steps[i])
        self.assertRegex(steps[3], r"^dynamem rebalance --replicas 127\.0\.0\.1:15051,"
                                   r"127\.0\.0\.1:15052 --leaving 127\.0\.0\.1:15053 ")
        self.assertIn("proxy-config.sh 2 && ", steps[3])
        self.assertIn("rollout restart deployment/dynamem-proxy", steps[3])
        self.assertTrue(steps[3].endswith("--token_file t"), steps[3])
        self.assertRegex(steps[4], r"^dynamem sessions --replicas 127\.0\.0\.1:15053 --json")
        self.assertRegex(steps[5], r"scale statefulset dynamemd --replicas=2$")
        self.assertTrue(steps[6].startswith("sed -i "), steps[6])
        self.assertTrue(steps[7].endswith("apply -f " + os.path.join(
            os.path.realpath(K8S), "dynamemd.yaml")), steps[7])
        self.assertEqual(len(steps), 9, steps)
        self.assertEqual(before, contents())
        # Its edit, on a copy: the StatefulSet and its daemons' --replicas say 2.
        match = re.fullmatch(r"sed -i -e (.+) -e (.+) (\S+)", steps[6])
        self.assertIsNotNone(match, steps[6])
        with tempfile.TemporaryDirectory() as tmp:
            copy = os.path.join(tmp, "dynamemd.yaml")
            shutil.copy(os.path.join(K8S, "dynamemd.yaml"), copy)
            subprocess.run(["sed", "-i", "-e", match.group(1), "-e", match.group(2), copy],
                           check=True)
            sts = by_kind(load(copy), "StatefulSet", "dynamemd")
            self.assertEqual(sts["spec"]["replicas"], 2)
            self.assertEqual(flag(sts["spec"]["template"]["spec"]["containers"][0]["args"],
                                  "replicas"), "2")
        for args, message in [(["--from", "3", "3"], "must be below the current replica count"),
                              (["--from", "3", "0"], "TARGET must be a positive integer"),
                              (["--from", "x", "1"], "must be a positive integer, got 'x'")]:
            refused = subprocess.run([script, "--dry-run"] + args, capture_output=True,
                                     text=True, timeout=30)
            self.assertEqual(refused.returncode, 2, args)
            self.assertIn(message, refused.stderr)

    def test_volumes_and_secrets_agree(self):
        mounts = {m["name"]: m["mountPath"] for m in self.daemon["volumeMounts"]}
        claim = self.sts["spec"]["volumeClaimTemplates"][0]["metadata"]["name"]
        self.assertEqual(os.path.dirname(flag(self.daemon["args"], "db")), mounts[claim])
        volumes = {v["name"]: v for v in self.sts["spec"]["template"]["spec"]["volumes"]}
        tokens = flag(self.daemon["args"], "auth_tokens")
        [(name, path)] = [(n, p) for n, p in mounts.items() if tokens.startswith(p + "/")]
        secret = by_kind(self.docs, "Secret", volumes[name]["secret"]["secretName"])
        self.assertIn(os.path.basename(tokens), secret["stringData"])

    def test_security_context_is_non_root(self):
        for workload in [self.sts, by_kind(self.docs, "Deployment", "dynamem-proxy")]:
            spec = workload["spec"]["template"]["spec"]
            self.assertTrue(spec["securityContext"]["runAsNonRoot"])
            self.assertNotEqual(spec["securityContext"]["runAsUser"], 0)
            for c in spec["containers"]:
                self.assertFalse(c["securityContext"]["allowPrivilegeEscalation"], c["name"])
                self.assertEqual(c["securityContext"]["capabilities"]["drop"], ["ALL"])

    def test_replica_count_matches_daemons_and_proxy(self):
        n = self.sts["spec"]["replicas"]
        self.assertEqual(int(flag(self.daemon["args"], "replicas")), n)
        self.assertEqual(flag(self.daemon["args"], "replica_index"), "$(REPLICA_INDEX)")
        env = {e["name"]: e for e in self.daemon["env"]}
        self.assertEqual(env["REPLICA_INDEX"]["valueFrom"]["fieldRef"]["fieldPath"],
                         "metadata.labels['apps.kubernetes.io/pod-index']")
        cfg = by_kind(self.docs, "ConfigMap", "dynamem-proxy")["data"]["haproxy.cfg"]
        servers = re.findall(r"^\s*server replica(\d+) (\S+)", cfg, re.M)
        svc = self.sts["spec"]["serviceName"]
        self.assertEqual(servers, [(str(i), f"dynamemd-{i}.{svc}.dynamem.svc.cluster.local:"
                                    f"{self.port}") for i in range(n)])
        self.assertIn(f"crc32,mod({n})", cfg)

    def test_proxy_config_is_generated_and_valid(self):
        n = self.sts["spec"]["replicas"]
        with tempfile.TemporaryDirectory() as tmp:
            shutil.copytree(os.path.join(ROOT, "deploy"), os.path.join(tmp, "deploy"))
            subprocess.run(["sh", os.path.join(tmp, "deploy", "k8s", "proxy-config.sh"), str(n)],
                           check=True)
            with open(os.path.join(tmp, "deploy", "k8s", "proxy-config.yaml")) as f:
                generated = f.read()
            with open(os.path.join(K8S, "proxy-config.yaml")) as f:
                self.assertEqual(f.read(), generated, "run deploy/k8s/proxy-config.sh")
            cfg = yaml.safe_load(generated)["data"]["haproxy.cfg"]
            if not os.access("/usr/sbin/haproxy", os.X_OK):
                self.skipTest("haproxy is not installed")
            pem = os.path.join(tmp, "proxy.pem")
            subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt",
                            "ec_paramgen_curve:prime256v1", "-nodes", "-days",
                            "1", "-subj", "/CN=dynamem", "-keyout", pem, "-out", pem + ".crt"],
                           check=True, capture_output=True)
            with open(pem, "a") as out, open(pem + ".crt") as crt:
                out.write(crt.read())
            path = os.path.join(tmp, "haproxy.cfg")
            with open(path, "w") as f:
                f.write(cfg.replace("/etc/dynamem/tls/proxy.pem", pem))
            result = subprocess.run(["/usr/sbin/haproxy", "-c", "-f", path], capture_output=True,
                                    text=True)
            self.assertEqual(result.returncode, 0, result.stdout + result.stderr)

    def test_proxy_deployment_mounts_its_config_and_tls(self):
        proxy = by_kind(self.docs, "Deployment", "dynamem-proxy")
        spec = proxy["spec"]["template"]["spec"]
        container = spec["containers"][0]
        mounts = {m["name"]: m["mountPath"] for m in container["volumeMounts"]}
        volumes = {v["name"]: v for v in spec["volumes"]}
        config = container["args"][container["args"].index("-f") + 1]
        self.assertEqual(os.path.dirname(config), mounts["config"])
        cm = by_kind(self.docs, "ConfigMap", volumes["config"]["configMap"]["name"])
        self.assertIn(os.path.basename(config), cm["data"])
        cfg = cm["data"]["haproxy.cfg"]
        bind = re.search(r"^\s*bind \S+:(\d+) proto h2 ssl crt (\S+)", cfg, re.M)
        self.assertEqual(int(bind.group(1)), container["ports"][0]["containerPort"])
        self.assertEqual(os.path.dirname(bind.group(2)), mounts["tls"])
        secret = by_kind(self.docs, "Secret", volumes["tls"]["secret"]["secretName"])
        self.assertIn(os.path.basename(bind.group(2)), secret["stringData"])
        svc = by_kind(self.docs, "Service", "dynamem")
        self.assertEqual(svc["spec"]["selector"], proxy["spec"]["template"]["metadata"]["labels"])
        self.assertEqual(svc["spec"]["ports"][0]["targetPort"], container["ports"][0]["name"])

    def test_litestream_sidecar_replicates_the_daemons_database(self):
        component = load(os.path.join(K8S, "litestream", "kustomization.yaml"))[0]
        self.assertEqual(component["kind"], "Component")
        docs = [d for f in component["resources"] for d in self.files["litestream/" + f]]
        patch = self.files["litestream/" + component["patches"][0]["path"]][0]
        self.assertEqual(patch["metadata"]["name"], self.sts["metadata"]["name"])
        sidecar = patch["spec"]["template"]["spec"]["containers"][0]
        mounts = {m["name"]: m["mountPath"] for m in sidecar["volumeMounts"]}
        claim = self.sts["spec"]["volumeClaimTemplates"][0]["metadata"]["name"]
        config_path = sidecar["args"][sidecar["args"].index("-config") + 1]
        volume = patch["spec"]["template"]["spec"]["volumes"][0]
        cm = by_kind(docs, "ConfigMap", volume["configMap"]["name"])
        self.assertEqual(os.path.dirname(config_path), mounts[volume["name"]])
        litestream = yaml.safe_load(cm["data"][os.path.basename(config_path)])
        self.assertEqual(litestream["dbs"][0]["path"], flag(self.daemon["args"], "db"))
        self.assertEqual(mounts[claim], os.path.dirname(litestream["dbs"][0]["path"]))
        by_kind(docs, "Secret", sidecar["envFrom"][0]["secretRef"]["name"])


if __name__ == "__main__":
    unittest.main()
