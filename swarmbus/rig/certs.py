"""Make a lab certificate authority and host certificates for TLS and mutual TLS between swarmbus hosts.

    swarmbus certs certs --host microscope=10.0.0.1,microscope.lab --host planner=10.0.0.2

writes ``certs/ca.pem`` and ``certs/ca.key`` (the lab CA; made once, reused on later calls so hosts can be
added) and for every host ``certs/NAME.pem`` and ``certs/NAME.key``: an ECDSA P-256 key and a certificate
signed by the CA whose subject alternative names are the host's addresses and DNS names (the name a peer
dials must be among them, Zenoh checks it) and whose key usage allows both server and client
authentication, so the same pair serves as listen and connect certificate under mutual TLS.

Keep ``ca.key`` off the rig (it signs new hosts); copy ``ca.pem`` and a host's own pair to each machine.
Needs the ``cryptography`` package (``pip install 'swarmbus[tls]'``).
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from swarmbus.contract.errors import SwarmbusError

try:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
except ImportError as exc:  # an optional extra: the command says which one to install
    raise SwarmbusError("making certificates needs the cryptography package: pip install 'swarmbus[tls]'.") from exc


@dataclass
class Authority:
    """The lab CA: its certificate and private key."""

    cert: x509.Certificate
    key: ec.EllipticCurvePrivateKey


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "swarmbus lab"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _write_cert(path: Path, cert: x509.Certificate) -> None:
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def make_ca(out: Path, name: str = "swarmbus lab CA", days: int = 3650) -> Authority:
    """A new self-signed CA written to ``out/ca.pem`` and ``out/ca.key``."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.UTC)
    cert = (x509.CertificateBuilder().subject_name(_name(name)).issuer_name(_name(name))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
            .sign(key, hashes.SHA256()))
    out.mkdir(parents=True, exist_ok=True)
    _write_key(out / "ca.key", key)
    _write_cert(out / "ca.pem", cert)
    return Authority(cert, key)


def load_ca(out: Path) -> Authority:
    """The CA kept in ``out/ca.pem`` and ``out/ca.key``."""
    cert = x509.load_pem_x509_certificate((out / "ca.pem").read_bytes())
    key = serialization.load_pem_private_key((out / "ca.key").read_bytes(), password=None)
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise SystemExit(f"{out / 'ca.key'}: not an EC key made by this tool.")
    return Authority(cert, key)


def _san(entry: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(entry))
    except ValueError:
        return x509.DNSName(entry)


def make_host_cert(out: Path, ca: Authority, host: str, names: list[str], days: int = 825) -> Path:
    """``out/HOST.pem`` and ``out/HOST.key``: a certificate for ``names`` (addresses or DNS names) signed by ``ca``."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.UTC)
    sans = [_san(n) for n in dict.fromkeys([host, *names])]
    cert = (x509.CertificateBuilder().subject_name(_name(host)).issuer_name(ca.cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName(sans), critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=False, crl_sign=False,
                                         content_commitment=False, key_encipherment=False, data_encipherment=False,
                                         key_agreement=True, encipher_only=False, decipher_only=False), critical=True)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca.key.public_key()), critical=False)
            .sign(ca.key, hashes.SHA256()))
    _write_key(out / f"{host}.key", key)
    _write_cert(out / f"{host}.pem", cert)
    return out / f"{host}.pem"


def parse_host(text: str) -> tuple[str, list[str]]:
    """``NAME=addr,addr,...`` as (name, [addresses]); the name itself is always a DNS entry."""
    name, _, rest = text.partition("=")
    if not name or "/" in name:
        raise SwarmbusError(f"--host {text!r}: expected NAME=ADDRESS[,ADDRESS...], e.g. planner=10.0.0.2,planner.lab")
    return name, [a.strip() for a in rest.split(",") if a.strip()]
