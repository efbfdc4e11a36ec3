apiVersion: apps/v1
kind: Deployment
metadata:
  name: persona-server
spec:
  strategy:
    rollingUpdate:
      # GPUs are scarce: surge one pod at a time so that a rollout needs one
      # spare GPU, not a quarter of the fleet's. maxUnavailable stays 0.
      maxSurge: 1
  template:
    spec:
      # nvidia.com/gpu.present is set by NVIDIA GPU feature discovery (part of
      # the GPU Operator). On clouds without it use the provider's label,
      # e.g. cloud.google.com/gke-accelerator: nvidia-l4.
      nodeSelector:
        nvidia.com/gpu.present: "true"
      # GPU node pools are commonly tainted so that only GPU workloads land
      # there (GKE adds nvidia.com/gpu=present:NoSchedule itself).
      tolerations:
      - key: nvidia.com/gpu
        operator: Exists
        effect: NoSchedule
      containers:
      - name: persona-server
        env:
        # The root filesystem is read-only and the image user has no home:
        # let the CUDA driver keep its JIT cache in the /tmp emptyDir.
        - name: CUDA_CACHE_PATH
          value: /tmp/cuda-cache
        resources:
          # The CPU cores run audio decoding, features and gRPC for all the
          # GPU's sessions (and set --threads); the model runs on the GPU.
          requests:
            cpu: "4"
            memory: 16Gi
          limits:
            memory: 16Gi
            nvidia.com/gpu: 1
