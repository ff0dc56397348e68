# The tokens of the replicas (docs/security.md's token file: TOKEN ROLE [SESSION_PATTERN,...]) and
# the proxy's TLS certificate with its key (one PEM). Replace the placeholders before applying,
# e.g. kubectl -n dynamem create secret generic dynamem-tls --from-file=proxy.pem.
apiVersion: v1
kind: Secret
metadata:
  name: dynamem-tokens
  namespace: dynamem
type: Opaque
stringData:
  tokens: |
    REPLACE-WITH-AN-ADMIN-TOKEN-OF-32-CHARACTERS admin
---
apiVersion: v1
kind: Secret
metadata:
  name: dynamem-tls
  namespace: dynamem
type: Opaque
stringData:
  proxy.pem: |
    REPLACE WITH THE PROXY'S CERTIFICATE CHAIN AND PRIVATE KEY (PEM)
