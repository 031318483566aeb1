#!/usr/bin/env python3
"""The deployment files, checked as far as this machine can (no container engine, no
Kubernetes, no Envoy here; deploy/README.md lists what stays unchecked):

- the container's build steps run as scripts: deploy/container/stage.sh lays the install
  out, runtime-packages.sh names the Debian packages the binaries load, and the staged
  server starts from the staged config and answers the image's health check;
- the Dockerfile has its two Debian 12 stages, a non-root user, the health check and the
  project's installer;
- the Kubernetes manifests, the Prometheus files and the Envoy config parse as YAML and
  carry the fields the design needs (readiness on /readyz, preStop, a headless Service,
  a PodDisruptionBudget, autoscaling on vton_sessions, WebSocket upgrades, no stream timeout).

  deploy_files_test.py BUILD_DIR WORK_DIR
"""
import json
import os
import shutil
import subprocess
import sys
import urllib.request

import yaml

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
DEPLOY = os.path.join(ROOT, "deploy")
sys.path.insert(0, os.path.join(ROOT, "loadtest"))
import vton_server  # noqa: E402


def load_all(path):
    with open(path) as f:
        return [d for d in yaml.safe_load_all(f) if d]


def check_manifests():
    docs = load_all(os.path.join(DEPLOY, "k8s", "vton-server.yaml"))
    kinds = {d["kind"]: d for d in docs}
    assert set(kinds) == {"Deployment", "Service", "PodDisruptionBudget", "HorizontalPodAutoscaler"}, kinds.keys()
    dep = kinds["Deployment"]
    pod = dep["spec"]["template"]["spec"]
    c = pod["containers"][0]
    assert c["readinessProbe"]["httpGet"]["path"] == "/readyz", c["readinessProbe"]
    assert c["livenessProbe"]["httpGet"]["path"] == "/healthz"
    assert "preStop" in c["lifecycle"], c["lifecycle"]
    assert pod["securityContext"]["runAsNonRoot"] is True and pod["securityContext"]["runAsUser"] != 0
    # Room for preStop's pause and the server's drain (deploy/vton-server.yaml drain-timeout-s).
    drain = yaml.safe_load(open(os.path.join(DEPLOY, "vton-server.yaml")))["drain-timeout-s"]
    pause = int(c["lifecycle"]["preStop"]["exec"]["command"][-1])
    assert pod["terminationGracePeriodSeconds"] >= pause + drain, (pod["terminationGracePeriodSeconds"], pause, drain)
    ports = {p["name"]: p["containerPort"] for p in c["ports"]}
    assert ports == {"grpc": 50051, "web": 8080, "metrics": 9464}, ports
    assert dep["spec"]["selector"]["matchLabels"] == dep["spec"]["template"]["metadata"]["labels"]
    svc = kinds["Service"]
    assert svc["spec"]["clusterIP"] == "None", "the Service must be headless (per-stream balancing)"
    assert svc["spec"]["selector"] == dep["spec"]["selector"]["matchLabels"]
    assert kinds["PodDisruptionBudget"]["spec"]["selector"] == dep["spec"]["selector"]
    hpa = kinds["HorizontalPodAutoscaler"]
    assert hpa["spec"]["scaleTargetRef"]["name"] == dep["metadata"]["name"]
    assert hpa["spec"]["metrics"][0]["pods"]["metric"]["name"] == "vton_sessions"
    assert hpa["spec"]["minReplicas"] >= 2
    scrape = load_all(os.path.join(DEPLOY, "k8s", "prometheus-scrape.yaml"))[0]["scrape_configs"][0]
    assert scrape["job_name"] == "vton-server" and scrape["kubernetes_sd_configs"][0]["role"] == "pod"
    assert {"pod", "namespace"} <= {r.get("target_label") for r in scrape["relabel_configs"]}
    adapter = load_all(os.path.join(DEPLOY, "k8s", "prometheus-adapter.yaml"))[0]["rules"][0]
    assert adapter["name"]["as"] == "vton_sessions"
    print(f"k8s: {', '.join(sorted(kinds))}, Prometheus scrape and adapter rules: ok")


