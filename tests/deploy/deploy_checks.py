#!/usr/bin/python3
"""Static checks of the deployment files; ctest runs each as its own test
(tests/deploy/CMakeLists.txt, label `deploy`):

  deploy_checks.py dockerfile   Dockerfile in step with scripts/ and apt
  deploy_checks.py k8s [--kustomize]  manifests consistent with each other,
                                with the server's flags and with the image
  deploy_checks.py metrics      rules and dashboard use only exported metrics
  deploy_checks.py manifests    every YAML/JSON file under deploy/ parses
  deploy_checks.py docs         docs/operations.md covers flags and alerts

Each prints one FAIL line per problem and exits 1 if there was any.
"""

import argparse
import json
import os
import re
import shlex
import subprocess

import yaml

import deploylib as lib
from deploylib import Checker

READINESS_SERVICE = "persona.v1.GestureService"
SERVER_DEFAULTS = {"max_sessions": 64, "drain_deadline_seconds": 30.0, "idle_timeout_seconds": 30.0,
                   "max_stream_audio_seconds": 14400.0, "metrics_linger_seconds": 0.0}
# The series Prometheus itself adds to each scrape; not server metrics.
SCRAPE_SERIES = {"up"}
# Labels every scraped series carries (prometheus.yml and the ServiceMonitor).
TARGET_LABELS = {"job", "instance", "namespace", "pod"}
JOB = "persona-server"


# ----------------------------------------------------------------- Dockerfile

