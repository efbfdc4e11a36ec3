"""Shared readers for the deployment checks (tests/deploy/).

Parses what the checks compare: docs/metrics.md's metric table, the server's
flag definitions, Dockerfile instructions, absl flag files, PromQL metric
names and Kubernetes manifests (with a small Kustomize subset, so the checks
run where kubectl is not installed). The YAML readers need PyYAML (Debian's
python3-yaml); the rest is standard library, for prometheus_scrape_test.py.
"""

import copy
import fnmatch
import json
import os
import re
import shutil
import subprocess
import sys

try:
    import yaml
except ImportError:  # Only the YAML readers need it.
    yaml = None

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


def path(*parts):
    return os.path.join(ROOT, *parts)


def read(*parts):
    with open(path(*parts), encoding="utf-8") as f:
        return f.read()


class Checker:
    """Collects failures so that one run reports all of them."""

    def __init__(self, name):
        self.name = name
        self.failures = []
        self.passed = 0

    def check(self, ok, message):
        if ok:
            self.passed += 1
        else:
            self.failures.append(message)
        return ok

    def fail(self, message):
        self.failures.append(message)

    def finish(self):
        for message in self.failures:
            print(f"FAIL [{self.name}] {message}")
        print(f"{self.name}: {self.passed} checks passed, {len(self.failures)} failed")
        return 1 if self.failures else 0


# --------------------------------------------------------------- metrics docs

def documented_metrics():
    """docs/metrics.md's table: {name: {"type": str, "labels": set}}."""
    metrics = {}
    for line in read("docs", "metrics.md").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3:
            continue
        name = re.fullmatch(r"`([a-z_:][a-z0-9_:]*)`", cells[0])
        if not name:
            continue
        labels = set()
        for part in cells[2].split(";"):
            if "=" in part:
                labels.update(re.findall(r"`(\w+)`\s*=", part))
            else:
                labels.update(re.findall(r"`(\w+)`", part))
        metrics[name.group(1)] = {"type": cells[1].split()[0], "labels": labels}
    return metrics


HISTOGRAM_SUFFIXES = ("_bucket", "_sum", "_count")


def base_metric(name, metrics):
    """The documented metric a series name belongs to (histogram suffixes)."""
    if name in metrics:
        return name
    for suffix in HISTOGRAM_SUFFIXES:
        if name.endswith(suffix) and metrics.get(name[: -len(suffix)], {}).get("type") == "histogram":
            return name[: -len(suffix)]
    return None


# ------------------------------------------------------------------- PromQL

_KEYWORDS = {"by", "without", "on", "ignoring", "group_left", "group_right", "bool",
             "and", "or", "unless", "offset", "inf", "nan"}


def _strip_strings(expr):
    return re.sub(r'"(?:[^"\\]|\\.)*"|\'(?:[^\'\\]|\\.)*\'', '""', expr)


def promql_selectors(expr):
    """(metric name, [label names]) for every `name{...}` selector."""
    out = []
    for m in re.finditer(r"([A-Za-z_:][A-Za-z0-9_:]*)\s*\{([^}]*)\}", expr):
        labels = re.findall(r"([A-Za-z_][A-Za-z0-9_]*)\s*(?:=~|!~|!=|=)", _strip_strings(m.group(2)))
        out.append((m.group(1), labels))
    return out


def promql_metric_names(expr):
    """Metric names an expression reads (Grafana variables allowed)."""
    s = re.sub(r"label_values\(\s*([^,()]+?)\s*,[^)]*\)", r" \1 ", expr)
    s = _strip_strings(s)
    s = re.sub(r"\$\{[^}]*\}|\$\w+", " ", s)
    s = re.sub(r"\[[^\]]*\]", " ", s)
    s = re.sub(r"\{[^}]*\}", " ", s)
    s = re.sub(r"\b(by|without|on|ignoring|group_left|group_right)\s*\([^)]*\)", " ", s)
    s = re.sub(r"(?<![A-Za-z0-9_:])\d+(\.\d+)?([eE][-+]?\d+)?([smhdwy]|ms)?\b", " ", s)
    names = []
    for m in re.finditer(r"[A-Za-z_:][A-Za-z0-9_:]*", s):
        if s[m.end():].lstrip().startswith("(") or m.group(0).lower() in _KEYWORDS:
            continue
        names.append(m.group(0))
    return names


def rule_files():
    return sorted(os.path.join(path("deploy", "prometheus", "rules"), f)
                  for f in os.listdir(path("deploy", "prometheus", "rules")) if f.endswith((".yml", ".yaml")))


def rule_groups():
    """(file, group) for every group of deploy/prometheus/rules/*.yml."""
    out = []
    for file in rule_files():
        with open(file, encoding="utf-8") as f:
            out += [(os.path.relpath(file, ROOT), group) for group in yaml.safe_load(f)["groups"]]
    return out


def rules():
    """Every rule of deploy/prometheus/rules/*.yml, with its file."""
    return [dict(rule, _file=file) for file, group in rule_groups() for rule in group["rules"]]


