# The namespace of the dynamem fleet (docs/scaling.md).
apiVersion: v1
kind: Namespace
metadata:
  name: dynamem