def check_dockerfile():
    c = Checker("dockerfile")
    instructions = lib.dockerfile_instructions(lib.read("Dockerfile"))
    patterns = lib.dockerignore_patterns()
    stages, stage, variant_default = {}, None, None
    for word, args in instructions:
        if word == "ARG" and args.startswith("VARIANT=") and stage is None:
            variant_default = args.split("=", 1)[1]
        if word == "FROM":
            m = re.fullmatch(r"(?:--platform=\S+\s+)?(\S+)(?:\s+AS\s+(\S+))?", args, re.IGNORECASE)
            image, stage = m.group(1), m.group(2) or f"#{len(stages)}"
            stages[stage] = {"from": image, "steps": []}
            c.check(image.replace("${VARIANT}", "cpu") in stages or image in ("debian:bookworm", "debian:bookworm-slim"),
                    f"stage {stage} starts FROM {image}: only debian:bookworm(-slim) or an earlier stage")
        elif stage:
            stages[stage]["steps"].append((word, args))
    c.check(variant_default == "cpu", "ARG VARIANT (before the first FROM) must default to cpu")
    for variant in ("cpu", "cuda"):
        for prefix in ("torch", "runtime"):
            c.check(f"{prefix}-{variant}" in stages, f"VARIANT={variant} needs a stage {prefix}-{variant}")
    if not c.check(list(stages)[-1:] == ["runtime"], "the last stage (the image) must be named runtime"):
        return c.finish()

    def lineage(name, variant):
        """The stages an image of `variant` is built from, base first."""
        chain = []
        while name in stages:
            chain.insert(0, name)
            name = stages[name]["from"].replace("${VARIANT}", variant)
        return chain

    def steps(name, variant, word):
        return [a for s in lineage(name, variant) for w, a in stages[s]["steps"] if w == word]

    ran = {}  # install_deps.sh package set or build.sh -> stage
    for name, s in stages.items():
        for word, args in s["steps"]:
            if word == "RUN":
                c.check(not re.search(r"\bapt(-get)?\s+(-\S+\s+)*install\b|\bdpkg\s+-i\b|\bpip3?\s+install\b", args),
                        f"stage {name}: RUN installs packages itself ({args[:60]}...); add them to "
                        "scripts/packages/*.txt and run scripts/install_deps.sh")
                c.check(not re.search(r"(?<![\w/.-])cmake\s+[-.]", args),
                        f"stage {name}: RUN calls cmake directly; scripts/build.sh is the one build command")
                for m in re.finditer(r"(\S*install_deps\.sh)((?:\s+[A-Za-z0-9_-]+)*)", args):
                    c.check(m.group(2).split(), f"stage {name}: {m.group(1)} without a package set")
                    for package_set in m.group(2).split():
                        c.check(os.path.isfile(lib.path("scripts", "packages", f"{package_set}.txt")),
                                f"stage {name}: install_deps.sh {package_set}: no scripts/packages/{package_set}.txt")
                        ran.setdefault(package_set, name)
                    copies = " ".join(steps(name, "cpu", "COPY") + steps(name, "cuda", "COPY"))
                    c.check("scripts/install_deps.sh" in copies and "scripts/packages/" in copies,
                            f"stage {name}: runs install_deps.sh without copying scripts/install_deps.sh and scripts/packages/")
                if re.search(r"(^|\s)scripts/build\.sh\b", args):
                    ran.setdefault("build.sh", name)
            elif word in ("COPY", "ADD") and "--from=" not in args:
                for source in [a for a in shlex.split(args) if not a.startswith("--")][:-1]:
                    if source == ".":
                        continue
                    c.check(os.path.exists(lib.path(source)),
                            f"stage {name}: COPY {source}: not in the repository (the build would fail)")
                    c.check(not lib.dockerignored(source, patterns),
                            f"stage {name}: COPY {source}: excluded by .dockerignore")
    c.check(ran.get("build.sh") == "build", "scripts/build.sh must run in the stage named build")
    for variant in ("cpu", "cuda"):
        c.check("build" in ran and ran["build"] in lineage("build", variant),
                f"VARIANT={variant}: the build stage does not run scripts/install_deps.sh build")

    # ---- What the image ships, for either variant: scripts/stage_runtime.sh's
    # stage (its executables and their libraries; deploy_runtime_closure runs
    # it alone with glibc), copied from the build stage.
    build_runs = " ".join(steps("build", "cpu", "RUN"))
    staged = re.search(r"scripts/stage_runtime\.sh\s+build/bin\s+(\S+)", build_runs)
    c.check(staged, "the build stage must run scripts/stage_runtime.sh build/bin <stage dir> after scripts/build.sh")
    executables = set()
    for cmake in lib.cmake_files():
        executables.update(re.findall(r"add_executable\(\s*(persona-[a-z]+)", lib.read(cmake)))
    stage_script = lib.read(os.path.join("scripts", "stage_runtime.sh"))
    listed = re.search(r"^executables=\(([^)]*)\)", stage_script, re.MULTILINE)
    shipped = listed.group(1).split() if listed else []
    for binary in ("persona-server", "persona-client"):
        c.check(binary in shipped, f"scripts/stage_runtime.sh does not stage {binary}")
    for binary in shipped:
        c.check(binary in executables, f"scripts/stage_runtime.sh stages {binary}: no add_executable({binary})")
    for variant in ("cpu", "cuda"):
        v = f"VARIANT={variant}"
        c.check(not any(w == "RUN" and "install_deps.sh" in a for s in lineage("runtime", variant)
                        for w, a in stages[s]["steps"]),
                f"{v}: the runtime stage installs packages; it takes the staged libraries instead")
        copied = [shlex.split(a) for a in steps("runtime", variant, "COPY") if "--from=build" in a]
        destination = next((args[-1].rstrip("/") for args in copied
                            if staged and any(a.rstrip("/").endswith(staged.group(1).rstrip("/")) for a in args[:-1])),
                           None)
        for args in copied:
            c.check(staged and all(a.rstrip("/").endswith(staged.group(1).rstrip("/")) for a in args[:-1]
                                   if not a.startswith("--")),
                    f"{v}: COPY {' '.join(args)}: the runtime stage takes only the stage from the build stage")
        if c.check(destination, f"{v}: the runtime stage does not copy the build stage's {staged and staged.group(1)}"):
            env = " ".join(steps("runtime", variant, "ENV"))
            c.check(re.search(rf"\bLD_LIBRARY_PATH={re.escape(destination)}/lib\b", env),
                    f"{v}: ENV LD_LIBRARY_PATH={destination}/lib missing")
            c.check(re.search(rf"\bPATH={re.escape(destination)}/bin\b", env), f"{v}: ENV PATH={destination}/bin missing")
        c.check(any("models/default" in a for a in steps("runtime", variant, "COPY")),
                f"{v}: the runtime stage does not copy models/default")
        c.check(re.search(r"\bOMP_WAIT_POLICY=PASSIVE\b", " ".join(steps("runtime", variant, "ENV"))),
                f"{v}: ENV OMP_WAIT_POLICY=PASSIVE missing")
        user = steps("runtime", variant, "USER")
        c.check(user and re.fullmatch(r"[1-9]\d*(:\d+)?", user[-1]), f"{v}: USER must be a numeric non-root UID (runAsNonRoot)")
        exposed = {p.split("/")[0] for a in steps("runtime", variant, "EXPOSE") for p in a.split()}
        c.check({"50051", "9464"} <= exposed, f"{v}: EXPOSE must list 50051 and 9464, has {sorted(exposed)}")
        entry = [json.loads(a) for a in steps("runtime", variant, "ENTRYPOINT")]
        c.check(entry and entry[-1][0] == "persona-server", f"{v}: ENTRYPOINT must run persona-server (exec form)")
        cmd = [json.loads(a) for a in steps("runtime", variant, "CMD")]
        flags = lib.parse_flag_lines(cmd[-1]) if cmd else {}
        c.check(flags.get("port") in exposed and flags.get("metrics_port") in exposed,
                f"{v}: CMD ports {flags} must be the EXPOSEd ones")
        health = steps("runtime", variant, "HEALTHCHECK")
        c.check(health and "persona-client" in health[-1] and '"health"' in health[-1]
                and f":{flags.get('port')}" in health[-1],
                f"{v}: HEALTHCHECK must run persona-client health on the port CMD sets")

    # ---- Every package list names packages Debian 12 has.
    lists = sorted(f[:-4] for f in os.listdir(lib.path("scripts", "packages")) if f.endswith(".txt"))
    packages = sorted({p for name in lists for p in lib.package_list(name)})
    policy = subprocess.run(["apt-cache", "policy", *packages], capture_output=True, text=True, check=True).stdout
    candidates = dict(re.findall(r"^(\S+):\n(?:.*\n)*?\s+Candidate: (\S+)", policy, re.MULTILINE))
    if not any(v != "(none)" for v in candidates.values()):
        c.fail("apt-cache knows none of the packages: the apt lists are empty (run apt-get update)")
    else:
        for package in packages:
            c.check(candidates.get(package, "(none)") != "(none)",
                    f"package {package} (scripts/packages/) has no candidate in apt-cache policy")

    return c.finish()


