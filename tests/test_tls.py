"""TLS links with mutual authentication on loopback: the run is unchanged, strangers stay out, and the
password still decides who writes what.

    simrob certs ──> ca.pem, <user>.pem, <user>.key   (one CA per run)
    client (cert of the run's CA + its password) ──tls──> router (asks every client for a certificate)
    client without a certificate / with another CA's ──tls──X router
    client with vital's certificate and world's password ──put world/*──X readers
"""
from __future__ import annotations

import datetime
import os
import shutil
import stat
import subprocess
import time
from pathlib import Path

import pytest

from bus.acl import Credentials, client_config
from bus.errors import ScenarioError
from bus.foreign import rust_binary
from bus.keys import RunKeys
from bus.launcher import LocalStack
from bus.process import connect
from bus.tls import CA_FILE, Validity, cert_path, check_certificate, key_path, link_config, make_certificates
from bus.zenoh_transport import ZenohTransport
from scenarios.loader import load_scenario
from tests.conftest import REPO, last_json, run_cli, run_in_process
from tests.rust_binary import require_rust_binary

SCENARIO, SEED, TICKS = "counters", 4, 200
RUST_TICKS = 60
USERS = ["alpha", "beta", "gamma", "delta", "director", "conductor", "recorder", "operator", "router"]
WAIT_S = 60.0


@pytest.fixture(scope="module")
def certs(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tls") / "certs"
    made = run_cli("certs", "--scenario", SCENARIO, "--out", str(out))
    assert made.returncode == 0, made.stderr
    return out


def _copy(certs: Path, dest: Path) -> Path:
    shutil.copytree(certs, dest)
    return dest


def test_certs_makes_one_private_certificate_per_user_signed_by_the_run_ca(certs):
    from cryptography import x509

    assert sorted(last_json(run_cli("certs", "--scenario", SCENARIO, "--out", str(certs.parent / "again")).stdout)
                  ["users"]) == sorted(USERS)
    assert stat.S_IMODE(certs.stat().st_mode) == 0o700
    files = sorted(p.name for p in certs.iterdir())
    assert files == sorted([CA_FILE] + [f"{u}.pem" for u in USERS] + [f"{u}.key" for u in USERS])
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in certs.iterdir())
    for user in USERS:
        check_certificate(certs, user)
    router = x509.load_pem_x509_certificate(cert_path(certs, "router").read_bytes())
    names = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "localhost" in names.get_values_for_type(x509.DNSName)
    # a second folder is a second CA: its certificates do not verify against the first one's
    other = x509.load_pem_x509_certificate((certs.parent / "again" / CA_FILE).read_bytes())
    with pytest.raises(Exception):
        router.verify_directly_issued_by(other)


def test_a_run_over_tls_has_the_plain_runs_fingerprint_and_recording(certs, tmp_path):
    fingerprint, recording = run_in_process(tmp_path / "inproc", SCENARIO, SEED, TICKS)
    out = tmp_path / "tls"
    result = run_cli("run", SCENARIO, "--seed", str(SEED), "--ticks", str(TICKS), "--tls", str(certs), "--json",
                     "--no-rrd", "--out", str(out))
    assert result.returncode == 0, result.stderr[-3000:]
    report = last_json(result.stdout)
    assert report["ticks"] == TICKS and report["forged"] == 0
    assert report["fingerprint"] == fingerprint
    assert (out / f"{SCENARIO}-s{SEED}" / "run.mcap").read_bytes() == recording
    router_log = (out / f"{SCENARIO}-s{SEED}" / "logs" / "router.log").read_text()
    assert "listening on tls/127.0.0.1:" in router_log


@pytest.mark.parametrize("damage, named, says", [
    ("missing", "world.pem", "cannot be read"),
    ("unreadable", "world.pem", "cannot be read"),
    ("other_ca", "world.pem", "not signed by the run's CA"),
    ("another_user", "world.pem", "for vital, not for world"),
    ("foreign_key", "world.key", "does not belong"),
    ("expired", "world.pem", "expired"),
])
def test_a_bad_certificate_is_refused_naming_the_file_and_the_user(tmp_path, damage, named, says):
    folder = tmp_path / "certs"
    past = Validity(datetime.datetime(2020, 1, 1, tzinfo=datetime.timezone.utc),
                    datetime.datetime(2020, 2, 1, tzinfo=datetime.timezone.utc))
    make_certificates(["world", "vital"], folder, validity=past if damage == "expired" else None)
    if damage == "missing":
        cert_path(folder, "world").unlink()
    elif damage == "unreadable":
        cert_path(folder, "world").unlink()
        cert_path(folder, "world").mkdir()
    elif damage == "other_ca":
        make_certificates(["world"], tmp_path / "other")
        shutil.copy(cert_path(tmp_path / "other", "world"), cert_path(folder, "world"))
        shutil.copy(key_path(tmp_path / "other", "world"), key_path(folder, "world"))
    elif damage == "another_user":
        shutil.copy(cert_path(folder, "vital"), cert_path(folder, "world"))
        shutil.copy(key_path(folder, "vital"), key_path(folder, "world"))
    elif damage == "foreign_key":
        shutil.copy(key_path(folder, "vital"), key_path(folder, "world"))
    with pytest.raises(ScenarioError) as caught:
        link_config(folder, "world", listening=False)
    assert str(folder / named) in str(caught.value) and "user world" in str(caught.value)
    assert says in str(caught.value)
    if damage != "expired":
        check_certificate(folder, "vital")   # the damage is world's alone


