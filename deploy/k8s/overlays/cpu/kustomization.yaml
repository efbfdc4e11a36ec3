# CPU inference (Debian's libtorch): the base as it is, with the CPU image.
#   kubectl apply -k deploy/k8s/overlays/cpu
# Point the image at your registry first:
#   (cd deploy/k8s/overlays/cpu && kustomize edit set image persona-serve=REGISTRY/persona-serve:0.1.0-cpu)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
- ../../base
images:
- name: persona-serve
  newTag: 0.1.0-cpu