# ----------------------------------------------------------------- Kubernetes

def sleep_seconds(command):
    for n, word in enumerate(command):
        if word.endswith("sleep") and n + 1 < len(command):
            return float(command[n + 1])
        m = re.search(r"\bsleep\s+(\d+(?:\.\d+)?)\s*$", word)
        if m:
            return float(m.group(1))
    raise ValueError(f"no sleep in preStop {command}")


def check_generic(c, where, docs):
    for d in docs:
        ident = f"{where}: {d.get('kind')}/{d.get('metadata', {}).get('name')}"
        c.check(d.get("apiVersion") and d.get("kind") and d.get("metadata", {}).get("name"),
                f"{ident}: apiVersion, kind and metadata.name are required")
        if d.get("kind") not in lib.CLUSTER_SCOPED:
            c.check(d.get("metadata", {}).get("namespace"), f"{ident}: no namespace after rendering")
    namespaces = {d["metadata"].get("namespace") for d in docs if d["kind"] not in lib.CLUSTER_SCOPED}
    return namespaces


def server_deployment(c, where, docs, known_flags, docker_uid):
    deployments = lib.find(docs, "Deployment", "persona-server")
    if not c.check(len(deployments) == 1, f"{where}: one Deployment persona-server expected"):
        return None
    dep = deployments[0]
    spec = lib.pod_spec(dep)
    container = next(x for x in spec["containers"] if x["name"] == "persona-server")
    ports = {p["name"]: p["containerPort"] for p in container.get("ports", [])}
    env = {e["name"]: e for e in container.get("env", [])}

    for name in ("startupProbe", "livenessProbe", "readinessProbe"):
        probe = container.get(name) or {}
        grpc = probe.get("grpc")
        if c.check(grpc, f"{where}: {name} must be a native grpc probe"):
            c.check(isinstance(grpc.get("port"), int) and grpc["port"] in ports.values(),
                    f"{where}: {name} port {grpc.get('port')} is not a containerPort (grpc probes take numbers)")
            c.check(grpc["port"] == ports.get("grpc"), f"{where}: {name} must probe the grpc port")
    readiness = (container.get("readinessProbe") or {}).get("grpc", {})
    c.check(readiness.get("service") == READINESS_SERVICE,
            f"{where}: readiness must ask service {READINESS_SERVICE}")
    for name in ("livenessProbe", "startupProbe"):
        c.check((container.get(name) or {}).get("grpc", {}).get("service", "") == "",
                f"{where}: {name} must ask the \"\" (liveness) service: readiness flips at the session limit")

    args = lib.parse_flag_lines(container.get("args", []))
    effective = {}
    mounts = {m["mountPath"]: m["name"] for m in container.get("volumeMounts", [])}
    volumes = {v["name"]: v for v in spec.get("volumes", [])}
    for flagfile in args.get("flagfile", "").split(","):
        directory, key = os.path.split(flagfile)
        volume = volumes.get(mounts.get(directory), {})
        maps = lib.find(docs, "ConfigMap", volume.get("configMap", {}).get("name"))
        if c.check(maps and key in maps[0].get("data", {}),
                   f"{where}: --flagfile {flagfile} is not a key of a ConfigMap mounted at {directory}"):
            from_file = lib.parse_flag_lines(maps[0]["data"][key])
            c.check(not set(from_file) & (set(args) | set(effective)),
                    f"{where}: {key} sets flags set elsewhere too: {sorted(set(from_file) & (set(args) | set(effective)))}")
            effective.update(from_file)
    effective.update({k: v for k, v in args.items() if k != "flagfile"})
    unknown = set(effective) - known_flags - lib.ABSL_BUILTIN_FLAGS
    c.check(not unknown, f"{where}: flags persona-server does not define (it would exit): {sorted(unknown)}")
    c.check(effective.get("port") == str(ports.get("grpc")), f"{where}: --port must be the grpc containerPort")
    c.check(effective.get("metrics_port") == str(ports.get("metrics")),
            f"{where}: --metrics_port must be the metrics containerPort")
    for arg in container.get("args", []):
        for var in re.findall(r"\$\((\w+)\)", arg):
            c.check(var in env, f"{where}: args use $({var}) but env does not define it")
    c.check(env.get("OMP_WAIT_POLICY", {}).get("value") == "PASSIVE", f"{where}: env OMP_WAIT_POLICY=PASSIVE missing")
    threads = env.get("PERSONA_THREADS", {}).get("valueFrom", {}).get("resourceFieldRef", {})
    if threads:
        c.check(container.get("resources", {}).get("requests", {}).get(threads.get("resource", "").split(".")[-1]),
                f"{where}: PERSONA_THREADS follows {threads.get('resource')}, which is not set")

    pre_stop = sleep_seconds(container.get("lifecycle", {}).get("preStop", {}).get("exec", {}).get("command", []))
    drain = float(effective.get("drain_deadline_seconds", SERVER_DEFAULTS["drain_deadline_seconds"]))
    linger = float(effective.get("metrics_linger_seconds", SERVER_DEFAULTS["metrics_linger_seconds"]))
    grace = spec.get("terminationGracePeriodSeconds", 30)
    c.check(grace >= pre_stop + drain + linger + 10,
            f"{where}: terminationGracePeriodSeconds {grace} < preStop {pre_stop:g} + drain deadline {drain:g}"
            f" + metrics linger {linger:g} + 10 s to exit")
    security = spec.get("securityContext", {})
    c.check(security.get("runAsNonRoot") is True, f"{where}: runAsNonRoot must be true")
    c.check(security.get("runAsUser") == docker_uid, f"{where}: runAsUser must be the image's USER {docker_uid}")
    strategy = dep["spec"].get("strategy", {}).get("rollingUpdate", {})
    c.check(strategy.get("maxUnavailable") in (0, "0", "0%"),
            f"{where}: rollingUpdate.maxUnavailable must be 0 (no capacity dip while old pods drain)")
    c.check("replicas" not in dep["spec"], f"{where}: Deployment replicas must be unset (the HPA owns them)")
    return {"deployment": dep, "container": container, "ports": ports, "flags": effective, "drain": drain,
            "grace": grace, "pre_stop": pre_stop, "pod_labels": dep["spec"]["template"]["metadata"]["labels"]}


