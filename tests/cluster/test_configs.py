"""Offline checks of the deployment files in cluster/ and docker/.

Nothing here starts Ray, runs Docker or talks to a cloud or Kubernetes: Ray's
launcher configs go through Ray's own prepare_config/validate_config, KubeRay
manifests through the CRD schemas in ../shared with unknown fields as errors.
"""

from __future__ import annotations

import copy
import re
import socket
import tomllib
from pathlib import Path
from typing import Any

import pytest
import yaml

from mabgrasp.deploy import (
    dockerfile_versions,
    image_references,
    load_yaml_document,
    strict_schema,
    validate_kuberay_manifest,
    validate_launcher_config,
)
from mabgrasp.errors import ConfigError

REPO = Path(__file__).resolve().parents[2]
SCHEMAS = REPO.parent / "shared" / "schemas" / "kuberay"
CLUSTER = REPO / "cluster"
DOCKER = REPO / "docker"
LAUNCHER_CONFIGS = ("onprem.yaml", "aws.yaml")
KUBERAY = {
    "raycluster.yaml": ("RayCluster", SCHEMAS / "raycluster.v1.schema.json"),
    "rayjob.yaml": ("RayJob", SCHEMAS / "rayjob.v1.schema.json"),
}
IMAGE_REPOSITORY = "ghcr.io/mabgrasp/mabgrasp"


