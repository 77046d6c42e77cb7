"""The compiled extension (scara_mtp._scara, built by _build.py) and status helpers."""

from __future__ import annotations

try:
    from ._scara import ffi, lib
except ImportError as err:  # pragma: no cover - a message for people, not a code path to test
    raise ImportError(
        f"scara_mtp: the C extension is not built ({err}); in the repository run `make py` "
        "(or `make deps`), elsewhere `pip install tools/scara_mtp`") from err

STATUS_NAMES = {
    getattr(lib, n): n for n in (
        "SCARA_OK", "SCARA_E_ARG", "SCARA_E_NONFINITE", "SCARA_E_UNREACHABLE", "SCARA_E_SINGULAR",
        "SCARA_E_CAPACITY", "SCARA_E_PATH", "SCARA_E_FORMAT", "SCARA_E_VERSION",
        "SCARA_E_TRUNCATED", "SCARA_E_CRC", "SCARA_E_RANGE", "SCARA_E_IO", "SCARA_E_INFEASIBLE",
        "SCARA_E_NOT_CONVERGED", "SCARA_E_INTERNAL")
}


def status_name(code: int) -> str:
    """"SCARA_E_FORMAT" for lib.SCARA_E_FORMAT; "status N" for a value the enum lacks."""
    return STATUS_NAMES.get(code, f"status {code}")


def status_text(code: int) -> str:
    """The C library's own description (scara_status_str)."""
    return ffi.string(lib.scara_status_str(code)).decode()


def cstr(chars) -> str:
    """A NUL-terminated char array of a struct as str (UTF-8, undecodable bytes replaced)."""
    return ffi.string(chars).decode("utf-8", "replace")

__all__ = ["ffi", "lib", "status_name", "status_text", "cstr"]