def resolve_port(target, ports):
    return ports.get(target) if isinstance(target, str) else target


def check_services(c, where, docs, server):
    ports, labels = server["ports"], server["pod_labels"]
    services = [s for s in lib.find(docs, "Service") if lib.labels_match(s["spec"].get("selector"), labels)]
    for service in services:
        for p in service["spec"]["ports"]:
            c.check(resolve_port(p.get("targetPort", p["port"]), ports) in ports.values(),
                    f"{where}: Service {service['metadata']['name']} port {p['name']} targets no containerPort")
    grpc = [s for s in services
            if any(resolve_port(p.get("targetPort", p["port"]), ports) == ports.get("grpc") for p in s["spec"]["ports"])]
    headless = [s for s in grpc if s["spec"].get("clusterIP") == "None"]
    c.check(headless, f"{where}: the gRPC port needs a headless Service (clusterIP: None) for per-stream balancing")
    c.check(all(not s["spec"].get("publishNotReadyAddresses") for s in grpc),
            f"{where}: the gRPC Service must not publish not-ready pods (full or draining pods take no streams)")

    monitors = lib.find(docs, "ServiceMonitor")
    c.check(len(monitors) == 1, f"{where}: one ServiceMonitor expected")
    for monitor in monitors:
        selected = [s for s in lib.find(docs, "Service")
                    if lib.labels_match(monitor["spec"]["selector"].get("matchLabels"), s["metadata"].get("labels", {}))]
        if not c.check(len(selected) == 1, f"{where}: ServiceMonitor must select exactly one Service, selects {len(selected)}"):
            continue
        service = selected[0]
        names = {p["name"] for p in service["spec"]["ports"]}
        for endpoint in monitor["spec"]["endpoints"]:
            c.check(endpoint.get("port") in names, f"{where}: ServiceMonitor port {endpoint.get('port')} not on {service['metadata']['name']}")
            target = next((p for p in service["spec"]["ports"] if p["name"] == endpoint.get("port")), {})
            c.check(resolve_port(target.get("targetPort"), ports) == ports.get("metrics"),
                    f"{where}: ServiceMonitor must scrape the metrics containerPort")
        c.check(service["spec"].get("publishNotReadyAddresses") is True,
                f"{where}: the scraped Service must publish not-ready pods, or draining pods go unscraped")
        job = service["metadata"].get("labels", {}).get(monitor["spec"].get("jobLabel", ""), service["metadata"]["name"])
        c.check(job == JOB, f"{where}: the ServiceMonitor's job label would be {job}; rules and dashboard expect {JOB}")
    return headless[0] if headless else None


