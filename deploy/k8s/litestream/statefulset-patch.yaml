apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: dynamemd
  namespace: dynamem
spec:
  template:
    spec:
      containers:
        - name: litestream
          image: litestream/litestream:0.3
          args: [replicate, -config, /etc/litestream/litestream.yml]
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef: {fieldPath: metadata.name}
          envFrom:
            - secretRef: {name: dynamem-litestream}
          resources:
            requests: {cpu: 100m, memory: 64Mi}
            limits: {memory: 256Mi}
          securityContext:
            runAsNonRoot: true
            runAsUser: 10001
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: data, mountPath: /var/lib/dynamem}
            - {name: litestream-config, mountPath: /etc/litestream, readOnly: true}
      volumes:
        - name: litestream-config
          configMap:
            name: dynamem-litestream