def dashboard_exprs(dashboard):
    """(where, expr) for every query of a Grafana dashboard, panels and variables."""
    out = []

    def walk(panels):
        for panel in panels:
            for target in panel.get("targets", []):
                if target.get("expr"):
                    out.append((f"panel '{panel.get('title')}' {target.get('refId')}", target["expr"]))
            walk(panel.get("panels", []))

    walk(dashboard.get("panels", []))
    for var in dashboard.get("templating", {}).get("list", []):
        query = var.get("query")
        if isinstance(query, dict):
            query = query.get("query")
        if var.get("type") == "query" and query:
            out.append((f"variable '{var['name']}'", query))
    return out


def load_dashboard():
    with open(path("deploy", "grafana", "persona-serve.json"), encoding="utf-8") as f:
        return json.load(f)


def parse_duration(text):
    """Prometheus duration ("1h30m", "555s") in seconds."""
    units = {"ms": 0.001, "s": 1, "m": 60, "h": 3600, "d": 86400, "w": 604800, "y": 31536000}
    parts = re.findall(r"(\d+)(ms|s|m|h|d|w|y)", str(text))
    if not parts or "".join(a + b for a, b in parts) != str(text):
        raise ValueError(f"bad duration {text!r}")
    return sum(int(n) * units[u] for n, u in parts)


# -------------------------------------------------------------- server flags

def server_flags():
    """Names of the flags persona-server defines (server/*.cc ABSL_FLAGs)."""
    names = set()
    for f in os.listdir(path("server")):
        if f.endswith(".cc"):
            names.update(re.findall(r"ABSL_FLAG\(\s*[^,]+,\s*(\w+)\s*,", read("server", f)))
    return names


# absl's own flags, accepted by every absl binary.
ABSL_BUILTIN_FLAGS = {"flagfile", "fromenv", "tryfromenv", "undefok"}


def parse_flag_lines(text):
    """{name: value} of an absl flag file (or a list of --name=value args)."""
    flags = {}
    for line in text.splitlines() if isinstance(text, str) else text:
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        m = re.fullmatch(r"--([A-Za-z0-9_]+)(?:=(.*))?", line)
        if not m:
            raise ValueError(f"not a flag line: {line!r}")
        flags[m.group(1)] = m.group(2) if m.group(2) is not None else "true"
    return flags


# ---------------------------------------------------------------- Dockerfile

def dockerfile_instructions(text):
    """[(INSTRUCTION, arguments)] with continuations joined, comments dropped."""
    out, current = [], ""
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("#") or (not stripped and not current):
            continue
        if stripped.endswith("\\"):
            current += stripped[:-1] + " "
            continue
        current += stripped
        if current.strip():
            word, _, rest = current.strip().partition(" ")
            out.append((word.upper(), rest.strip()))
        current = ""
    return out


def dockerignore_patterns():
    patterns = []
    for line in read(".dockerignore").splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            patterns.append(line)
    return patterns


def dockerignored(rel, patterns):
    """Whether a context path is excluded (Docker's rules, negation included)."""
    parts = rel.strip("/").split("/")
    excluded = False
    for pattern in patterns:
        negate = pattern.startswith("!")
        p = pattern.lstrip("!").strip("/")
        p = p[3:] if p.startswith("**/") else p
        candidates = ["/".join(parts[:i]) for i in range(1, len(parts) + 1)]
        if pattern.lstrip("!").startswith("**/"):
            candidates += ["/".join(parts[i:j]) for i in range(len(parts)) for j in range(i + 1, len(parts) + 1)]
        if any(fnmatch.fnmatchcase(c, p) for c in candidates):
            excluded = not negate
    return excluded


def cmake_files():
    """The project's CMakeLists.txt files (build trees left out)."""
    out = []
    for directory, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if not d.startswith((".", "build"))]
        if "CMakeLists.txt" in files:
            out.append(os.path.relpath(os.path.join(directory, "CMakeLists.txt"), ROOT))
    return out


def package_list(name):
    packages = []
    for line in read("scripts", "packages", f"{name}.txt").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            packages.append(line)
    return packages


# ------------------------------------------------------ Kubernetes/Kustomize

def load_yaml_docs(file):
    with open(file, encoding="utf-8") as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


def _merge(base, patch):
    """Strategic-merge subset: maps merge, lists of named maps merge by name,
    other lists are replaced (what Kubernetes does for lists without a merge
    key, e.g. HPA metrics and tolerations)."""
    if isinstance(base, dict) and isinstance(patch, dict):
        out = dict(base)
        for key, value in patch.items():
            out[key] = _merge(base[key], value) if key in base else copy.deepcopy(value)
        return out
    if (isinstance(base, list) and isinstance(patch, list) and base and patch
            and all(isinstance(i, dict) and "name" in i for i in base + patch)):
        out = [copy.deepcopy(i) for i in base]
        for item in patch:
            for n, existing in enumerate(out):
                if existing["name"] == item["name"]:
                    out[n] = _merge(existing, item)
                    break
            else:
                out.append(copy.deepcopy(item))
        return out
    return copy.deepcopy(patch)


CLUSTER_SCOPED = {"Namespace", "ClusterRole", "ClusterRoleBinding", "CustomResourceDefinition",
                  "PriorityClass", "StorageClass", "APIService"}