def check_autoscaling(c, where, docs, server, metrics):
    hpas = lib.find(docs, "HorizontalPodAutoscaler")
    if not c.check(len(hpas) == 1, f"{where}: one HorizontalPodAutoscaler expected"):
        return None
    hpa = hpas[0]["spec"]
    target = hpa["scaleTargetRef"]
    c.check(target["kind"] == "Deployment" and target["name"] == server["deployment"]["metadata"]["name"],
            f"{where}: HPA must scale the persona-server Deployment")
    c.check(hpa.get("minReplicas", 1) >= 2, f"{where}: HPA minReplicas must be >= 2 (PDB maxUnavailable 1)")
    adapter = yaml.safe_load(lib.read("deploy", "k8s", "prometheus-adapter", "values.yaml"))
    exposed = {r["name"]["as"] for r in adapter["rules"]["custom"]}
    max_sessions = int(server["flags"].get("max_sessions", SERVER_DEFAULTS["max_sessions"]))
    for metric in hpa["metrics"]:
        c.check(metric["type"] == "Pods", f"{where}: HPA metric type {metric['type']}: expected Pods")
        name = metric.get("pods", {}).get("metric", {}).get("name")
        c.check(name in metrics, f"{where}: HPA metric {name} is not in docs/metrics.md")
        c.check(name in exposed, f"{where}: HPA metric {name} has no prometheus-adapter rule")
        value = float(str(metric["pods"]["target"].get("averageValue", "0")))
        c.check(0 < value < max_sessions,
                f"{where}: HPA target {value:g} sessions must be below --max_sessions={max_sessions}")
    for pdb in lib.find(docs, "PodDisruptionBudget"):
        c.check(lib.labels_match(pdb["spec"]["selector"]["matchLabels"], server["pod_labels"]),
                f"{where}: PodDisruptionBudget selects no persona-server pod")
    c.check(lib.find(docs, "PodDisruptionBudget"), f"{where}: PodDisruptionBudget missing")
    return hpa


def check_drain_alert(c, where, server):
    alert = next((r for r in lib.rules() if r.get("alert") == "PersonaDrainTooLong"), None)
    if not c.check(alert, "alerts: PersonaDrainTooLong missing"):
        return
    wait = lib.parse_duration(alert["for"])
    c.check(wait > server["drain"], f"{where}: PersonaDrainTooLong `for` {wait:g}s must exceed the drain deadline {server['drain']:g}s")
    c.check(server["pre_stop"] + wait < server["grace"],
            f"{where}: PersonaDrainTooLong `for` {wait:g}s + preStop must end before the SIGKILL at {server['grace']}s")


def check_variant(c, where, server, variant):
    resources = server["container"].get("resources", {})
    gpus = resources.get("limits", {}).get("nvidia.com/gpu")
    device = server["flags"].get("device", "cpu")
    if variant == "gpu":
        c.check(str(gpus) == "1", f"{where}: the GPU pod must limit nvidia.com/gpu: 1")
        c.check(device.startswith("cuda"), f"{where}: --device must be cuda:N on the GPU variant")
        c.check(server["container"]["image"].endswith("cuda"), f"{where}: the GPU variant needs the CUDA image")
        spec = lib.pod_spec(server["deployment"])
        c.check(spec.get("tolerations") and spec.get("nodeSelector"), f"{where}: GPU pods need a nodeSelector and tolerations")
    else:
        c.check(gpus is None, f"{where}: the CPU variant must not ask for GPUs")
        c.check(device == "cpu", f"{where}: --device must be cpu on the CPU variant")


