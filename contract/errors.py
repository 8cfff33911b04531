"""The product's errors: one root, :class:`TeleopError`, and the exit code of each.

The command line maps an error to its exit code here and nowhere else
(:func:`exit_code_of`): 0 ok, 1 an ``[expect]`` check failed, 2 invalid input (the message
names the file, the key and what is wrong), 3 a runtime fault (the message names the node),
130 the run was interrupted.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any


class ExitCode(IntEnum):
    """``teleop``'s exit codes (a contract users script against)."""

    OK = 0
    EXPECTATIONS = 1
    INPUT = 2
    FAULT = 3
    INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a run stopped by Ctrl-C


class TeleopError(Exception):
    """Root of every error the product raises on purpose."""

    exit_code: ExitCode = ExitCode.FAULT


class InputError(TeleopError):
    """Invalid user input (scenario, CLI): exit 2, naming the file, the key and the reason."""

    exit_code = ExitCode.INPUT


class TraceError(InputError, ValueError):
    """An invalid operator trace; the message names the CSV line or the keyframe."""


class ParamError(InputError, ValueError):
    """A config value a part rejects: ``object.size: 0.5 must be <= 0.08``.

    ``owner`` is the config class, ``field`` the field (None: the config as a whole), ``item``
    a part of the value (``[0]``), ``reason`` what is wrong. The message starts with the
    class's ``LABEL`` (a ClassVar; default: the class name).
    """

    def __init__(self, cfg: Any, field: str | None, reason: str, item: str = "") -> None:
        self.owner: type = cfg if isinstance(cfg, type) else type(cfg)
        self.field, self.reason, self.item = field, reason, item
        label = getattr(self.owner, "LABEL", self.owner.__name__)
        self.where = label if field is None else f"{label}.{field}{item}"
        super().__init__(f"{self.where}: {reason}")


class DecodeError(TeleopError, ValueError):
    """A payload that is not a valid message of this schema (dropped and counted, never
    fatal). ``reason`` is the kind of fault without the payload's values, the same for every
    payload refused for it (what receivers count by); the message adds the details."""

    def __init__(self, message: str, reason: str | None = None) -> None:
        super().__init__(message)
        self.reason = message if reason is None else reason


class DeviceError(TeleopError, RuntimeError):
    """A device used before ``open()`` or after ``close()``, or refusing a command."""


class Unreachable(TeleopError, ValueError):
    """A position outside the delta mechanism's reachable set."""


def exit_code_of(exc: BaseException) -> ExitCode:
    """The exit code for ``exc``: its class's :attr:`TeleopError.exit_code`, else a fault."""
    return exc.exit_code if isinstance(exc, TeleopError) else ExitCode.FAULT
