apiVersion: v1
kind: Namespace
metadata:
  name: persona
  labels:
    app.kubernetes.io/part-of: persona-serve
    # The server runs as non-root with no privileges (deployment.yaml), so
    # the restricted Pod Security Standard can be enforced.
    pod-security.kubernetes.io/enforce: restricted