def check_envoy(c, docs, variant, overlay):
    where = f"envoy (with overlays/{variant})"
    server, service, hpa = overlay
    deployments = lib.find(docs, "Deployment", "persona-envoy")
    if not c.check(deployments, f"{where}: Deployment persona-envoy missing"):
        return
    spec = lib.pod_spec(deployments[0])
    container = spec["containers"][0]
    args = container.get("args", [])
    config_path = args[args.index("--config-path") + 1]
    mounts = {m["mountPath"]: m["name"] for m in container.get("volumeMounts", [])}
    volumes = {v["name"]: v for v in spec.get("volumes", [])}
    volume = volumes.get(mounts.get(os.path.dirname(config_path)), {})
    maps = lib.find(docs, "ConfigMap", volume.get("configMap", {}).get("name"))
    if not c.check(maps and os.path.basename(config_path) in maps[0]["data"], f"{where}: {config_path} is not mounted"):
        return
    config = yaml.safe_load(maps[0]["data"][os.path.basename(config_path)])
    ports = {p["name"]: p["containerPort"] for p in container["ports"]}
    listener_ports = {l["address"]["socket_address"]["port_value"] for l in config["static_resources"]["listeners"]}
    c.check(set(ports.values()) <= listener_ports, f"{where}: containerPorts {ports} without a listener")
    for probe in ("readinessProbe", "livenessProbe"):
        action = container.get(probe, {})
        port = (action.get("httpGet") or action.get("tcpSocket") or {}).get("port")
        c.check(resolve_port(port, ports) in ports.values(), f"{where}: {probe} port {port} is not a containerPort")
    drain = float(args[args.index("--drain-time-s") + 1])
    pre_stop = sleep_seconds(container["lifecycle"]["preStop"]["exec"]["command"])
    grace = spec.get("terminationGracePeriodSeconds", 30)
    c.check(pre_stop >= drain and grace >= pre_stop + 10,
            f"{where}: preStop must wait out --drain-time-s {drain:g} and end before the grace period {grace}")

    flags = server["flags"]
    idle = float(flags.get("idle_timeout_seconds", SERVER_DEFAULTS["idle_timeout_seconds"]))
    longest = float(flags.get("max_stream_audio_seconds", SERVER_DEFAULTS["max_stream_audio_seconds"]))
    clusters = {cl["name"]: cl for cl in config["static_resources"]["clusters"]}
    upstream = clusters.get("persona_server", {})
    for listener in config["static_resources"]["listeners"]:
        for chain in listener["filter_chains"]:
            for f in chain["filters"]:
                hcm = f.get("typed_config", {})
                routes = [r for vh in hcm.get("route_config", {}).get("virtual_hosts", []) for r in vh["routes"]]
                routes = [r for r in routes if r.get("route", {}).get("cluster") == "persona_server"]
                if not routes:
                    continue
                stream_idle = lib.parse_duration(hcm.get("stream_idle_timeout", "5m"))
                c.check(stream_idle > idle, f"{where}: stream_idle_timeout {stream_idle:g}s must exceed the server's "
                        f"--idle_timeout_seconds {idle:g} (the server's status should end idle streams)")
                for route in routes:
                    action = route["route"]
                    c.check(action.get("timeout") == "0s", f"{where}: route timeout must be 0s (the 15 s default cuts streams)")
                    longest_stream = lib.parse_duration(action.get("max_stream_duration", {}).get("max_stream_duration", "0s"))
                    c.check(longest_stream > longest, f"{where}: max_stream_duration {longest_stream:g}s must exceed "
                            f"--max_stream_audio_seconds {longest:g}")
    c.check(upstream.get("lb_policy") == "LEAST_REQUEST", f"{where}: per-stream balancing needs lb_policy LEAST_REQUEST")
    options = upstream.get("typed_extension_protocol_options", {}).get("envoy.extensions.upstreams.http.v3.HttpProtocolOptions", {})
    c.check("http2_protocol_options" in options.get("explicit_http_config", {}), f"{where}: upstream must be HTTP/2 (gRPC)")
    checks = [h.get("grpc_health_check", {}).get("service_name") for h in upstream.get("health_checks", [])]
    c.check(checks == [READINESS_SERVICE], f"{where}: health check must be grpc_health_check on {READINESS_SERVICE}")
    if service:
        address = upstream["load_assignment"]["endpoints"][0]["lb_endpoints"][0]["endpoint"]["address"]["socket_address"]
        expected = f"{service['metadata']['name']}.{service['metadata']['namespace']}.svc.cluster.local"
        c.check(address["address"] == expected, f"{where}: upstream address {address['address']} != headless Service {expected}")
        grpc_port = next(p["port"] for p in service["spec"]["ports"]
                         if resolve_port(p.get("targetPort"), server["ports"]) == server["ports"]["grpc"])
        c.check(address["port_value"] == grpc_port, f"{where}: upstream port must be the Service's gRPC port")
    if hpa:
        sessions = hpa["maxReplicas"] * int(flags.get("max_sessions", SERVER_DEFAULTS["max_sessions"]))
        limit = upstream.get("circuit_breakers", {}).get("thresholds", [{}])[0].get("max_requests", 1024)
        c.check(limit >= sessions, f"{where}: circuit breaker max_requests {limit} < the fleet's {sessions} sessions")
    if service:
        c.check({d["metadata"]["namespace"] for d in docs} == {service["metadata"]["namespace"]},
                f"{where}: must deploy into the server's namespace")


