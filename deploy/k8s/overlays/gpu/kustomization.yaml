# GPU inference: the CUDA image (Dockerfile VARIANT=cuda), one GPU per pod.
#   kubectl apply -k deploy/k8s/overlays/gpu
# Needs the NVIDIA device plugin (or GPU Operator) on the GPU nodes. Point the
# image at your registry first:
#   (cd deploy/k8s/overlays/gpu && kustomize edit set image persona-serve=REGISTRY/persona-serve:0.1.0-cuda)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
- ../../base
images:
- name: persona-serve
  newTag: 0.1.0-cuda
configMapGenerator:
- name: persona-server-flags
  behavior: merge
  files:
  - device.flags
patches:
- path: deployment-patch.yaml
- path: hpa-patch.yaml
