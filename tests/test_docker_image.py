"""The container image: `make image` builds it, it runs as a non-root user, and runs inside it keep the host's fingerprint."""
from __future__ import annotations

import json
import os
import shutil
import subprocess

import pytest

from tests.conftest import REPO, last_json, run_cli

IMAGE = "simrob:latest"
BASE_IMAGE = "simrob-base:bookworm"
BUILD_TIMEOUT_S = 1500

# A cold build (base by debootstrap, then every wheel from PyPI) takes a few minutes.
pytestmark = [pytest.mark.docker, pytest.mark.timeout(BUILD_TIMEOUT_S + 300)]


def _docker(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(["docker", *args], capture_output=True, text=True, timeout=timeout)


def _docker_problem() -> str | None:
    """Why Docker cannot be used here, or None when it can."""
    if shutil.which("docker") is None:
        return "the docker command is not installed"
    info = _docker("info", "--format", "{{.ServerVersion}}", timeout=60)
    if info.returncode != 0:
        return f"the Docker daemon is not reachable: {info.stderr.strip()[-300:]}"
    if os.geteuid() != 0 and _docker("image", "inspect", BASE_IMAGE).returncode != 0:
        return f"{BASE_IMAGE} is missing and building it needs root: run `sudo make base-image`"
    return None


def _in_image(*args: str, entrypoint: str | None = None, volume: str | None = None) -> subprocess.CompletedProcess:
    """`docker run` of the image with no network; ARGS go to the entrypoint (default `simrob`)."""
    cmd = ["run", "--rm", "--network", "none"]
    if entrypoint:
        cmd += ["--entrypoint", entrypoint]
    if volume:
        cmd += ["--volume", volume]
    return _docker(*cmd, IMAGE, *args, timeout=300)


@pytest.fixture(scope="module")
def image() -> str:
    """Builds the image from the working tree with `make image`; returns its tag."""
    problem = _docker_problem()
    if problem and os.environ.get("CI"):
        pytest.fail(f"CI needs Docker for the image tests: {problem}")
    if problem:
        pytest.skip(problem)
    build = subprocess.run(["make", "-s", "image"], cwd=REPO, capture_output=True, text=True,
                           timeout=BUILD_TIMEOUT_S)
    assert build.returncode == 0, f"make image failed:\n{(build.stdout + build.stderr)[-4000:]}"
    return IMAGE


def test_image_runs_as_the_unprivileged_simrob_user(image):
    assert _docker("image", "inspect", "--format", "{{.Config.User}}", image).stdout.strip() == "simrob"
    ids = _in_image("-c", "import os; print(os.getuid(), os.getgid())", entrypoint="python")
    assert ids.returncode == 0, ids.stderr
    uid, gid = (int(n) for n in ids.stdout.split())
    assert uid != 0 and gid != 0


def test_dependencies_import_and_embree_casts_rays_in_the_image(image):
    code = (
        "import json, sys, bus, numpy, zenoh, trimesh, embreex, scenarios.loader\n"
        "box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))\n"
        "caster = trimesh.ray.ray_pyembree.RayMeshIntersector(box)\n"
        "hits, _, _ = caster.intersects_location([[-5.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], multiple_hits=False)\n"
        "print(json.dumps({'python': sys.version_info[:2], 'hit_x_m': float(hits[0][0])}))\n"
    )
    out = _in_image("-c", code, entrypoint="python")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["python"] == [3, 11]
    assert report["hit_x_m"] == pytest.approx(-1.0, abs=1e-5)


def test_entrypoint_is_the_simrob_cli(image):
    out = _in_image("--help")
    assert out.returncode == 0, out.stderr
    assert "usage: simrob" in out.stdout
    for command in ("run", "node", "router", "conductor"):
        assert command in out.stdout


@pytest.fixture(scope="module")
def host_fingerprint(tmp_path_factory) -> str:
    """Fingerprint of `simrob run counters --transport inproc` on the host."""
    out = run_cli("run", "counters", "--transport", "inproc", "--json",
                  "--out", str(tmp_path_factory.mktemp("host-runs")))
    assert out.returncode == 0, out.stderr
    return last_json(out.stdout)["fingerprint"]


def test_inproc_run_in_the_image_matches_the_host_and_records_to_the_volume(image, host_fingerprint, tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    runs.chmod(0o777)  # the container's user is not the host's
    out = _in_image("run", "counters", "--transport", "inproc", "--json", volume=f"{runs}:/simrob/runs")
    assert out.returncode == 0, out.stderr
    summary = last_json(out.stdout)
    assert summary["fingerprint"] == host_fingerprint
    assert summary["ticks"] == 200 and summary["dropped"] == 0
    assert (runs / summary["run_id"] / "run.mcap").stat().st_size > 0


def test_zenoh_run_of_one_process_per_role_in_the_image_matches_the_host(image, host_fingerprint):
    out = _in_image("run", "counters", "--transport", "zenoh", "--json")
    assert out.returncode == 0, out.stderr
    summary = last_json(out.stdout)
    assert summary["transport"] == "zenoh"
    assert summary["fingerprint"] == host_fingerprint