def check_k8s(use_kustomize):
    c = Checker("k8s-kustomize" if use_kustomize else "k8s")
    if use_kustomize and not lib.kustomize_command():
        print("neither kustomize nor kubectl is installed; the built-in renderer's checks (deploy_k8s) still run")
        return 77
    render = lib.render_kustomize if use_kustomize else lib.render_builtin
    k8s = lib.path("deploy", "k8s")
    for directory, _, files in os.walk(lib.path("deploy")):
        if "kustomization.yaml" in files:
            _, refs = lib.kustomization_file_refs(directory)
            for ref in refs:
                c.check(os.path.exists(os.path.join(directory, ref)),
                        f"{os.path.relpath(directory, lib.ROOT)}/kustomization.yaml names {ref}, which does not exist")
    if c.failures:
        return c.finish()
    known_flags = lib.server_flags()
    metrics = lib.documented_metrics()
    user = [a for w, a in lib.dockerfile_instructions(lib.read("Dockerfile")) if w == "USER"]
    docker_uid = int(user[-1].split(":")[0]) if user else None
    overlays = {}
    for variant in ("cpu", "gpu"):
        where = f"overlays/{variant}"
        docs = render(os.path.join(k8s, "overlays", variant))
        namespaces = check_generic(c, where, docs)
        c.check(namespaces <= {d["metadata"]["name"] for d in lib.find(docs, "Namespace")},
                f"{where}: namespaces {namespaces} are not created by the overlay")
        server = server_deployment(c, where, docs, known_flags, docker_uid)
        if not server:
            continue
        service = check_services(c, where, docs, server)
        hpa = check_autoscaling(c, where, docs, server, metrics)
        check_drain_alert(c, where, server)
        check_variant(c, where, server, variant)
        overlays[variant] = (server, service, hpa)
    envoy = render(os.path.join(k8s, "envoy"))
    check_generic(c, "envoy", envoy)
    for variant in overlays:
        check_envoy(c, envoy, variant, overlays[variant])
    dashboards = render(lib.path("deploy", "grafana"))
    check_generic(c, "grafana", dashboards)
    c.check(any(d["kind"] == "ConfigMap" and d["metadata"].get("labels", {}).get("grafana_dashboard") == "1"
                and "persona-serve.json" in d.get("data", {}) for d in dashboards),
            "grafana: the dashboard ConfigMap needs the grafana_dashboard=1 label and persona-serve.json")
    return c.finish()


# -------------------------------------------------------------------- metrics

def check_metrics():
    c = Checker("metrics")
    metrics = lib.documented_metrics()
    c.check(len(metrics) >= 10, f"docs/metrics.md: only {len(metrics)} metrics parsed from its table")
    source_file = lib.path("server", "metrics.cc")
    source = lib.read("server", "metrics.cc") if os.path.isfile(source_file) else None
    c.check(source is not None, "server/metrics.cc does not exist: cannot check that the server exports the metrics")
    all_rules = lib.rules()
    recorded = {r["record"] for r in all_rules if "record" in r}
    used = set()

    def check_expr(where, expr, allow_recorded):
        for name in lib.promql_metric_names(expr):
            if ":" in name:
                c.check(allow_recorded and name in recorded, f"{where}: {name} is not a recording rule of deploy/prometheus/rules")
                continue
            if name in SCRAPE_SERIES:
                continue
            base = lib.base_metric(name, metrics)
            if c.check(base, f"{where}: {name} is not a metric of docs/metrics.md"
                       + (" (histogram suffix on a non-histogram?)" if name.endswith(lib.HISTOGRAM_SUFFIXES) else "")):
                used.add(base)
        for name, labels in lib.promql_selectors(expr):
            if ":" in name:
                # level:metric:operations, the level naming the labels kept
                # (job_profile: job and profile).
                allowed = {"job", "instance"} | set(name.split(":")[0].split("_"))
            elif name in SCRAPE_SERIES:
                allowed = TARGET_LABELS
            else:
                base = lib.base_metric(name, metrics)
                if not base:
                    continue
                allowed = metrics[base]["labels"] | TARGET_LABELS | ({"le"} if name.endswith("_bucket") else set())
            c.check(set(labels) <= allowed, f"{where}: {name} has no label(s) {sorted(set(labels) - allowed)}")

    for rule in all_rules:
        check_expr(f"{rule['_file']} {rule.get('record') or rule.get('alert')}", rule["expr"], True)
    for where, expr in lib.dashboard_exprs(lib.load_dashboard()):
        check_expr(f"dashboard {where}", expr, True)
    used.add("persona_sessions_active")  # The HPA's metric (deploy/k8s/base/hpa.yaml).
    if source is not None:
        for name in sorted(used):
            c.check(f'"{name}"' in source, f'server/metrics.cc does not define "{name}" (used by the rules or the dashboard)')
    print(f"metrics: rules and dashboard read {len(used)} of the {len(metrics)} documented metrics")
    return c.finish()


