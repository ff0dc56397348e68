# Litestream's configuration: the replica's database (the data volume's dynamem.db, in WAL
# mode) to a bucket path of its own pod ($POD_NAME), with the credentials of the
# dynamem-litestream Secret.
apiVersion: v1
kind: ConfigMap
metadata:
  name: dynamem-litestream
  namespace: dynamem
data:
  litestream.yml: |
    dbs:
      - path: /var/lib/dynamem/dynamem.db
        replicas:
          - url: s3://REPLACE-WITH-A-BUCKET/dynamem/${POD_NAME}
---
apiVersion: v1
kind: Secret
metadata:
  name: dynamem-litestream
  namespace: dynamem
type: Opaque
stringData:
  LITESTREAM_ACCESS_KEY_ID: REPLACE-WITH-THE-BUCKET-KEY-ID
  LITESTREAM_SECRET_ACCESS_KEY: REPLACE-WITH-THE-BUCKET-SECRET