def check_envoy():
    e = load_all(os.path.join(DEPLOY, "envoy", "envoy.yaml"))[0]["static_resources"]
    listeners = {l["name"]: l for l in e["listeners"]}
    clusters = {c["name"]: c for c in e["clusters"]}
    assert set(listeners) == {"grpc", "web"} and set(clusters) == {"vton_grpc", "vton_web"}
    hcm = lambda l: l["filter_chains"][0]["filters"][0]["typed_config"]
    grpc = hcm(listeners["grpc"])
    for route in grpc["route_config"]["virtual_hosts"][0]["routes"]:
        assert route["route"]["timeout"] == "0s", "a stream must have no route timeout"
        assert route["route"]["cluster"] in clusters
    assert "http2_protocol_options" in clusters["vton_grpc"]["typed_extension_protocol_options"][
        "envoy.extensions.upstreams.http.v3.HttpProtocolOptions"]["explicit_http_config"]
    web = hcm(listeners["web"])
    assert {"upgrade_type": "websocket"} in web["upgrade_configs"]
    for c in clusters.values():
        assert c["type"] == "STRICT_DNS" and c["health_checks"][0]["http_health_check"]["path"] == "/readyz"
    for l in listeners.values():
        assert l["filter_chains"][0]["transport_socket"]["name"] == "envoy.transport_sockets.tls"
    print("envoy: listeners grpc + web (TLS, websocket upgrade, no stream timeout), clusters STRICT_DNS with /readyz: ok")


def check_dockerfile():
    text = open(os.path.join(DEPLOY, "container", "Dockerfile")).read()
    steps = [l for l in text.splitlines() if l and not l.startswith("#") and not l.startswith(" ")]
    froms = [l for l in steps if l.startswith("FROM ")]
    assert froms == ["FROM debian:12 AS build", "FROM debian:12"], froms
    assert "RUN bash deploy/install-deps.sh" in text
    user = [l for l in steps if l.startswith("USER ")]
    assert user and not user[-1].split()[1].startswith(("0", "root")), user
    assert any(l.startswith("HEALTHCHECK ") and "/opt/vton/bin/healthcheck" in l for l in steps)
    for script in ("stage.sh", "runtime-packages.sh"):
        assert f"deploy/container/{script}" in text, script
    entry = [l for l in steps if l.startswith("ENTRYPOINT ")][0]
    assert json.loads(entry.split(" ", 1)[1])[:3] == ["/opt/vton/bin/vton-server", "--config", "/opt/vton/etc/vton-server.yaml"]
    print("Dockerfile: two Debian 12 stages, the project's installer, non-root user, health check: ok")


def check_staged(build, work):
    dest = os.path.join(work, "opt-vton")
    shutil.rmtree(dest, ignore_errors=True)
    out = subprocess.run(["bash", os.path.join(DEPLOY, "container", "stage.sh"), build, dest], capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stderr
    print(out.stdout.strip())
    bins = [os.path.join(dest, "bin", b) for b in ("vton-server", "vton-client", "vton-loadtest")]
    pkgs = subprocess.run(["bash", os.path.join(DEPLOY, "container", "runtime-packages.sh")] + bins,
                          capture_output=True, text=True, check=True).stdout.split()
    assert pkgs and not [p for p in pkgs if p.endswith("-dev")], pkgs
    for must in ("libgrpc++1.51", "libprotobuf32", "libxnnpack0"):
        assert any(p.startswith(must) for p in pkgs), (must, pkgs)
    print(f"runtime packages: {len(pkgs)} ({', '.join(pkgs[:6])}, ...), none -dev")
    # The staged server from the staged config (ports overridden: flags win over the file).
    server, addresses = vton_server.start(os.path.join(dest, "bin", "vton-server"), [
        "--config", os.path.join(dest, "etc", "vton-server.yaml"), "--listen", "127.0.0.1:0",
        "--metrics-listen", "127.0.0.1:0", "--web-listen", "127.0.0.1:0", "--log-level", "warn"])
    try:
        http, web = addresses.get("http", "").removeprefix("http://"), addresses.get("web")
        assert http and web, "the staged server did not start"
        health = os.path.join(dest, "bin", "healthcheck")
        assert subprocess.run([health, http]).returncode == 0, "the health check failed on a ready server"
        assert subprocess.run([health, "127.0.0.1:1"], stderr=subprocess.DEVNULL).returncode != 0
        page = urllib.request.urlopen(f"http://{web}/", timeout=10).read().decode()
        assets = json.loads(urllib.request.urlopen(f"http://{web}/v1/assets", timeout=10).read())
        assert "<html" in page.lower() and assets["assets"], assets
        shoe = assets["assets"][0]
        if shoe.get("model_url"):
            urllib.request.urlopen(f"http://{web}{shoe['model_url']}", timeout=10).read(16)
        print(f"staged server: healthcheck ok, the page and {len(assets['assets'])} shoes served from {dest}")
    finally:
        server.terminate()
        server.wait(timeout=30)


def main():
    build, work = sys.argv[1:3]
    os.makedirs(work, exist_ok=True)
    check_manifests()
    check_envoy()
    check_dockerfile()
    check_staged(build, work)
    print("deploy files: ok")


if __name__ == "__main__":
    main()
