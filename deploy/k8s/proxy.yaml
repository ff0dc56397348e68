# The proxy: HAProxy routing each call to the replica that owns its session (the
# `dynamem-session` metadata's CRC-32 modulo the replicas), with the configuration of
# proxy-config.yaml. Stateless: any number of copies route alike. Clients connect to the
# dynamem Service over TLS (the dynamem-tls Secret's proxy.pem).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: dynamem-proxy
  namespace: dynamem
spec:
  replicas: 2
  selector:
    matchLabels: {app: dynamem-proxy}
  template:
    metadata:
      labels: {app: dynamem-proxy}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10002
        runAsGroup: 10002
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: haproxy
          image: haproxy:2.6
          args: [-W, -db, -f, /usr/local/etc/haproxy/haproxy.cfg]
          ports:
            - {name: grpc, containerPort: 50051}
          readinessProbe:
            tcpSocket: {port: 50051}
            periodSeconds: 2
          livenessProbe:
            tcpSocket: {port: 50051}
            periodSeconds: 10
          resources:
            requests: {cpu: 500m, memory: 128Mi}
            limits: {memory: 512Mi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: config, mountPath: /usr/local/etc/haproxy, readOnly: true}
            - {name: tls, mountPath: /etc/dynamem/tls, readOnly: true}
      volumes:
        - name: config
          configMap:
            name: dynamem-proxy
        - name: tls
          secret:
            secretName: dynamem-tls
            defaultMode: 0400
---
apiVersion: v1
kind: Service
metadata:
  name: dynamem
  namespace: dynamem
spec:
  selector: {app: dynamem-proxy}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