def test_the_cli_refuses_an_expired_certificate_before_connecting(tmp_path):
    folder = tmp_path / "certs"
    make_certificates(["alpha"], folder, validity=Validity(datetime.datetime(2020, 1, 1, tzinfo=datetime.timezone.utc),
                                                            datetime.datetime(2020, 2, 1, tzinfo=datetime.timezone.utc)))
    started = time.monotonic()
    # nothing listens there: a connection attempt would retry for 10 s and fail with exit 1, not 2
    result = run_cli("node", "alpha", "--scenario", SCENARIO, "--connect", "tls/127.0.0.1:9", "--tls", str(folder))
    assert result.returncode == 2, result.stderr
    assert f"{folder / 'alpha.pem'}: user alpha: the certificate expired" in result.stderr
    assert time.monotonic() - started < 60
    plain = run_cli("router", "--scenario", SCENARIO, "--listen", "tcp/127.0.0.1:9", "--credentials",
                    str(folder / "none.txt"), "--tls", str(folder))
    assert plain.returncode == 2 and "tls/HOST:PORT" in plain.stderr, plain.stderr



@pytest.mark.parametrize("command", ["node", "router"])
def test_a_missing_certificate_folder_is_named_with_the_fix_before_connecting(tmp_path, command):
    folder = tmp_path / "no-certs"
    where = ("node", "alpha", "--connect", "tls/127.0.0.1:9") if command == "node" else \
        ("router", "--listen", "tls/127.0.0.1:9", "--credentials", str(tmp_path / "none.txt"))
    result = run_cli(*where, "--scenario", SCENARIO, "--tls", str(folder))
    assert result.returncode == 2, result.stderr
    assert f"{folder}: user " in result.stderr and "no such certificate folder" in result.stderr
    assert "simrob certs --scenario S --out DIR" in result.stderr
    assert not folder.exists()

@pytest.fixture(scope="module")
def tls_router(certs, tmp_path_factory):
    """A run's router with --tls on loopback (no run going): yields the stack."""
    scenario = load_scenario(SCENARIO).with_overrides(seed=SEED, ticks=TICKS)
    stack = LocalStack(scenario, tmp_path_factory.mktemp("router"), f"{SCENARIO}-s{SEED}", record=False, tls=certs)
    try:
        stack.start_router()
        yield stack
    finally:
        stack.stop()


def _raw_client(stack: LocalStack, user: str, password: str | None, tls: dict | None) -> ZenohTransport:
    """A session that skips the pre-connect check, as a stranger's own program would."""
    return ZenohTransport(client_config([stack.endpoint], user, password, tls))


def test_a_client_without_a_certificate_or_with_another_cas_cannot_connect(tls_router, certs, tmp_path):
    passwords = Credentials.read(tls_router.secrets).passwords
    with pytest.raises(Exception, match="Unable to connect"):
        _raw_client(tls_router, "alpha", passwords["alpha"], {"root_ca_certificate": str(certs / CA_FILE)})
    make_certificates(["alpha"], tmp_path / "other")
    stranger = {**link_config(tmp_path / "other", "alpha", listening=False),
                "root_ca_certificate": str(certs / CA_FILE)}   # trusts the router, but its own CA is not the run's
    with pytest.raises(Exception, match="Unable to connect"):
        _raw_client(tls_router, "alpha", passwords["alpha"], stranger)
    with pytest.raises(Exception, match="Unable to connect"):   # and a router of another CA is not trusted
        _raw_client(tls_router, "alpha", passwords["alpha"], link_config(tmp_path / "other", "alpha", False))
    honest = connect(tls_router.endpoint, "alpha", tls_router.secrets, tls=certs, timeout_s=WAIT_S)
    honest.close()


def _received(reader: ZenohTransport, keyexpr: str) -> list[bytes]:
    seen: list[bytes] = []
    reader.subscribe(keyexpr, lambda _k, payload: seen.append(bytes(payload)))
    return seen