# ------------------------------------------------------------------ manifests

def check_manifests():
    c = Checker("manifests")
    count = 0
    known_flags = lib.server_flags() | lib.ABSL_BUILTIN_FLAGS
    for directory, _, files in os.walk(lib.path("deploy")):
        for f in sorted(files):
            file = os.path.join(directory, f)
            rel = os.path.relpath(file, lib.ROOT)
            try:
                if f.endswith((".yaml", ".yml")):
                    docs = lib.load_yaml_docs(file)
                    c.check(docs and all(isinstance(d, dict) for d in docs), f"{rel}: no YAML mapping documents")
                    count += len(docs)
                elif f.endswith(".json"):
                    with open(file, encoding="utf-8") as fh:
                        json.load(fh)
                    count += 1
                elif f.endswith(".flags"):
                    unknown = set(lib.parse_flag_lines(lib.read(rel))) - known_flags
                    c.check(not unknown, f"{rel}: flags persona-server does not define: {sorted(unknown)}")
                    count += 1
            except (yaml.YAMLError, json.JSONDecodeError, ValueError) as e:
                c.fail(f"{rel}: does not parse: {e}")
    c.check(count > 0, "deploy/: nothing parsed")
    dashboard = lib.load_dashboard()
    ids = []

    def walk(panels):
        for panel in panels:
            ids.append(panel.get("id"))
            c.check("gridPos" in panel, f"dashboard panel '{panel.get('title')}' has no gridPos")
            if panel.get("type") != "row":
                c.check(panel.get("datasource", {}).get("uid") == "${datasource}",
                        f"dashboard panel '{panel.get('title')}' must use the ${{datasource}} variable")
            walk(panel.get("panels", []))

    walk(dashboard["panels"])
    c.check(len(ids) == len(set(ids)), "dashboard: panel ids must be unique")
    c.check(dashboard.get("uid") and len(dashboard["uid"]) <= 40, "dashboard: needs a uid of at most 40 characters")
    types = {p["type"] for p in dashboard["panels"]}
    c.check("heatmap" in types, "dashboard: latency heatmaps missing")

    # The PrometheusRule objects carry the rule files unchanged.
    out = subprocess.run([lib.path("deploy", "prometheus", "prometheusrule.sh"), "persona"],
                         capture_output=True, text=True, check=True).stdout
    objects = [d for d in yaml.safe_load_all(out) if d]
    c.check(all(o["kind"] == "PrometheusRule" and o["metadata"]["namespace"] == "persona" for o in objects),
            "prometheusrule.sh: expected PrometheusRule objects in namespace persona")
    from_objects = [g for o in objects for g in o["spec"]["groups"]]
    from_files = [group for _, group in lib.rule_groups()]
    c.check(from_objects == from_files, "prometheusrule.sh: the objects' groups differ from rules/*.yml")
    print(f"manifests: {count} documents parsed")
    return c.finish()


# ----------------------------------------------------------------------- docs

def check_docs():
    c = Checker("docs")
    docs = lib.read("docs", "operations.md")
    for flag in sorted(lib.server_flags() | {"log_level"}):
        c.check(f"--{flag}" in docs, f"docs/operations.md does not document --{flag} (defined in server/)")
    for rule in lib.rules():
        if "alert" in rule:
            c.check(rule["alert"] in docs, f"docs/operations.md has no runbook entry for alert {rule['alert']}")
    return c.finish()


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("check", choices=["dockerfile", "k8s", "metrics", "manifests", "docs"])
    parser.add_argument("--kustomize", action="store_true", help="render with the real kustomize/kubectl")
    options = parser.parse_args()
    return {"dockerfile": check_dockerfile, "k8s": lambda: check_k8s(options.kustomize),
            "metrics": check_metrics, "manifests": check_manifests, "docs": check_docs}[options.check]()


if __name__ == "__main__":
    lib.main_guard(main)
