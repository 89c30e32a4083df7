"""The Kubernetes deployment (infra/k8s): every overlay renders with kustomize, validates
against the Kubernetes schemas offline, and holds together — the names it refers to exist, the
KEDA objects scale the right Deployments on the right queues, only the API and the workers
reach the database and Redis, and every container has requests and limits."""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import kubernetes_validate
import pytest
import yaml

from services.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
K8S = ROOT / "infra" / "k8s"
OVERLAYS = sorted(p.parent.name for p in (K8S / "overlays").glob("*/kustomization.yaml"))
KUBERNETES_VERSION = "1.32.0"  # the oldest release the manifests are meant for
WORKLOADS = ("Deployment", "Job")
KEDA = "keda.sh/v1alpha1"
DB_PORT, REDIS_PORT = 5432, 6379


def render(path: Path) -> list[dict[str, Any]]:
    """`kubectl kustomize path` as a list of documents."""
    kubectl = shutil.which("kubectl")
    if kubectl is None:
        pytest.fail("kubectl (with its built-in kustomize) is needed to render infra/k8s")
    out = subprocess.run([kubectl, "kustomize", str(path)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return [d for d in yaml.safe_load_all(out.stdout) if d]


@pytest.fixture(scope="module", params=OVERLAYS)
def docs(request: pytest.FixtureRequest) -> list[dict[str, Any]]:
    return render(K8S / "overlays" / request.param)


def of_kind(docs: list[dict[str, Any]], kind: str) -> list[dict[str, Any]]:
    return [d for d in docs if d["kind"] == kind]


def named(docs: list[dict[str, Any]], kind: str, name: str) -> dict[str, Any]:
    found = [d for d in of_kind(docs, kind) if d["metadata"]["name"] == name]
    assert len(found) == 1, f"{kind}/{name}: {len(found)} found"
    return found[0]


def pod_templates(docs: list[dict[str, Any]]) -> Iterator[tuple[dict[str, Any], dict[str, Any]]]:
    """(workload, pod template) of every Deployment and Job."""
    for d in docs:
        if d["kind"] in WORKLOADS:
            yield d, d["spec"]["template"]


def component(template: dict[str, Any]) -> str:
    return template["metadata"]["labels"]["app.kubernetes.io/component"]


def selects(selector: dict[str, Any], labels: dict[str, str]) -> bool:
    """Whether a label selector (matchLabels, matchExpressions In / NotIn) selects `labels`."""
    if any(labels.get(k) != v for k, v in selector.get("matchLabels", {}).items()):
        return False
    for e in selector.get("matchExpressions", []):
        inside = labels.get(e["key"]) in e["values"]
        if (e["operator"] == "In") != inside:
            return False
    return True


def test_there_is_a_production_overlay() -> None:
    assert "production" in OVERLAYS and len(OVERLAYS) >= 2


def test_every_document_validates_against_the_kubernetes_schemas(docs: list[dict[str, Any]]
                                                                 ) -> None:
    core = [d for d in docs if d["apiVersion"] != KEDA]
    assert {d["kind"] for d in docs} >= {"Deployment", "Service", "ConfigMap", "Job",
                                          "HorizontalPodAutoscaler", "PodDisruptionBudget",
                                          "NetworkPolicy", "Ingress", "ScaledObject",
                                          "TriggerAuthentication", "Namespace"}
    for d in core:
        kubernetes_validate.validate(d, KUBERNETES_VERSION, strict=True)
    for so in of_kind(docs, "ScaledObject"):  # the HPA behaviour KEDA passes on, as an HPA
        behavior = so["spec"]["advanced"]["horizontalPodAutoscalerConfig"]["behavior"]
        hpa = {"apiVersion": "autoscaling/v2", "kind": "HorizontalPodAutoscaler",
               "metadata": {"name": so["metadata"]["name"]},
               "spec": {"scaleTargetRef": {"apiVersion": "apps/v1", "kind": "Deployment",
                                           "name": so["spec"]["scaleTargetRef"]["name"]},
                        "minReplicas": max(1, so["spec"]["minReplicaCount"]),
                        "maxReplicas": so["spec"]["maxReplicaCount"], "behavior": behavior}}
        kubernetes_validate.validate(hpa, KUBERNETES_VERSION, strict=True)


def test_the_validator_rejects_a_broken_manifest() -> None:
    docs = render(K8S / "overlays" / "production")
    api = named(docs, "Deployment", "grip-api")
    broken = dict(api, spec=dict(api["spec"], replicas="three"))
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(broken, KUBERNETES_VERSION, strict=True)
    typo = dict(api, spec=dict(api["spec"], replica=3))
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(typo, KUBERNETES_VERSION, strict=True)


def test_the_api_is_ready_on_readyz_and_scaled_by_an_hpa(docs: list[dict[str, Any]]) -> None:
    api = named(docs, "Deployment", "grip-api")
    container = api["spec"]["template"]["spec"]["containers"][0]
    assert container["readinessProbe"]["httpGet"]["path"] == "/readyz"
    assert container["command"][:2] == ["grip", "serve"]
    hpa = named(docs, "HorizontalPodAutoscaler", "grip-api")
    assert hpa["spec"]["scaleTargetRef"] == {"apiVersion": "apps/v1", "kind": "Deployment",
                                             "name": "grip-api"}
    assert 1 <= hpa["spec"]["minReplicas"] <= hpa["spec"]["maxReplicas"]
    service = named(docs, "Service", "grip-api")
    assert selects({"matchLabels": service["spec"]["selector"]},
                   api["spec"]["template"]["metadata"]["labels"])


def test_workers_scale_on_their_redis_queues(docs: list[dict[str, Any]]) -> None:
    config = of_kind(docs, "ConfigMap")
    assert len(config) == 1
    settings = config[0]["data"]
    queues = {"grip-worker": (settings["GRIP_QUEUE"], "runs"),
              "grip-render-worker": (settings["GRIP_RENDER_QUEUE"], "render")}
    auths = {a["metadata"]["name"]: a for a in of_kind(docs, "TriggerAuthentication")}
    example = secret_example_keys()
    scaled = of_kind(docs, "ScaledObject")
    assert {s["spec"]["scaleTargetRef"]["name"] for s in scaled} == set(queues)
    for so in scaled:
        assert so["apiVersion"] == KEDA
        spec = so["spec"]
        target = named(docs, "Deployment", spec["scaleTargetRef"]["name"])
        queue, role = queues[target["metadata"]["name"]]
        assert 0 <= spec["minReplicaCount"] <= spec["maxReplicaCount"]
        assert spec["pollingInterval"] > 0 and spec["cooldownPeriod"] > 0
        (trigger,) = spec["triggers"]
        assert trigger["type"] == "redis"
        meta = trigger["metadata"]
        assert meta["listName"] == queue
        assert int(meta["listLength"]) >= 1 and int(meta["activationListLength"]) >= 0
        assert all(isinstance(v, str) for v in meta.values())  # KEDA metadata is strings
        auth = auths[trigger["authenticationRef"]["name"]]["spec"]["secretTargetRef"]
        assert {a["parameter"] for a in auth} >= {"address"}
        assert all(a["name"] == "grip-secrets" and a["key"] in example for a in auth)
        command = target["spec"]["template"]["spec"]["containers"][0]["command"]
        assert command[command.index("--queues") + 1].split(",")[0] == role
        assert "--no-beat" in command  # the schedule runs once, in grip-beat


def test_a_clinics_quota_is_the_workers_always_up(docs: list[dict[str, Any]]) -> None:
    """GRIP_TENANT_MAX_IN_FLIGHT = the run worker processes that are always up (at least one),
    so another clinic's run waits at most one run behind a backlog, and one clinic alone
    still keeps them all busy."""
    settings = of_kind(docs, "ConfigMap")[0]["data"]
    workers = named(docs, "ScaledObject", "grip-worker")["spec"]["minReplicaCount"]
    command = named(docs, "Deployment", "grip-worker")["spec"]["template"]["spec"][
        "containers"][0]["command"]
    concurrency = int(command[command.index("--concurrency") + 1])
    assert int(settings["GRIP_TENANT_MAX_IN_FLIGHT"]) == max(1, workers) * concurrency


def secret_example_keys() -> set[str]:
    lines = (K8S / "secrets.env.example").read_text().splitlines()
    return {ln.split("=", 1)[0] for ln in lines if ln.strip() and not ln.startswith("#")}


def test_settings_come_from_the_configmap_and_the_secret(docs: list[dict[str, Any]]) -> None:
    config = of_kind(docs, "ConfigMap")[0]
    fields = {f"GRIP_{name.upper()}" for name in Settings.model_fields}
    keys = set(config["data"]) | secret_example_keys()
    grip_keys = {k for k in keys if k.startswith("GRIP_")}
    assert grip_keys <= fields, grip_keys - fields  # no misspelt setting
    assert {"GRIP_DATABASE_URL", "GRIP_BROKER_URL", "GRIP_BLOB_URL"} <= grip_keys
    assert not {"GRIP_DATABASE_URL", "GRIP_BROKER_URL"} & set(config["data"])  # secret ones
    for workload, template in pod_templates(docs):
        for c in template["spec"]["containers"]:
            refs = {next(iter(r)): r[next(iter(r))]["name"] for r in c["envFrom"]}
            assert refs == {"configMapRef": config["metadata"]["name"],
                            "secretRef": "grip-secrets"}, workload["metadata"]["name"]


def test_the_migration_job_upgrades_the_database(docs: list[dict[str, Any]]) -> None:
    job = named(docs, "Job", "grip-migrate")
    (container,) = job["spec"]["template"]["spec"]["containers"]
    assert container["command"] == ["grip", "db", "upgrade"]
    assert job["spec"]["template"]["spec"]["restartPolicy"] in ("Never", "OnFailure")


def test_only_the_api_and_workers_reach_the_database_and_redis(docs: list[dict[str, Any]]
                                                              ) -> None:
    policies = of_kind(docs, "NetworkPolicy")
    deny = [p for p in policies if p["spec"]["podSelector"] == {}]
    assert len(deny) == 1 and set(deny[0]["spec"]["policyTypes"]) == {"Ingress", "Egress"}
    assert all(port["port"] == 53 for rule in deny[0]["spec"]["egress"]
               for port in rule["ports"])

    def reaching(port: int) -> set[str]:
        found = set()
        for _, template in pod_templates(docs):
            labels = template["metadata"]["labels"]
            for p in policies:
                egress = "Egress" in p["spec"]["policyTypes"]
                opens = any(pt.get("port") == port for rule in p["spec"].get("egress", [])
                            for pt in rule.get("ports", []))
                if egress and opens and selects(p["spec"]["podSelector"], labels):
                    found.add(component(template))
        return found

    assert reaching(DB_PORT) == {"api", "worker", "render-worker", "migrate"}
    assert reaching(REDIS_PORT) == {"api", "worker", "render-worker", "beat"}
    external = {s["metadata"]["name"]: s for s in of_kind(docs, "Service")
                if s["spec"].get("type") == "ExternalName"}
    assert {"grip-postgres", "grip-redis", "grip-s3"} <= set(external)
    assert all(s["spec"]["externalName"] for s in external.values())


def test_every_container_has_requests_and_limits(docs: list[dict[str, Any]]) -> None:
    for workload, template in pod_templates(docs):
        for c in template["spec"]["containers"]:
            r = c["resources"]
            for kind in ("requests", "limits"):
                assert {"cpu", "memory"} <= set(r[kind]), (workload["metadata"]["name"], kind)
            assert mebibytes(r["requests"]["memory"]) <= mebibytes(r["limits"]["memory"])
            assert c["securityContext"]["readOnlyRootFilesystem"] is True
        assert template["spec"]["securityContext"]["runAsNonRoot"] is True


def mebibytes(quantity: str) -> float:
    units = {"Ki": 1 / 1024, "Mi": 1, "Gi": 1024}
    for suffix, factor in units.items():
        if quantity.endswith(suffix):
            return float(quantity[: -len(suffix)]) * factor
    raise ValueError(f"memory quantity {quantity!r}: use Ki, Mi or Gi")


def test_disruption_budgets_cover_the_scaled_deployments(docs: list[dict[str, Any]]) -> None:
    budgets = of_kind(docs, "PodDisruptionBudget")
    for name in ("grip-api", "grip-worker", "grip-render-worker"):
        labels = named(docs, "Deployment", name)["spec"]["template"]["metadata"]["labels"]
        assert sum(selects(b["spec"]["selector"], labels) for b in budgets) == 1, name
