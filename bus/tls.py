"""TLS with mutual authentication for a run's links: a per-run CA, one certificate per user, and the
Zenoh `transport/link/tls` config of the router and of a client.

A certificate folder (made by `simrob certs`) holds `ca.pem` (the run's root certificate) and, for every
user, `<user>.pem` (its certificate, common name = the user) and `<user>.key` (its private key, PEM).
The CA's own key is not kept: the folder can prove identities, not make new ones. Every file is 0600.
"""
from __future__ import annotations

import datetime
import ipaddress
from dataclasses import dataclass
from pathlib import Path

from bus.errors import ScenarioError

CA_FILE = "ca.pem"
DEFAULT_ROUTER_HOSTS = ("localhost", "127.0.0.1")
DEFAULT_VALID_DAYS = 30
FIX = "make the run's certificates with `simrob certs --scenario S --out DIR` and pass --tls DIR"


def cert_path(folder: Path, user: str) -> Path:
    return folder / f"{user}.pem"


def key_path(folder: Path, user: str) -> Path:
    return folder / f"{user}.key"


def _utc_now() -> datetime.datetime:
    return datetime.datetime.now(datetime.timezone.utc)


def _name(common_name: str):
    from cryptography import x509
    from cryptography.x509.oid import NameOID
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "simrob"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _write_private(path: Path, data: bytes) -> None:
    """Write `data` to `path` readable by its owner only (made 0600 before a byte is written)."""
    path.unlink(missing_ok=True)
    path.touch(mode=0o600)
    path.chmod(0o600)
    path.write_bytes(data)


@dataclass(frozen=True)
class Validity:
    """When the certificates are valid: [not_before, not_after] in UTC."""

    not_before: datetime.datetime
    not_after: datetime.datetime

    @staticmethod
    def days_from_now(days: float) -> "Validity":
        now = _utc_now()
        return Validity(now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days))