def kustomization_file_refs(directory):
    """Every file or directory a kustomization.yaml names, relative to it."""
    with open(os.path.join(directory, "kustomization.yaml"), encoding="utf-8") as f:
        k = yaml.safe_load(f)
    refs = list(k.get("resources", [])) + list(k.get("components", []))
    refs += [p["path"] for p in k.get("patches", []) if "path" in p]
    refs += list(k.get("patchesStrategicMerge", []))
    for generator in k.get("configMapGenerator", []) + k.get("secretGenerator", []):
        refs += [f.split("=", 1)[-1] for f in generator.get("files", [])]
        refs += [f.split("=", 1)[-1] for f in generator.get("envs", [])]
    return k, refs


def render_builtin(directory):
    """Kustomize subset: resources, configMapGenerator (create/merge/replace),
    patches (strategic merge, by kind and name), images and namespace. No
    name-hash suffixes. Enough for deploy/; render_kustomize checks it."""
    k, _ = kustomization_file_refs(directory)
    docs = []
    for resource in k.get("resources", []):
        full = os.path.join(directory, resource)
        docs += render_builtin(full) if os.path.isdir(full) else load_yaml_docs(full)
    for generator in k.get("configMapGenerator", []):
        data = {}
        for f in generator.get("files", []):
            key, _, file = f.rpartition("=") if "=" in f else (os.path.basename(f), "", f)
            with open(os.path.join(directory, file), encoding="utf-8") as fh:
                data[key] = fh.read()
        for literal in generator.get("literals", []):
            key, _, value = literal.partition("=")
            data[key] = value
        behavior = generator.get("behavior", "create")
        existing = [d for d in docs if d["kind"] == "ConfigMap" and d["metadata"]["name"] == generator["name"]]
        if behavior == "create":
            labels = generator.get("options", {}).get("labels", {})
            docs.append({"apiVersion": "v1", "kind": "ConfigMap",
                         "metadata": {"name": generator["name"], **({"labels": labels} if labels else {})},
                         "data": data})
        elif existing:
            existing[0]["data"] = data if behavior == "replace" else {**existing[0].get("data", {}), **data}
        else:
            raise ValueError(f"{directory}: configMapGenerator {generator['name']} has nothing to {behavior}")
    patch_files = [p["path"] for p in k.get("patches", [])] + list(k.get("patchesStrategicMerge", []))
    for patch_file in patch_files:
        for patch in load_yaml_docs(os.path.join(directory, patch_file)):
            targets = [n for n, d in enumerate(docs)
                       if d["kind"] == patch["kind"] and d["metadata"]["name"] == patch["metadata"]["name"]]
            if not targets:
                raise ValueError(f"{directory}/{patch_file}: no {patch['kind']} {patch['metadata']['name']} to patch")
            docs[targets[0]] = _merge(docs[targets[0]], patch)
    for image in k.get("images", []):
        for container in (c for d in docs for c in pod_containers(d)):
            name, tag = split_image(container["image"])
            if name == image["name"]:
                container["image"] = f"{image.get('newName', name)}:{image.get('newTag', tag or 'latest')}"
    if "namespace" in k:
        for d in docs:
            if d["kind"] not in CLUSTER_SCOPED:
                d["metadata"]["namespace"] = k["namespace"]
    return docs


def split_image(image):
    """("registry:5000/name", "tag") of an image reference."""
    if ":" in image.rsplit("/", 1)[-1]:
        name, tag = image.rsplit(":", 1)
        return name, tag
    return image, ""


def kustomize_command():
    if shutil.which("kustomize"):
        return ["kustomize", "build"]
    if shutil.which("kubectl"):
        return ["kubectl", "kustomize"]
    return None


def render_kustomize(directory):
    """The real Kustomize (kustomize build, or kubectl kustomize)."""
    out = subprocess.run(kustomize_command() + [directory], check=True, capture_output=True, text=True).stdout
    return [d for d in yaml.safe_load_all(out) if d is not None]


def pod_spec(doc):
    if doc.get("kind") in ("Deployment", "StatefulSet", "DaemonSet", "ReplicaSet", "Job"):
        return doc.get("spec", {}).get("template", {}).get("spec", {})
    if doc.get("kind") == "Pod":
        return doc.get("spec", {})
    return None


def pod_containers(doc):
    spec = pod_spec(doc)
    return (spec.get("containers", []) + spec.get("initContainers", [])) if spec else []


def find(docs, kind, name=None):
    return [d for d in docs if d.get("kind") == kind and (name is None or d["metadata"]["name"] == name)]


def labels_match(selector, labels):
    return bool(selector) and all(labels.get(k) == v for k, v in selector.items())


def main_guard(function):
    """Runs a check function and exits with its status."""
    if yaml is None:
        print("FAIL: PyYAML is missing: install python3-yaml (scripts/install_deps.sh build test)")
        sys.exit(1)
    try:
        sys.exit(function())
    except (OSError, ValueError, KeyError, yaml.YAMLError, json.JSONDecodeError) as e:
        print(f"FAIL {type(e).__name__}: {e}")
        sys.exit(1)
