# kubectl apply -k deploy/k8s (with the Litestream sidecar: add `components: [litestream]`).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - namespace.yaml
  - secrets.yaml
  - dynamemd.yaml
  - proxy-config.yaml
  - proxy.yaml
