# The replicas: one dynamemd and one persistent volume per pod. Pod dynamemd-I is replica I of
# --replicas (its ordinal, from the pod-index label of Kubernetes 1.28+), owns the sessions whose
# name's CRC-32 modulo --replicas is I, and keeps them on its own volume: a pod that is
# rescheduled comes back on the same volume with the same sessions (docs/scaling.md). Changing
# `replicas` means `dynamem rebalance` and a new proxy configuration, never a scale alone.
apiVersion: v1
kind: Service
metadata:
  name: dynamemd
  namespace: dynamem
  labels: {app: dynamemd}
spec:
  # Headless: each pod has its own name (dynamemd-0.dynamemd.dynamem.svc.cluster.local), which
  # the proxy's backends use; nothing balances between them.
  clusterIP: None
  selector: {app: dynamemd}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: dynamemd
  namespace: dynamem
spec:
  serviceName: dynamemd
  replicas: 3
  # The replicas are independent shards: none waits for another to start.
  podManagementPolicy: Parallel
  selector:
    matchLabels: {app: dynamemd}
  template:
    metadata:
      labels: {app: dynamemd}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      # SIGTERM drains the streams (--drain_timeout_s 5) and checkpoints every agent.
      terminationGracePeriodSeconds: 30
      containers:
        - name: dynamemd
          image: dynamem/dynamemd:latest
          # Plaintext HTTP/2 on the pod network, with tokens: the proxy terminates the clients'
          # TLS, and the NetworkPolicy below lets only the proxy (and the kubelet's probes, which
          # cannot speak TLS) reach the port. --insecure says so to the daemon, which otherwise
          # refuses an address beyond loopback without TLS.
          args:
            - --address=0.0.0.0:50051
            - --db=/var/lib/dynamem/dynamem.db
            - --auth_tokens=/etc/dynamem/tokens/tokens
            - --insecure
            - --replicas=3
            - --replica_index=$(REPLICA_INDEX)
          env:
            - name: REPLICA_INDEX
              valueFrom:
                fieldRef:
                  fieldPath: metadata.labels['apps.kubernetes.io/pod-index']
            # The image's entrypoint sets --memory_budget_bytes to DYNAMEM_MEMORY_PERCENT of the
            # container's memory limit (deploy/docker/entrypoint.sh): the daemon refuses to grow
            # before the kernel would kill it, and the rest is SQLite's and gRPC's.
            - name: DYNAMEM_MEMORY_LIMIT_BYTES
              valueFrom:
                resourceFieldRef:
                  containerName: dynamemd
                  resource: limits.memory
                  divisor: "1"
            - {name: DYNAMEM_MEMORY_PERCENT, value: "75"}
          ports:
            - {name: grpc, containerPort: 50051}
          # The gRPC health service: NOT_SERVING once SIGTERM drains.
          readinessProbe:
            grpc: {port: 50051}
            periodSeconds: 2
            failureThreshold: 2
          livenessProbe:
            grpc: {port: 50051}
            initialDelaySeconds: 10
            periodSeconds: 10
            failureThreshold: 3
          # Opening a large database replays its logs into memory: up to 5 minutes.
          startupProbe:
            grpc: {port: 50051}
            periodSeconds: 5
            failureThreshold: 60
          # The sessions' memories and agents live in RAM: the limit bounds what the daemon may
          # hold, through its memory budget (DYNAMEM_MEMORY_LIMIT_BYTES above: 3Gi of 4Gi).
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {memory: 4Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: data, mountPath: /var/lib/dynamem}
            - {name: tokens, mountPath: /etc/dynamem/tokens, readOnly: true}
      volumes:
        - name: tokens
          secret:
            secretName: dynamem-tokens
            defaultMode: 0400
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests: {storage: 20Gi}
---
# Only the proxy reaches the replicas.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: dynamemd
  namespace: dynamem
spec:
  podSelector:
    matchLabels: {app: dynamemd}
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector:
            matchLabels: {app: dynamem-proxy}
      ports:
        - {port: 50051}