def _wait_for(seen: list[bytes], payload: bytes, reader: ZenohTransport, put) -> bool:
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        put()
        for _ in range(10):
            reader.loop.drain()
            if payload in seen:
                return True
            time.sleep(0.05)
    return False


def test_a_valid_certificate_with_another_roles_password_cannot_write(tls_router, certs):
    """Two factors: the certificate and the password must name the same user for its writes to pass."""
    passwords = Credentials.read(tls_router.secrets).passwords
    keys = RunKeys(tls_router.run_id)
    key = keys.bb("alpha/count")
    sessions = [connect(tls_router.endpoint, "operator", tls_router.secrets, tls=certs, timeout_s=WAIT_S),
                connect(tls_router.endpoint, "alpha", tls_router.secrets, tls=certs, timeout_s=WAIT_S)]
    try:
        reader, owner = sessions
        seen = _received(reader, key)
        assert _wait_for(seen, b"honest", reader, lambda: owner.put(key, b"honest"))
        mixed = [_raw_client(tls_router, "alpha", passwords["alpha"], link_config(certs, "beta", False)),
                 _raw_client(tls_router, "beta", passwords["beta"], link_config(certs, "alpha", False))]
        sessions += mixed
        for forger in mixed:
            for _ in range(200):
                forger.put(key, b"forged")
        time.sleep(2.0)
        assert _wait_for(seen, b"marker", reader, lambda: owner.put(key, b"marker"))
        assert seen.count(b"forged") == 0, f"{seen.count(b'forged')} forged samples arrived"
    finally:
        for session in sessions:
            session.close()


@pytest.mark.rust
def test_a_tls_run_with_alpha_in_rust_has_the_plain_all_python_fingerprint(certs, tmp_path):
    require_rust_binary()
    fingerprint, _ = run_in_process(tmp_path / "inproc", SCENARIO, SEED, RUST_TICKS)
    out = tmp_path / "tls"
    result = run_cli("run", SCENARIO, "--seed", str(SEED), "--ticks", str(RUST_TICKS), "--tls", str(certs), "--json",
                     "--no-record", "--out", str(out), "--impl", "alpha=rust:counter")
    assert result.returncode == 0, result.stderr[-3000:]
    report = last_json(result.stdout)
    assert report["fingerprint"] == fingerprint and report["forged"] == 0
    logs = out / f"{SCENARIO}-s{SEED}" / "logs"
    assert f"alpha: rust:counter stepped {RUST_TICKS} ticks" in (logs / "alpha.log").read_text()
    assert "listening on tls/127.0.0.1:" in (logs / "router.log").read_text()


def _rust_node(folder: Path, endpoint: str = "tls/127.0.0.1:9", via_cli: bool = False):
    """alpha in Rust with the certificates of `folder`, towards `endpoint` (nothing listens on port 9: a
    connection attempt would retry for 10 s and exit 1, not 2)."""
    args = ["--scenario", SCENARIO, "--connect", endpoint, "--tls", str(folder), "--impl", "rust:counter"]
    if via_cli:
        return run_cli("node", "alpha", *args)
    return subprocess.run([str(rust_binary()), "alpha", *args], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "SIMROB_ROOT": str(REPO)})


@pytest.mark.rust
@pytest.mark.parametrize("via_cli", [False, True], ids=["simrob-node-rs", "simrob-node"])
def test_a_rust_node_with_another_users_certificate_is_refused_before_connecting(tmp_path, via_cli):
    require_rust_binary()
    folder = tmp_path / "certs"
    make_certificates(["alpha", "beta"], folder)
    started = time.monotonic()
    good = _rust_node(folder, endpoint="tcp/127.0.0.1:9", via_cli=via_cli)
    assert good.returncode == 2 and "--connect: tcp/127.0.0.1:9: with --tls every endpoint must be tls/HOST:PORT" \
        in good.stderr, good.stderr
    shutil.copy(cert_path(folder, "beta"), cert_path(folder, "alpha"))
    shutil.copy(key_path(folder, "beta"), key_path(folder, "alpha"))
    another = _rust_node(folder, via_cli=via_cli)
    assert another.returncode == 2, another.stderr
    assert f"{folder / 'alpha.pem'}: user alpha: the certificate is for beta, not for alpha" in another.stderr
    cert_path(folder, "alpha").unlink()
    missing = _rust_node(folder, via_cli=via_cli)
    assert missing.returncode == 2
    assert f"{folder / 'alpha.pem'}: user alpha: the certificate cannot be read" in missing.stderr
    make_certificates(["alpha"], tmp_path / "other")
    shutil.copy(cert_path(tmp_path / "other", "alpha"), cert_path(folder, "alpha"))
    stranger = _rust_node(folder, via_cli=via_cli)
    assert stranger.returncode == 2 and "not signed by the run's CA" in stranger.stderr, stranger.stderr
    assert time.monotonic() - started < 60 * 4

