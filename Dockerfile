# syntax=docker/dockerfile:1.6
#
# PersonaGest Serve container image (docs/operations.md, "Container image").
#
#   docker build -t persona-serve:0.1.0-cpu .                        # CPU (default)
#   docker build --build-arg VARIANT=cuda \
#                --build-arg LIBTORCH_SHA256=<sha256 of the zip> \
#                -t persona-serve:0.1.0-cuda .                       # NVIDIA GPUs
#
# One source of truth: the build stage runs the same scripts/install_deps.sh and
# scripts/build.sh that developer setup and CI run, then
# scripts/stage_runtime.sh, which gathers the executables and exactly the
# shared libraries they load; the runtime stage is the slim base plus that
# stage (no package manager step: Debian's libtorch packages would pull
# OpenCV, Qt5, FFmpeg and GDAL, 1.45 GB; this image is about 360 MB). Package
# lists and CMake invocations live in the scripts, never here; tests/deploy/
# fails when this file drifts from them, and runs stage_runtime.sh's result
# alone with glibc (deploy_runtime_closure). Needs BuildKit (the default builder since
# Docker 23): it skips the stages of the variant not selected.

# cpu: Debian's libtorch (CPU only). cuda: the official CUDA libtorch zip.
ARG VARIANT=cpu

# ---------------------------------------------------------------- build stage
FROM debian:bookworm AS build-deps
WORKDIR /src
# Only the dependency script and lists first, so that source edits reuse the
# (large) package layer.
COPY scripts/install_deps.sh scripts/install_deps.sh
COPY scripts/packages/ scripts/packages/
RUN scripts/install_deps.sh build

FROM build-deps AS torch-cpu
# Debian's libtorch-dev from the build list; nothing to add.
ENV PERSONA_TORCH_CMAKE_ARGS=""

FROM build-deps AS torch-cuda
# The official libtorch build for CUDA ("cxx11 ABI, shared with deps"). It
# bundles the CUDA runtime, cuBLAS and cuDNN; the node supplies only the
# driver (libcuda) through the NVIDIA container toolkit. Pin the version the
# code was validated with and give the zip's SHA-256: the build refuses an
# unverified download. See docs/operations.md, "CUDA image".
ARG LIBTORCH_URL=https://download.pytorch.org/libtorch/cu121/libtorch-cxx11-abi-shared-with-deps-2.1.2%2Bcu121.zip
ARG LIBTORCH_SHA256=""
RUN scripts/install_deps.sh cuda-build
RUN test -n "${LIBTORCH_SHA256}" \
      || { echo "VARIANT=cuda needs --build-arg LIBTORCH_SHA256=<sha256 of ${LIBTORCH_URL}>" >&2; exit 1; } \
 && curl -fsSL --retry 3 -o /tmp/libtorch.zip "${LIBTORCH_URL}" \
 && echo "${LIBTORCH_SHA256}  /tmp/libtorch.zip" | sha256sum -c - \
 && unzip -q /tmp/libtorch.zip -d /opt \
 && rm /tmp/libtorch.zip \
 && test -f /opt/libtorch/share/cmake/Torch/TorchConfig.cmake
# CMAKE_PREFIX_PATH is searched before the system paths, so find_package(Torch)
# takes this libtorch over Debian's CPU-only one.
ENV PERSONA_TORCH_CMAKE_ARGS="-DCMAKE_PREFIX_PATH=/opt/libtorch"

FROM torch-${VARIANT} AS build
COPY . .
# The ccache cache mount makes rebuilds incremental without entering the image.
# Tests are CI's job; the image needs only the executables and their
# libraries, staged in build/runtime.
RUN --mount=type=cache,target=/src/.cache/ccache \
    scripts/build.sh -DPERSONA_BUILD_TESTS=OFF ${PERSONA_TORCH_CMAKE_ARGS} \
 && scripts/stage_runtime.sh build/bin build/runtime

# -------------------------------------------------------------- runtime stage
FROM debian:bookworm-slim AS runtime-base
# A fixed numeric UID/GID: Kubernetes' runAsNonRoot can only verify a numeric
# USER, and the Deployment's securityContext names the same IDs.
RUN groupadd --system --gid 10001 persona \
 && useradd --system --uid 10001 --gid persona --no-create-home \
            --home-dir /nonexistent --shell /usr/sbin/nologin persona

FROM runtime-base AS runtime-cpu

FROM runtime-base AS runtime-cuda
# The staged libraries include the official libtorch's (CUDA runtime, cuBLAS,
# cuDNN); the driver's libcuda comes from the host through the toolkit.
ENV NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=compute,utility

FROM runtime-${VARIANT} AS runtime
ARG VARIANT
LABEL org.opencontainers.image.title="persona-serve" \
      org.opencontainers.image.description="PersonaGest Serve: streamed speech to SMPL-X co-speech gesture frames over gRPC" \
      io.persona.variant="${VARIANT}"
# bin/: persona-server, and persona-bench to measure per-pod capacity on the
# real node type, persona-train and persona-client, small and useful next to
# it (scripts/stage_runtime.sh lists them); lib/: their shared libraries.
COPY --from=build /src/build/runtime/ /opt/persona/
ENV PATH=/opt/persona/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    LD_LIBRARY_PATH=/opt/persona/lib
# Every symbol of every executable resolves in this image, or the build stops.
RUN for tool in persona-server persona-client persona-bench persona-train; do \
      LD_BIND_NOW=1 "$tool" --version >/dev/null || exit 1; \
    done
# The server embeds this model; the directory is also shipped so that
# --model=/opt/persona/models/default and operators' inspection work.
COPY models/default/ /opt/persona/models/default/
WORKDIR /opt/persona
# libgomp's worker threads otherwise spin while OpenBLAS' pool works and steal
# its cores: 2-3x slower inference measured on small machines.
ENV OMP_WAIT_POLICY=PASSIVE
USER 10001:10001
# gRPC (GestureService, grpc.health.v1, reflection) and Prometheus /metrics.
EXPOSE 50051 9464
# Liveness: the "" service is SERVING while the process runs. Readiness (the
# persona.v1.GestureService name, NOT_SERVING at the session limit or while
# draining) is not a container-health signal: a full server is healthy.
# --port below and this check go together; override both or neither.
HEALTHCHECK --interval=15s --timeout=5s --start-period=120s --retries=3 \
  CMD ["persona-client", "health", "--server=127.0.0.1:50051", "--timeout_seconds=4"]
# The server handles SIGTERM itself (readiness off, drain, exit 0) and starts
# no children, so it runs as PID 1 without an init. Give `docker stop` a
# timeout above --drain_deadline_seconds (docker stop -t 45, or compose's
# stop_grace_period).
STOPSIGNAL SIGTERM
ENTRYPOINT ["persona-server"]
CMD ["--port=50051", "--metrics_port=9464"]