def _pyproject() -> dict[str, Any]:
    with open(REPO / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["project"]


def _pinned_ray() -> str:
    pins = [
        m.group(1)
        for dep in _pyproject()["dependencies"]
        if (m := re.fullmatch(r"ray(?:\[[^\]]*\])?\s*==\s*(\S+)", dep.strip()))
    ]
    assert len(pins) == 1, f"expected one exact ray pin in pyproject, found {pins}"
    return pins[0]


def _min_python() -> str:
    m = re.search(r">=\s*(\d+\.\d+)", _pyproject()["requires-python"])
    assert m, "requires-python has no >= lower bound"
    return m.group(1)


@pytest.fixture
def no_network(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make any attempt to open a network connection fail loudly."""

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError(f"network access attempted: {args!r}")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "connect_ex", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    monkeypatch.setattr(socket, "getaddrinfo", refuse)


def _write_yaml(tmp_path: Path, name: str, doc: dict[str, Any]) -> Path:
    out = tmp_path / name
    out.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return out


def _kuberay(name: str) -> dict[str, Any]:
    return load_yaml_document(CLUSTER / "kuberay" / name)


def _worker_group(manifest: dict[str, Any]) -> dict[str, Any]:
    spec = manifest["spec"]
    spec = spec.get("rayClusterSpec", spec)
    return spec["workerGroupSpecs"][0]


def _head_group(manifest: dict[str, Any]) -> dict[str, Any]:
    spec = manifest["spec"]
    spec = spec.get("rayClusterSpec", spec)
    return spec["headGroupSpec"]


# (1) Ray's own launcher validation, offline --------------------------------------


@pytest.mark.parametrize("name", LAUNCHER_CONFIGS)
def test_launcher_config_passes_ray_validation_offline(name: str, no_network: None) -> None:
    prepared = validate_launcher_config(CLUSTER / name)
    assert prepared["head_node_type"] in prepared["available_node_types"]
    assert prepared["auth_mode"] == "token"
    assert prepared["docker"]["image"].startswith(IMAGE_REPOSITORY + ":")


def test_onprem_is_local_provider_with_ips() -> None:
    raw = load_yaml_document(CLUSTER / "onprem.yaml")
    assert raw["provider"]["type"] == "local"
    assert raw["provider"]["head_ip"]
    assert raw["provider"]["worker_ips"]
    prepared = validate_launcher_config(CLUSTER / "onprem.yaml")
    node_type = prepared["available_node_types"][prepared["head_node_type"]]
    assert node_type["max_workers"] == len(raw["provider"]["worker_ips"])


def test_aws_has_head_and_worker_node_types() -> None:
    raw = load_yaml_document(CLUSTER / "aws.yaml")
    assert raw["provider"]["type"] == "aws"
    assert raw["provider"]["region"]
    types = raw["available_node_types"]
    assert raw["head_node_type"] in types
    assert set(types) - {raw["head_node_type"]}, "no worker node type"


# (2) ... and that it can fail --------------------------------------------------


def _broken_copies() -> list[tuple[str, str, Any]]:
    """(config file, description, mutation) triples that Ray must reject."""

    def typo_top_level(c: dict[str, Any]) -> None:
        c["max_worker"] = c.pop("max_workers")

    def wrong_type(c: dict[str, Any]) -> None:
        c["idle_timeout_minutes"] = "five"

    def typo_node_type_field(c: dict[str, Any]) -> None:
        worker = next(k for k in c["available_node_types"] if k != c["head_node_type"])
        c["available_node_types"][worker]["min_worker"] = 1

    def typo_docker_field(c: dict[str, Any]) -> None:
        c["docker"]["imag"] = c["docker"].pop("image")

    def bad_auth_mode(c: dict[str, Any]) -> None:
        c["auth_mode"] = "tokens"

    return [
        ("onprem.yaml", "typo'd top-level key", typo_top_level),
        ("aws.yaml", "typo'd top-level key", typo_top_level),
        ("onprem.yaml", "wrong type", wrong_type),
        ("aws.yaml", "wrong type", wrong_type),
        ("aws.yaml", "typo'd node-type field", typo_node_type_field),
        ("aws.yaml", "typo'd docker field", typo_docker_field),
        ("onprem.yaml", "value outside the enum", bad_auth_mode),
    ]


@pytest.mark.parametrize(
    ("name", "what", "mutate"), _broken_copies(), ids=lambda v: v if isinstance(v, str) else ""
)
def test_broken_launcher_config_fails_ray_validation(
    tmp_path: Path, name: str, what: str, mutate: Any, no_network: None
) -> None:
    config = copy.deepcopy(load_yaml_document(CLUSTER / name))
    mutate(config)
    broken = _write_yaml(tmp_path, name, config)
    with pytest.raises(ConfigError) as info:
        validate_launcher_config(broken)
    message = str(info.value)
    assert "\n" not in message
    assert str(broken) in message


def test_launcher_error_names_the_key(tmp_path: Path) -> None:
    config = load_yaml_document(CLUSTER / "aws.yaml")
    config["max_workers"] = "many"
    with pytest.raises(ConfigError, match=r"max_workers.*'many' is not of type 'integer'"):
        validate_launcher_config(_write_yaml(tmp_path, "aws.yaml", config))


def test_onprem_rejects_node_types(tmp_path: Path) -> None:
    # Ray aborts (click exception) for available_node_types on the local provider.
    config = load_yaml_document(CLUSTER / "onprem.yaml")
    config["available_node_types"] = {"x": {"node_config": {}, "resources": {}}}
    with pytest.raises(ConfigError, match="prepare_config"):
        validate_launcher_config(_write_yaml(tmp_path, "onprem.yaml", config))


def test_launcher_config_unreadable(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        validate_launcher_config(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("cluster_name: [unclosed\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid YAML"):
        validate_launcher_config(tmp_path / "bad.yaml")
    (tmp_path / "noprov.yaml").write_text("cluster_name: x\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="provider.type"):
        validate_launcher_config(tmp_path / "noprov.yaml")


# (3) KubeRay manifests against the CRD schemas, unknown fields as errors ---------


def test_shared_schemas_present() -> None:
    for _, schema in KUBERAY.values():
        assert schema.is_file(), f"missing {schema} (see ../shared/README.md)"


@pytest.mark.parametrize("name", sorted(KUBERAY))
def test_kuberay_manifest_validates_strictly(name: str) -> None:
    kind, schema = KUBERAY[name]
    manifest = _kuberay(name)
    assert manifest["kind"] == kind
    validate_kuberay_manifest(manifest, schema, kind=kind)


@pytest.mark.parametrize("name", sorted(KUBERAY))
@pytest.mark.parametrize(
    ("typo", "where"),
    [
        ("rayStartParam", "headGroupSpec"),
        ("replica", "workerGroupSpecs[0]"),
        ("groupname", "workerGroupSpecs[0]"),
    ],
)
def test_kuberay_typo_fails(name: str, typo: str, where: str) -> None:
    kind, schema = KUBERAY[name]
    manifest = copy.deepcopy(_kuberay(name))
    if typo == "rayStartParam":
        group = _head_group(manifest)
        group[typo] = group.pop("rayStartParams")
    elif typo == "replica":
        group = _worker_group(manifest)
        group[typo] = group.pop("replicas")
    else:
        group = _worker_group(manifest)
        group[typo] = group["groupName"]
    with pytest.raises(ConfigError) as info:
        validate_kuberay_manifest(manifest, schema, kind=kind)
    message = str(info.value)
    assert "\n" not in message
    assert where in message and repr(typo) in message


def test_kuberay_typo_in_container_fails() -> None:
    kind, schema = KUBERAY["raycluster.yaml"]
    manifest = copy.deepcopy(_kuberay("raycluster.yaml"))
    container = _worker_group(manifest)["template"]["spec"]["containers"][0]
    container["resource"] = container.pop("resources")
    with pytest.raises(ConfigError, match=r"containers\[0\].*'resource' was unexpected"):
        validate_kuberay_manifest(manifest, schema, kind=kind)


def test_kuberay_wrong_type_fails() -> None:
    kind, schema = KUBERAY["rayjob.yaml"]
    manifest = copy.deepcopy(_kuberay("rayjob.yaml"))
    manifest["spec"]["shutdownAfterJobFinishes"] = "yes"
    _head_group(manifest)["rayStartParams"]["num-cpus"] = 0  # must be a string
    with pytest.raises(ConfigError, match=r"\(2 errors\)"):
        validate_kuberay_manifest(manifest, schema, kind=kind)


def test_kuberay_typo_passes_non_strict_schema() -> None:
    # Shows why strict_schema is needed: the CRD as published accepts the typo.
    kind, schema = KUBERAY["raycluster.yaml"]
    manifest = copy.deepcopy(_kuberay("raycluster.yaml"))
    group = _worker_group(manifest)
    group["replica"] = group.pop("replicas")
    validate_kuberay_manifest(manifest, schema, kind=kind, strict=False)  # no error
    with pytest.raises(ConfigError, match="replica"):
        validate_kuberay_manifest(manifest, schema, kind=kind)


def test_kuberay_header_checks() -> None:
    kind, schema = KUBERAY["rayjob.yaml"]
    manifest = _kuberay("rayjob.yaml")
    with pytest.raises(ConfigError, match="kind must be 'RayCluster'"):
        validate_kuberay_manifest(manifest, schema, kind="RayCluster")
    with pytest.raises(ConfigError, match="apiVersion"):
        validate_kuberay_manifest({**manifest, "apiVersion": "ray.io/v1alpha1"}, schema)
    with pytest.raises(ConfigError, match=r"metadata\.name"):
        validate_kuberay_manifest({**manifest, "metadata": {}}, schema)
    with pytest.raises(ConfigError, match="cannot read schema"):
        validate_kuberay_manifest(manifest, SCHEMAS / "nope.json")


def test_rayjob_runs_a_plan() -> None:
    spec = _kuberay("rayjob.yaml")["spec"]
    assert spec["entrypoint"].split()[:3] == ["mabgrasp", "plan", "ellipse"]
    assert "--json" in spec["entrypoint"].split()
    assert spec["shutdownAfterJobFinishes"] is True
    assert "rayClusterSpec" in spec


def test_strict_schema() -> None:
    schema = {
        "type": "object",
        "properties": {
            "a": {"type": "object", "properties": {"x": {"type": "string"}}},
            "free": {
                "type": "object",
                "x-kubernetes-preserve-unknown-fields": True,
                "properties": {"y": {"type": "string"}},
            },
            "map": {"type": "object", "additionalProperties": {"type": "string"}},
            "list": {"type": "array", "items": {"properties": {"z": {}}}},
            "alt": {"anyOf": [{"properties": {"w": {}}}]},
            # A field literally called "properties" is a field, not a keyword.
            "properties": {"type": "object", "properties": {"v": {}}},
        },
    }
    before = copy.deepcopy(schema)
    out = strict_schema(schema)
    assert schema == before, "input was modified"
    props = out["properties"]
    assert out["additionalProperties"] is False
    assert props["a"]["additionalProperties"] is False
    assert "additionalProperties" not in props["free"]
    assert props["map"]["additionalProperties"] == {"type": "string"}
    assert props["list"]["items"]["additionalProperties"] is False
    assert props["alt"]["anyOf"][0]["additionalProperties"] is False
    assert props["properties"]["additionalProperties"] is False
    assert "additionalProperties" not in props["properties"]["properties"]["v"]


# (4) one image, built by docker/, tagged with the project version -----------------


def _docker_build_tags() -> set[str]:
    tags: set[str] = set()
    for readme in (DOCKER / "README.md", CLUSTER / "README.md"):
        for line in readme.read_text(encoding="utf-8").splitlines():
            if "docker build" in line:
                tags.update(re.findall(r"(?:-t|--tag)[ =](\S+)", line))
    return tags


def test_one_image_everywhere_matches_docker_build_and_version() -> None:
    version = _pyproject()["version"]
    expected = f"{IMAGE_REPOSITORY}:{version}"
    images: dict[str, list[str]] = {}
    for name in LAUNCHER_CONFIGS:
        images[name] = image_references(load_yaml_document(CLUSTER / name))
    for name in KUBERAY:
        images[name] = image_references(_kuberay(name))
    for name, refs in images.items():
        assert refs == [expected], f"{name} names {refs}, expected [{expected!r}]"

    # The documented build commands tag exactly this image ...
    assert _docker_build_tags() == {expected}
    # ... and the Dockerfile labels it with the same version.
    text = (DOCKER / "Dockerfile").read_text(encoding="utf-8")
    assert re.search(rf"^ARG MABGRASP_VERSION={re.escape(version)}$", text, re.M)
    assert 'org.opencontainers.image.version="${MABGRASP_VERSION}"' in text


def test_kuberay_ray_version_matches_pin() -> None:
    for name in KUBERAY:
        manifest = _kuberay(name)
        spec = manifest["spec"].get("rayClusterSpec", manifest["spec"])
        assert spec["rayVersion"] == _pinned_ray()


def test_image_references() -> None:
    doc = {
        "docker": {"image": "a:1", "head_image": "b:1", "worker_image": "c:1"},
        "available_node_types": {"w": {"docker": {"worker_image": "d:1"}}},
        "spec": {"containers": [{"image": "a:1", "imagePullPolicy": "Always"}]},
    }
    assert image_references(doc) == ["a:1", "b:1", "c:1", "d:1"]


# (5) Dockerfile base image matches pyproject --------------------------------------


def test_dockerfile_versions_match_pyproject() -> None:
    ray_version, python_version = dockerfile_versions(DOCKER / "Dockerfile")
    assert ray_version == _pinned_ray()
    assert python_version == _min_python()


def test_dockerfile_installs_package_as_ray_user() -> None:
    instructions = [
        line.split(None, 1)
        for line in (DOCKER / "Dockerfile").read_text(encoding="utf-8").splitlines()
        if line.strip() and not line.lstrip().startswith("#") and not line.startswith(" ")
    ]
    words = [(i[0], i[1] if len(i) > 1 else "") for i in instructions]
    users = [arg for op, arg in words if op == "USER"]
    assert users and users[-1] == "ray"
    copies = [arg for op, arg in words if op == "COPY"]
    assert "pyproject.toml" in copies[0], "copy pyproject.toml first (layer caching)"
    text = (DOCKER / "Dockerfile").read_text(encoding="utf-8")
    assert re.search(r"pip install [^\n]*--no-deps \.", text)
    assert "-e ." not in text and "--editable" not in text


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("FROM rayproject/ray:2.61.0-py311\n", ("2.61.0", "3.11")),
        (
            "ARG V=2.9.3\nFROM --platform=linux/amd64 rayproject/ray:${V}-py39-cpu AS base\n",
            ("2.9.3", "3.9"),
        ),
        ('ARG V="2.61.0"\nARG P=py312\nFROM docker.io/rayproject/ray:$V-$P\n', ("2.61.0", "3.12")),
        (
            "FROM python:3.11 AS build\nFROM rayproject/ray:2.61.0-py311-gpu AS rt\nFROM rt\n",
            ("2.61.0", "3.11"),
        ),
        ("FROM rayproject/ray:${V:-2.61.0}-py311\n", ("2.61.0", "3.11")),
    ],
)
def test_dockerfile_versions_parser(tmp_path: Path, body: str, expected: tuple[str, str]) -> None:
    path = tmp_path / "Dockerfile"
    path.write_text(body, encoding="utf-8")
    assert dockerfile_versions(path) == expected


@pytest.mark.parametrize(
    "body",
    [
        "FROM rayproject/ray:latest\n",
        "FROM rayproject/ray:2.61.0\n",
        "FROM python:3.11-slim\n",
        "FROM rayproject/ray:${UNSET}-py311\n",
        "# no FROM here\nRUN true\n",
    ],
)
def test_dockerfile_versions_rejects(tmp_path: Path, body: str) -> None:
    path = tmp_path / "Dockerfile"
    path.write_text(body, encoding="utf-8")
    with pytest.raises(ConfigError):
        dockerfile_versions(path)


# (6) .dockerignore ----------------------------------------------------------------


def _ignore_patterns(path: Path) -> set[str]:
    lines = path.read_text(encoding="utf-8").splitlines()
    return {ln.strip() for ln in lines if ln.strip() and not ln.lstrip().startswith("#")}


def test_dockerignore_excludes_git_and_caches() -> None:
    root = REPO / ".dockerignore"
    assert root.is_file(), "the build context is the repo root: it needs .dockerignore"
    patterns = _ignore_patterns(root)
    for required in (
        ".git",
        "**/__pycache__",
        "**/*.egg-info",
        ".venv",
        "experiments",
        "**/.pytest_cache",
    ):
        assert required in patterns, f".dockerignore does not exclude {required}"
    # The files the Dockerfile copies must stay in the context.
    for needed in ("pyproject.toml", "mabgrasp", "README.md", "*"):
        assert needed not in patterns


def test_docker_dir_dockerignore_in_sync() -> None:
    assert _ignore_patterns(DOCKER / ".dockerignore") == _ignore_patterns(REPO / ".dockerignore")


def test_the_private_launcher_import_matches_the_pinned_ray():
    # The one import of Ray's private autoscaler API must resolve on the Ray
    # this project pins; a Ray upgrade that moves it fails here, not at `ray up`.
    from importlib.metadata import requires, version

    from mabgrasp.deploy.launcher import PINNED_RAY, ray_launcher_checks

    pins = [r for r in requires("mabgrasp") if r.startswith("ray")]
    assert any(f"=={PINNED_RAY}" in r for r in pins), pins
    assert version("ray") == PINNED_RAY
    prepare, validate = ray_launcher_checks()
    assert callable(prepare) and callable(validate)