def make_certificates(users: list[str], out: Path, router_hosts: tuple[str, ...] = DEFAULT_ROUTER_HOSTS,
                      validity: Validity | None = None, ca_name: str = "simrob run CA") -> list[str]:
    """A new CA and one certificate per user in `out` (0700; files 0600); returns the users, sorted.
    The router's certificate names `router_hosts` (DNS names or IP addresses) so that clients can check
    they reached the router they asked for; every other certificate is a client certificate."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID

    from bus.acl import ROUTER_USER

    validity = validity or Validity.days_from_now(DEFAULT_VALID_DAYS)
    out.mkdir(parents=True, exist_ok=True)
    out.chmod(0o700)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_cert = (x509.CertificateBuilder().subject_name(_name(ca_name)).issuer_name(_name(ca_name))
               .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(validity.not_before).not_valid_after(validity.not_after)
               .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
               .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False, key_encipherment=False,
                                            data_encipherment=False, key_agreement=False, key_cert_sign=True,
                                            crl_sign=True, encipher_only=False, decipher_only=False), critical=True)
               .sign(ca_key, hashes.SHA256()))
    _write_private(out / CA_FILE, ca_cert.public_bytes(serialization.Encoding.PEM))
    for user in sorted(set(users)):
        key = ec.generate_private_key(ec.SECP256R1())
        is_router = user == ROUTER_USER
        names = [x509.IPAddress(ipaddress.ip_address(h)) if _is_ip(h) else x509.DNSName(h)
                 for h in (router_hosts if is_router else ())] or [x509.DNSName(f"{user}.simrob")]
        usage = ExtendedKeyUsageOID.SERVER_AUTH if is_router else ExtendedKeyUsageOID.CLIENT_AUTH
        cert = (x509.CertificateBuilder().subject_name(_name(user)).issuer_name(ca_cert.subject)
                .public_key(key.public_key()).serial_number(x509.random_serial_number())
                .not_valid_before(validity.not_before).not_valid_after(validity.not_after)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(x509.SubjectAlternativeName(names), critical=False)
                .add_extension(x509.ExtendedKeyUsage([usage]), critical=False)
                .sign(ca_key, hashes.SHA256()))
        _write_private(cert_path(out, user), cert.public_bytes(serialization.Encoding.PEM))
        _write_private(key_path(out, user), key.private_bytes(serialization.Encoding.PEM,
                                                              serialization.PrivateFormat.PKCS8,
                                                              serialization.NoEncryption()))
    return sorted(set(users))


def _is_ip(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
    except ValueError:
        return False
    return True


def _read(path: Path, user: str, what: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise ScenarioError(str(path), f"user {user}", f"the {what} cannot be read ({exc.strerror or exc})", FIX) from exc


def check_certificate(folder: Path, user: str, now: datetime.datetime | None = None) -> None:
    """Raise ScenarioError (naming the file and the user) unless `folder` holds a certificate for `user`
    that the folder's CA signed, that is valid now, and whose key is beside it."""
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    now = now or _utc_now()
    if not folder.is_dir():
        raise ScenarioError(str(folder), f"user {user}", "no such certificate folder" if not folder.exists()
                            else "not a folder (--tls takes the folder of `simrob certs`)", FIX)
    ca_file, cert_file, key_file = folder / CA_FILE, cert_path(folder, user), key_path(folder, user)
    try:
        ca = x509.load_pem_x509_certificate(_read(ca_file, user, "root certificate"))
    except ValueError as exc:
        raise ScenarioError(str(ca_file), f"user {user}", f"not a PEM certificate ({exc})", FIX) from exc
    try:
        cert = x509.load_pem_x509_certificate(_read(cert_file, user, "certificate"))
    except ValueError as exc:
        raise ScenarioError(str(cert_file), f"user {user}", f"not a PEM certificate ({exc})", FIX) from exc
    names = [a.value for a in cert.subject.get_attributes_for_oid(x509.oid.NameOID.COMMON_NAME)]
    if names != [user]:
        raise ScenarioError(str(cert_file), f"user {user}", f"the certificate is for {', '.join(map(str, names)) or 'nobody'}, "
                                                  f"not for {user}", f"use {user}'s own certificate; {FIX}")
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, Exception) as exc:  # noqa: BLE001 - InvalidSignature has no common base
        raise ScenarioError(str(cert_file), f"user {user}", f"not signed by the run's CA in {ca_file} ({type(exc).__name__})",
                            f"take the certificate and {CA_FILE} from the same `simrob certs` folder") from exc
    for path, c in ((cert_file, cert), (ca_file, ca)):
        if now > c.not_valid_after_utc:
            raise ScenarioError(str(path), f"user {user}", f"the certificate expired at {c.not_valid_after_utc:%Y-%m-%d %H:%M} UTC",
                                f"make new ones: {FIX}")
        if now < c.not_valid_before_utc:
            raise ScenarioError(str(path), f"user {user}", f"the certificate is valid only from "
                                                 f"{c.not_valid_before_utc:%Y-%m-%d %H:%M} UTC", "check the clock")
    try:
        key = serialization.load_pem_private_key(_read(key_file, user, "private key"), password=None)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(str(key_file), f"user {user}", f"not an unencrypted PEM private key ({exc})", FIX) from exc
    if key.public_key().public_bytes(serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo) != \
            cert.public_key().public_bytes(serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo):
        raise ScenarioError(str(key_file), f"user {user}", f"this key does not belong to the certificate {cert_file}", FIX)


def link_config(folder: Path, user: str, listening: bool) -> dict:
    """The `transport/link/tls` object of `user` (checked first): the router listens with its certificate
    and asks every client for one (mTLS); a client checks the router's name and shows its own."""
    check_certificate(folder, user)
    files = {"root_ca_certificate": str((folder / CA_FILE).resolve()), "enable_mtls": True}
    side = "listen" if listening else "connect"
    files[f"{side}_certificate"] = str(cert_path(folder, user).resolve())
    files[f"{side}_private_key"] = str(key_path(folder, user).resolve())
    if not listening:
        files["verify_name_on_connect"] = True
    return files


def require_tls_endpoints(endpoints: list[str], where: str) -> None:
    """With --tls every endpoint must be a tls/ one (a tcp/ link would carry the run in clear)."""
    for endpoint in endpoints:
        if not endpoint.startswith("tls/"):
            raise ScenarioError(where, endpoint, "with --tls every endpoint must be tls/HOST:PORT",
                                f"write tls/{endpoint.partition('/')[2] or endpoint}")
