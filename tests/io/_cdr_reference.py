"""Frozen reference: ``stereoviz/io/cdr_encode.py`` as it was before the compiled encoder
(commit 3e67850), closure per field, kept verbatim below this docstring so tests can prove the
compiled encoder writes the same bytes and raises the same errors. Do not "fix" it.

Original docstring: CDR (XCDR1, little-endian) serialisation of plain message dicts, compiled
from ``.msg`` specs.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping
from numbers import Integral, Real
from typing import Any

import numpy as np

from stereoviz.errors import RecordingError
from stereoviz.io.msgdefs import FieldType, message_spec, normalize_type_name

_HEADER = b"\x00\x01\x00\x00"

Writer = Callable[[bytearray, Any], None]


class _FieldError(Exception):
    """Raised inside the compiled writers; ``path`` grows while the error propagates out."""

    def __init__(self, detail: str) -> None:
        super().__init__(detail)
        self.detail = detail
        self.path: list[str] = []


# name -> (struct format, size, numpy dtype, kind)
_PRIMITIVES: dict[str, tuple[str, int, str, str]] = {
    "bool": ("<?", 1, "?", "bool"),
    "byte": ("<B", 1, "u1", "int"),
    "char": ("<B", 1, "u1", "int"),  # ROS 2: char is an alias of uint8
    "int8": ("<b", 1, "i1", "int"),
    "uint8": ("<B", 1, "u1", "int"),
    "int16": ("<h", 2, "<i2", "int"),
    "uint16": ("<H", 2, "<u2", "int"),
    "int32": ("<i", 4, "<i4", "int"),
    "uint32": ("<I", 4, "<u4", "int"),
    "int64": ("<q", 8, "<i8", "int"),
    "uint64": ("<Q", 8, "<u8", "int"),
    "float32": ("<f", 4, "<f4", "float"),
    "float64": ("<d", 8, "<d", "float"),
}

_UINT32 = struct.Struct("<I")


def _pad(out: bytearray, align: int) -> None:
    rem = (len(out) - 4) % align
    if rem:
        out += b"\x00" * (align - rem)


def _describe(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"ndarray of dtype {value.dtype} and shape {value.shape}"
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 40 else text[:37] + '...'}"


def _check_count(ftype: FieldType, count: int) -> None:
    if ftype.array == "fixed" and count != ftype.length:
        raise _FieldError(f"expected exactly {ftype.length} elements, found {count}")
    if ftype.array == "bounded" and ftype.length is not None and count > ftype.length:
        raise _FieldError(f"expected at most {ftype.length} elements, found {count}")


def _write_count(out: bytearray, ftype: FieldType, count: int) -> None:
    if ftype.array != "fixed":
        _pad(out, 4)
        out += _UINT32.pack(count)


# --- scalars -------------------------------------------------------------------------------


def _scalar_writer(base: str, string_bound: int | None) -> Writer:
    if base == "string":

        def write_string(out: bytearray, value: Any) -> None:
            if not isinstance(value, str):
                raise _FieldError(f"expected str, found {_describe(value)}")
            data = value.encode("utf-8")
            if b"\x00" in data:
                raise _FieldError("expected a string without NUL characters")
            if string_bound is not None and len(data) > string_bound:
                raise _FieldError(f"expected at most {string_bound} bytes, found {len(data)}")
            _pad(out, 4)
            out += _UINT32.pack(len(data) + 1)
            out += data
            out += b"\x00"

        return write_string
    if base == "wstring":
        raise RecordingError("wstring fields are not supported by the CDR encoder")
    fmt, size, dtype, kind = _PRIMITIVES[base]
    packer = struct.Struct(fmt).pack
    if kind == "int":
        info = np.iinfo(dtype)
        lo, hi = int(info.min), int(info.max)

        def write_int(out: bytearray, value: Any) -> None:
            if not isinstance(value, (Integral, np.integer, np.bool_)):
                raise _FieldError(f"expected an integer ({base}), found {_describe(value)}")
            v = int(value)
            if not lo <= v <= hi:
                raise _FieldError(f"expected {base} in [{lo}, {hi}], found {v}")
            if size > 1:
                _pad(out, size)
            out += packer(v)

        return write_int
    if kind == "float":

        def write_float(out: bytearray, value: Any) -> None:
            if not isinstance(value, (Real, np.integer, np.floating)) or isinstance(value, bool):
                raise _FieldError(f"expected a number ({base}), found {_describe(value)}")
            v = float(value)
            if base == "float32" and math.isfinite(v) and abs(v) > 3.4028234663852886e38:
                raise _FieldError(f"expected a float32 value, found {v} (out of range)")
            _pad(out, size)
            out += packer(v)

        return write_float

    def write_bool(out: bytearray, value: Any) -> None:
        if isinstance(value, (bool, np.bool_)) or (isinstance(value, Integral) and value in (0, 1)):
            out += b"\x01" if value else b"\x00"
            return
        raise _FieldError(f"expected a bool, found {_describe(value)}")

    return write_bool


# --- primitive arrays ----------------------------------------------------------------------


def _as_numeric_array(value: Any, base: str) -> np.ndarray:
    """``value`` as a 1-D little-endian array of ``base``, refusing lossy conversions."""
    _, _, dtype, kind = _PRIMITIVES[base]
    if isinstance(value, (bytes, bytearray, memoryview)) and base in ("uint8", "byte", "char"):
        return np.frombuffer(value, dtype=np.uint8)
    if isinstance(value, np.ndarray):
        arr = value
    elif isinstance(value, (list, tuple)):
        if kind == "int" and any(isinstance(v, float) for v in value):
            raise _FieldError(f"expected integers ({base}[]), found a float element")
        try:
            arr = np.asarray(value)
        except (ValueError, TypeError) as err:
            raise _FieldError(f"expected a sequence of numbers ({base}[]): {err}") from None
        if arr.size == 0:
            arr = arr.astype(dtype)
    else:
        raise _FieldError(f"expected a 1-D array or sequence ({base}[]), found {_describe(value)}")
    if arr.ndim != 1:
        raise _FieldError(f"expected a 1-D array ({base}[]), found shape {arr.shape}")
    src = arr.dtype.kind
    if kind == "bool":
        if src != "b":
            raise _FieldError(f"expected bools (bool[]), found dtype {arr.dtype}")
    elif kind == "int":
        if src not in "biu":
            raise _FieldError(f"expected integers ({base}[]), found dtype {arr.dtype}")
        if arr.size and arr.dtype != np.dtype(dtype):
            info = np.iinfo(dtype)
            lo, hi = int(arr.min()), int(arr.max())
            if lo < info.min or hi > info.max:
                raise _FieldError(
                    f"expected {base} values in [{info.min}, {info.max}], found [{lo}, {hi}]"
                )
    elif src not in "biuf":
        raise _FieldError(f"expected numbers ({base}[]), found dtype {arr.dtype}")
    return np.ascontiguousarray(arr, dtype=dtype)


def _primitive_array_writer(ftype: FieldType) -> Writer:
    base = ftype.base
    if base in ("string", "wstring"):
        element = _scalar_writer(base, ftype.string_bound)

        def write_strings(out: bytearray, value: Any) -> None:
            if isinstance(value, str) or not isinstance(value, (list, tuple)):
                raise _FieldError(f"expected a list of str, found {_describe(value)}")
            _check_count(ftype, len(value))
            _write_count(out, ftype, len(value))
            for i, item in enumerate(value):
                try:
                    element(out, item)
                except _FieldError as err:
                    err.path.insert(0, f"[{i}]")
                    raise

        return write_strings
    size = _PRIMITIVES[base][1]

    def write_array(out: bytearray, value: Any) -> None:
        arr = _as_numeric_array(value, base)
        _check_count(ftype, arr.size)
        _write_count(out, ftype, arr.size)
        if arr.size:
            if size > 1:
                _pad(out, size)
            out += arr.tobytes()

    return write_array


# --- messages ------------------------------------------------------------------------------


_PLANS: dict[str, tuple[tuple[str, Writer], ...]] = {}


def _message_writer(type_name: str) -> Writer:
    full = normalize_type_name(type_name)
    plan = _plan(full)  # eager: an unknown nested type fails when the encoder is built

    def write_message(out: bytearray, value: Any) -> None:
        if not isinstance(value, Mapping):
            raise _FieldError(f"expected a dict for {full}, found {_describe(value)}")
        if not plan:
            out += b"\x00"  # an empty message is serialised as one uint8, as rosidl does
        for name, writer in plan:
            try:
                field_value = value[name]
            except KeyError:
                missing = _FieldError(f"is missing (required by {full})")
                missing.path.append(name)
                raise missing from None
            try:
                writer(out, field_value)
            except _FieldError as err:
                err.path.insert(0, name)
                raise
        if len(value) != len(plan):
            names = {n for n, _ in plan}
            extra = sorted(str(k) for k in value if k not in names)
            if extra:
                unexpected = _FieldError(f"is not a field of {full}")
                unexpected.path.append(extra[0])
                raise unexpected

    return write_message


def _field_writer(ftype: FieldType) -> Writer:
    if ftype.is_primitive:
        if ftype.array:
            return _primitive_array_writer(ftype)
        return _scalar_writer(ftype.base, ftype.string_bound)
    element = _message_writer(ftype.base)
    if not ftype.array:
        return element

    def write_messages(out: bytearray, value: Any) -> None:
        if not isinstance(value, (list, tuple)):
            raise _FieldError(
                f"expected a list of dicts ({ftype.base}[]), found {_describe(value)}"
            )
        _check_count(ftype, len(value))
        _write_count(out, ftype, len(value))
        for i, item in enumerate(value):
            try:
                element(out, item)
            except _FieldError as err:
                err.path.insert(0, f"[{i}]")
                raise

    return write_messages


def _plan(type_name: str) -> tuple[tuple[str, Writer], ...]:
    plan = _PLANS.get(type_name)
    if plan is None:
        spec = message_spec(type_name)
        plan = tuple((f.name, _field_writer(f.type)) for f in spec.fields)
        _PLANS[type_name] = plan
    return plan


def _join_path(parts: list[str]) -> str:
    text = ""
    for part in parts:
        text += part if part.startswith("[") or not text else f".{part}"
    return text


class MessageEncoder:
    """Serialises dicts of one message type to CDR bytes.

    ``MessageEncoder("sensor_msgs/msg/LaserScan").encode(msg)`` → ``bytes``, starting with the
    4-byte encapsulation header. Raises ``RecordingError`` for an unknown type (at construction)
    or a missing, unexpected or mistyped field (at ``encode``), naming the field's path.
    """

    def __init__(self, type_name: str) -> None:
        self.type_name = normalize_type_name(type_name)
        self._write = _message_writer(self.type_name)

    def encode(self, message: Mapping[str, Any], *, where: str = "") -> bytes:
        """CDR bytes of ``message``; ``where`` (e.g. ``"topic '/scan'"``) prefixes errors."""
        out = bytearray(_HEADER)
        try:
            self._write(out, message)
        except _FieldError as err:
            prefix = f"{where} ({self.type_name})" if where else self.type_name
            if err.path:
                field = _join_path(err.path)
                raise RecordingError(f"{prefix}: field '{field}' {err.detail}") from None
            raise RecordingError(f"{prefix}: {err.detail}") from None
        return bytes(out)


def encode_message(type_name: str, message: Mapping[str, Any]) -> bytes:
    """One-shot ``MessageEncoder(type_name).encode(message)``."""
    return MessageEncoder(type_name).encode(message)


__all__ = ["MessageEncoder", "encode_message"]
