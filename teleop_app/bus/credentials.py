"""Per-run credentials and access control of the Zenoh link (docs/security.md).

A realtime run issues fresh credentials: one user per process (every role, the launcher, the
dashboard), each with a random password, written as Zenoh's user–password dictionary
(``user:password`` lines) to a file only its owner may read (0600, in a 0700 directory).
Processes get the file's *path* (never a password) and read their own line. Every process
of the run is a Zenoh peer that holds the dictionary: it accepts a link only from a user in it,
so a process without valid credentials cannot join (it can connect to nobody, and nobody of
the run connects to it); and its access control drops what a user publishes under another
user's keys (``teleop/<session>/<user>`` and below belong to ``user``).
"""

from __future__ import annotations

import os
import secrets
import stat
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

from contract.errors import InputError
from teleop_app.bus.mesh import MESH

#: the users of a run: every process role, the launcher and the dashboard
USERS: tuple[str, ...] = (*MESH, "dashboard")
FILE_NAME = "credentials"


class Credentials(NamedTuple):
    """One process's user and password, and the dictionary file they came from."""

    user: str
    password: str
    dictionary: Path


def issue(directory: Path, users: Sequence[str] = USERS) -> Path:
    """Write fresh credentials for ``users`` to ``directory``/credentials (0600; the directory
    is made 0700 if it does not exist) and return the file's path."""
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    path = directory / FILE_NAME
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.writelines(f"{user}:{secrets.token_urlsafe(24)}\n" for user in users)
    return path


def load(path: Path, user: str) -> Credentials:
    """``user``'s credentials from the dictionary at ``path``; InputError when the file is
    missing, readable by others than its owner, or has no line for ``user``."""
    try:
        mode = path.stat().st_mode
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"--credentials {path}: {exc.strerror or exc}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise InputError(f"--credentials {path}: readable by others (mode "
                         f"{stat.S_IMODE(mode):o}); it must be 0600")
    for line in text.splitlines():
        name, sep, password = line.partition(":")
        if sep and name == user and password:
            return Credentials(user, password, path)
    raise InputError(f"--credentials {path}: no credentials for {user!r}")


def access_control(session: str, users: Sequence[str] = USERS) -> dict[str, Any]:
    """Zenoh's access-control section of a run's process: a message that user ``u`` puts (or a
    liveliness token it declares) under another user's keys ``teleop/<session>/<v>/**`` is
    dropped on arrival; everything else is allowed (the link itself is authenticated).

    Zenoh knows the remote's user on the links it accepted (the opener authenticates to the
    acceptor, not the other way round), so each process checks what arrives on the links
    others opened to it (docs/security.md)."""
    prefix = f"teleop/{session}/"
    rules, subjects, policies = [], [], []
    for user in users:
        others = [v for v in users if v != user]
        rules.append({"id": f"not as {user}", "permission": "deny", "flows": ["ingress"],
                      "messages": ["put", "delete", "liveliness_token"],
                      "key_exprs": [k for v in others for k in (prefix + v, prefix + v + "/**")]})
        subjects.append({"id": f"user {user}", "usernames": [user]})
        policies.append({"rules": [f"not as {user}"], "subjects": [f"user {user}"]})
    return {"enabled": True, "default_permission": "allow", "rules": rules,
            "subjects": subjects, "policies": policies}
