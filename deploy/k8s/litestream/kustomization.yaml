# Optional: continuous backup of every replica's database to object storage with Litestream,
# as a sidecar of each dynamemd pod (kustomization.yaml: `components: [litestream]`). A lost
# volume is then restored from its replica's copy (docs/scaling.md, "A lost replica").
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
resources:
  - litestream-config.yaml
patches:
  - path: statefulset-patch.yaml
