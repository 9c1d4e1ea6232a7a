"""Zenoh user-password authentication for a rig's hub and its own nodes.

With ``[zenoh.transport.auth.usrpwd]`` holding ``user`` and ``dictionary_file`` (lines ``user:password``), a
hub accepts only sessions that present a user and password of that file; Zenoh refuses every other
connection. The password of the rig's ``user`` is read from the file, never written in the profile, and
handed to the host's own nodes (and to ``swarmbus status``) in their session settings. Zenoh's
``access_control`` table (see profiles/rig/secured.toml) then says what each user may do, so a read-only
user can watch the rig but not command it. The dictionary path is relative to the profile's folder.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from swarmbus.contract.errors import SwarmbusError


def usrpwd_table(settings: dict[str, Any]) -> dict[str, Any]:
    """The ``transport.auth.usrpwd`` table of hub settings (empty when there is none)."""
    return settings.get("transport", {}).get("auth", {}).get("usrpwd", {}) or {}


def resolve_usrpwd(settings: dict[str, Any], base_dir: Path, where: str) -> tuple[dict[str, Any], dict[str, str] | None]:
    """Hub settings with the dictionary path made absolute and the user's password filled in from it, and
    the credentials (``{user, password}``) the host's own nodes present; None when authentication is off."""
    table = usrpwd_table(settings)
    if not table:
        return settings, None
    user = table.get("user")
    if not isinstance(user, str) or not user:
        raise SwarmbusError(f"{where}: [zenoh.transport.auth.usrpwd] needs user = \"NAME\", the user this rig's hub "
                            f"and nodes authenticate as.")
    fixed = copy.deepcopy(settings)
    auth = fixed["transport"]["auth"]["usrpwd"]
    password = table.get("password")
    dictionary = table.get("dictionary_file")
    if isinstance(dictionary, str) and dictionary:
        path = Path(dictionary) if Path(dictionary).is_absolute() else (base_dir / dictionary).resolve()
        auth["dictionary_file"] = str(path)
        if password is None:
            password = _password_of(path, user, where)
    if not isinstance(password, str) or not password:
        raise SwarmbusError(f"{where}: no password for usrpwd user {user!r}: add a line {user}:PASSWORD to the "
                            f"dictionary_file (keep it readable by the rig's account only).")
    auth["password"] = password
    return fixed, {"user": user, "password": password}


def _password_of(path: Path, user: str, where: str) -> str:
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise SwarmbusError(f"{where}: cannot read the usrpwd dictionary_file {path}: {exc.strerror}.") from None
    for line in lines:
        name, sep, password = line.strip().partition(":")
        if sep and name == user:
            return password
    raise SwarmbusError(f"{where}: the usrpwd dictionary_file {path} has no line for user {user!r} "
                        f"(lines are user:password).")


def with_credentials(settings: dict[str, Any], credentials: dict[str, str] | None) -> dict[str, Any]:
    """Client session settings that authenticate with ``credentials`` (unchanged when there are none)."""
    if not credentials:
        return settings
    out = copy.deepcopy(settings)
    out.setdefault("transport", {}).setdefault("auth", {})["usrpwd"] = dict(credentials)
    return out
