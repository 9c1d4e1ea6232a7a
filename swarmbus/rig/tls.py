"""What the doctor reads in a hub's TLS settings: endpoints, addresses and the certificates themselves.

Zenoh reads ``transport.link.tls`` (``root_ca_certificate``, ``listen_certificate``, ``listen_private_key``,
``connect_certificate``, ``connect_private_key``, ``enable_mtls``, ``verify_name_on_connect``) for every
``tls/`` endpoint; :mod:`swarmbus.config.zenoh` makes the profile's relative paths absolute.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
from dataclasses import dataclass
from pathlib import Path


def endpoint_parts(endpoint: str) -> tuple[str, str, int | None]:
    """(protocol, address, port) of a Zenoh endpoint such as ``tls/10.0.0.1:7448#iface=eth0``."""
    proto, _, rest = endpoint.partition("/")
    rest = rest.split("#", 1)[0].split("?", 1)[0]
    addr, _, port = rest.rpartition(":")
    return proto, addr.strip("[]"), int(port) if port.isdigit() else None


def is_loopback(address: str) -> bool:
    """Whether an endpoint address stays on this machine."""
    if address == "localhost":
        return True
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


@dataclass
class CertInfo:
    """What matters about one certificate file for a rig."""

    path: Path
    subject: str
    names: list[str]
    not_after: dt.datetime
    is_ca: bool
    issuer: str


def read_cert(path: Path) -> CertInfo:
    """The subject, alternative names, expiry and CA flag of a PEM certificate."""
    from cryptography import x509

    cert = x509.load_pem_x509_certificate(path.read_bytes())
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        names = [str(n) for n in san.get_values_for_type(x509.DNSName)] + \
                [str(n) for n in san.get_values_for_type(x509.IPAddress)]
    except x509.ExtensionNotFound:
        names = []
    try:
        is_ca = bool(cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca)
    except x509.ExtensionNotFound:
        is_ca = False
    return CertInfo(path, cert.subject.rfc4514_string(), names, cert.not_valid_after_utc, is_ca,
                    cert.issuer.rfc4514_string())


def verify_signed_by(cert_path: Path, ca_path: Path) -> str:
    """Empty when ``cert_path`` is signed by the CA in ``ca_path``, else why not."""
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature

    cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    ca = x509.load_pem_x509_certificate(ca_path.read_bytes())
    if cert.issuer != ca.subject:
        return f"it was issued by {cert.issuer.rfc4514_string()}, not by the CA {ca.subject.rfc4514_string()}"
    try:
        cert.verify_directly_issued_by(ca)
    except (InvalidSignature, ValueError, TypeError):
        return "its signature does not verify against the CA: another CA of the same name signed it"
    return ""


def key_matches(cert_path: Path, key_path: Path) -> bool:
    """Whether the private key in ``key_path`` belongs to the certificate in ``cert_path``."""
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    fmt = (serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo)
    return cert.public_key().public_bytes(*fmt) == key.public_key().public_bytes(*fmt)
