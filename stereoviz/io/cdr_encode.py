"""CDR (XCDR1, little-endian) serialisation of plain message dicts, compiled from ``.msg`` specs.

The wire format is the one rmw_fastrtps and rosbag2 use: a 4-byte encapsulation header
``00 01 00 00``, then the fields in definition order, each primitive aligned to its own size
(counted from the end of the header), strings as ``uint32 length+1`` + UTF-8 + NUL, sequences as
``uint32 count`` + elements, fixed arrays without a count, nested messages inline.

Why not mcap_ros2's serializer: it fills a missing field with a default without a word and packs
numeric arrays one element at a time in Python. Here every field must be present (a missing,
unexpected or mistyped field is a ``RecordingError`` naming its path), and numeric arrays go
through numpy in one copy (a 1000x1000 OccupancyGrid encodes in milliseconds).

Accepted Python values: ints, floats, bools and str for scalars; for ``uint8[]``/``byte[]``
bytes, bytearray, memoryview, a 1-D uint8 array or a sequence of ints; for other numeric arrays a
1-D numpy array or a sequence of numbers; lists (or tuples) of dicts for arrays of messages.

Two paths give the same bytes (tests compare them with a frozen copy of the first version):

* the **compiled** path (:class:`_Compiler`): Python source generated once per message type,
  like :mod:`stereoviz.io.cdr_decode`'s readers. Nested messages are inlined; consecutive
  fixed-size primitives (a string's length and NUL, a sequence's count and the padding before
  them included) are packed by one precompiled ``struct.Struct.pack``; every alignment the
  spec fixes is a constant, the others one table lookup on ``len(out)``; numeric arrays are
  appended from their buffer; arrays of fixed-layout messages (``Point2[]``) are packed one
  ``pack`` per element with their checks inline. It takes the values as the pipeline makes
  them (exact ``dict``/``list``/``tuple``, ``int``/``float``/``bool``/``str`` and numpy
  scalars, ``bytes``, 1-D arrays of the field's own dtype; other array inputs are converted by
  the checked path's converter) and gives up on anything else by raising;
* the **checked** path (closures per field, the original implementation): takes every value
  the module accepts and names the path of a bad field. It runs when the compiled path gives
  up, so errors, and the bytes of unusual inputs (a ``Mapping`` that is not a dict, a
  ``Fraction``, ``0``/``1`` for a bool), are exactly what they always were.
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
    """Raised inside the checked path's writers; ``path`` grows while the error propagates."""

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


# --- the checked path: one closure per field, every value checked ---------------------------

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


# --- the compiled path: generated source per message type ----------------------------------


class _Slow(Exception):
    """Raised by compiled code for a value it does not take as is: the checked path decides."""


def _scalar_types(codes: str) -> frozenset[type]:
    return frozenset(np.dtype(c).type for c in codes)


_NP_INTS = _scalar_types("bBhHiIlLqQ")
#: Exact types the compiled path packs without a look, per kind; each is a subset of what the
#: checked path accepts, and ``struct`` packs it to the same bytes (ints are range-checked by
#: ``struct`` itself, which raises). Other types (``np.bool_`` for an int, a ``Fraction``,
#: ``np.float16``, whose comparison with the float32 limit overflows…) take the checked path.
_EXACT_INT = frozenset({int, bool}) | _NP_INTS
_EXACT_FLOAT = frozenset({float, int}) | _NP_INTS | _scalar_types("fd")
_EXACT_BOOL = frozenset({bool, np.bool_})
_FLOAT32_MAX = 3.4028234663852886e38
_STRING_TYPES = ("string", "wstring")
#: Nested messages a compiled function inlines before it writes the rest by calls: deep
#: nesting would otherwise grow the source exponentially.
_INLINE_LIMIT = 400


class _Flat:
    """A message of fixed-size primitives only: one struct format (pads included) for all of
    it, for a start aligned to ``align``."""

    def __init__(self, codes: list[tuple[str, int]]) -> None:
        self.align = max(size for _, size in codes)
        fmt, pos = [], 0
        for code, size in codes:
            pad = -pos % size
            if pad:
                fmt.append(f"{pad}x")
            fmt.append(code)
            pos += pad + size
        self.fmt = "".join(fmt)
        self.size = pos
        # CDR aligns primitives, not structs: elements of an array lay out alike when the first
        # primitive needs the largest alignment and the size is a multiple of it.
        self.repeats = codes[0][1] == self.align and self.size % self.align == 0


def _primitive_code(base: str) -> tuple[str, int]:
    fmt, size, _, _ = _PRIMITIVES[base]
    return fmt[1:], size


class _Compiler:
    """Source and namespace of one message type's compiled writer functions."""

    def __init__(self, type_name: str) -> None:
        self.type_name = type_name
        self.ns: dict[str, Any] = {
            "_Slow": _Slow,
            "_nd": np.ndarray,
            "_conv": _as_numeric_array,
            "_I": _EXACT_INT,
            "_F": _EXACT_FLOAT,
            "_B": _EXACT_BOOL,
            "_F32MAX": _FLOAT32_MAX,
            "_INF": math.inf,
            "_HDR": _HEADER,
        }
        self.names: dict[tuple[str, Any], str] = {}
        self.writers: dict[str, str] = {}
        self.todo: list[str] = []
        self.flats: dict[str, _Flat | None] = {}
        self.functions: list[str] = []

    def const(self, kind: str, key: Any, make: Callable[[], Any]) -> str:
        name = self.names.get((kind, key))
        if name is None:
            name = self.names[(kind, key)] = f"_{kind}{len(self.names)}"
            self.ns[name] = make()
        return name

    def packer(self, fmt: str) -> str:
        return self.const("S", fmt, lambda: struct.Struct("<" + fmt).pack)

    def packers(self, fmts: tuple[str, ...]) -> str:
        """A tuple of ``pack`` functions, one per format."""
        return self.const("T", fmts, lambda: tuple(struct.Struct("<" + f).pack for f in fmts))

    def zeros(self, n: int) -> str:
        return self.const("Z", n, lambda: b"\x00" * n)

    def zero_table(self, fmts: tuple[str, ...]) -> str:
        """A tuple of the zero bytes of each pads-only format."""
        return self.const("Y", fmts, lambda: tuple(struct.pack("<" + f) for f in fmts))

    def dtype(self, base: str) -> str:
        return self.const("D", base, lambda: np.dtype(_PRIMITIVES[base][2]))

    def checked(self, ftype: FieldType) -> str:
        """The checked path's writer of one field, for kinds compiled code leaves to it."""
        return self.const("W", ftype, lambda: _field_writer(ftype))

    def writer(self, type_name: str) -> str:
        """Name of the compiled ``(out, value) -> None`` for one message at any offset."""
        name = self.writers.get(type_name)
        if name is None:
            name = self.writers[type_name] = f"_w{len(self.writers)}"
            self.todo.append(type_name)
        return name

    def flat(self, type_name: str) -> _Flat | None:
        if type_name in self.flats:
            return self.flats[type_name]
        self.flats[type_name] = None  # a type inside itself is never flat
        codes: list[tuple[str, int]] = []

        def leaves(t: str, seen: frozenset[str]) -> bool:
            fields = message_spec(t).fields
            if not fields:
                codes.append(("x", 1))  # an empty message is one uint8 on the wire
            for f in fields:
                ft = f.type
                if ft.array or ft.base in _STRING_TYPES:
                    return False
                if ft.is_primitive:
                    codes.append(_primitive_code(ft.base))
                elif ft.base in seen or not leaves(ft.base, seen | {ft.base}):
                    return False
            return True

        if leaves(type_name, frozenset({type_name})):
            self.flats[type_name] = _Flat(codes)
        return self.flats[type_name]

    def build(self) -> tuple[Callable[[Any], bytearray], str]:
        body = _Body(self, mod=8)  # the top level starts right after the header: aligned
        body.emit("out = bytearray(_HDR)")
        body.message(self.type_name, "v")
        self.functions.append(body.source("_top", returns=True))
        while self.todo:
            name = self.todo.pop()
            body = _Body(self, mod=1)
            body.message(name, "v")
            self.functions.append(body.source(self.writers[name], returns=False))
        source = "\n\n".join(self.functions)
        code = compile(source, f"<cdr encoder {self.type_name}>", "exec")
        exec(code, self.ns)  # noqa: S102
        return self.ns["_top"], source


class _Body:
    """Statements of one compiled function (``out`` the growing bytearray, ``v`` the dict).

    Tracks what is known about the write position (``len(out) - 4 ≡ phase (mod mod)``) and
    gathers everything fixed-size between two variable-length parts (strings, arrays) into one
    run: the primitives with their type checks, a string's pending NUL, sequence counts and all
    padding. A run becomes one ``pack``: of a constant format where the known phase fixes every
    pad, else of the format for the actual phase, looked up by ``(len(out) + 4) & 7``."""

    def __init__(self, comp: _Compiler, mod: int) -> None:
        self.comp = comp
        self.lines: list[str] = []
        self.depth = 1
        self.phase, self.mod = 0, mod
        self.counter = 0
        self.nul = False  # a string's NUL not yet written
        self.run_open = False
        self.run_lead = 0  # bytes first written by the run (a pending NUL)
        self.run_items: list[tuple[str, int]] = []  # (struct code or "" for padding, alignment)
        self.run_vals: list[str] = []
        self.run_checks: list[str] = []
        self.stack: list[str] = []

    def var(self, prefix: str = "v") -> str:
        self.counter += 1
        return f"{prefix}{self.counter}"

    def emit(self, line: str) -> None:
        self.lines.append("    " * self.depth + line)

    def unknown(self) -> None:
        self.phase, self.mod = 0, 1

    def advance(self, n: int) -> None:
        self.phase = (self.phase + n) % self.mod

    # -- runs of fixed-size parts ------------------------------------------------------------

    def open_run(self) -> None:
        if not self.run_open:
            self.run_open = True
            self.run_lead, self.nul = int(self.nul), False

    def align(self, a: int) -> None:
        self.open_run()
        self.run_items.append(("", a))

    def scalar(self, base: str, value: str, check: str | None) -> None:
        code, size = _primitive_code(base)
        self.open_run()
        self.run_items.append((code, size))
        self.run_vals.append(value)
        if check:
            self.run_checks.append(check)

    def _layout(self, start: int) -> tuple[str, int]:
        """The run's struct format (pads included) from phase ``start`` mod 8, and the phase
        mod 8 where it ends."""
        pos = start + self.run_lead
        parts = [f"{self.run_lead}x"] if self.run_lead else []
        for code, size in self.run_items:
            pad = -pos % size
            if pad:
                parts.append(f"{pad}x")
                pos += pad
            if code:
                parts.append(code)
                pos += size
        return "".join(parts), pos % 8

    def flush(self) -> None:
        if not self.run_open:
            return
        starts = [p for p in range(8) if p % self.mod == self.phase]
        layouts = {p: self._layout(p) for p in starts}
        for i in range(0, len(self.run_checks), 6):
            self.emit(f"if {' or '.join(self.run_checks[i : i + 6])}: raise _Slow")
        vals = ", ".join(self.run_vals)
        fmts = {fmt for fmt, _ in layouts.values()}
        if len(fmts) == 1:
            (fmt,) = fmts
            if vals:
                self.emit(f"out += {self.comp.packer(fmt)}({vals})")
            elif struct.calcsize("<" + fmt):
                self.emit(f"out += {self.comp.zeros(struct.calcsize('<' + fmt))}")
        else:
            # Index by the phase (len(out) - 4) & 7; phases that cannot occur reuse another's.
            table = tuple(layouts.get(p, layouts[starts[0]])[0] for p in range(8))
            if vals:
                self.emit(f"out += {self.comp.packers(table)}[(len(out) + 4) & 7]({vals})")
            else:
                self.emit(f"out += {self.comp.zero_table(table)}[(len(out) + 4) & 7]")
        ends = [end for _, end in layouts.values()]
        self.mod = next(m for m in (8, 4, 2, 1) if len({e % m for e in ends}) == 1)
        self.phase = ends[0] % self.mod
        self.run_open = False
        self.run_items, self.run_vals, self.run_checks = [], [], []

    def settle(self) -> None:
        """Write everything pending (the run, a NUL) before a statement that appends itself."""
        self.flush()
        if self.nul:
            self.emit(f"out += {self.comp.zeros(1)}")
            self.nul = False

    def pad_if(self, count: str, a: int) -> None:
        """Align to ``a`` before the elements of a sequence, only when there are any."""
        if a == 1:
            return
        if self.mod >= a:
            pad = -self.phase % a
            if pad:
                self.emit(f"if {count}: out += {self.comp.zeros(pad)}")
        else:
            table = tuple(f"{-p % a}x" for p in range(8))
            self.emit(f"if {count}: out += {self.comp.zero_table(table)}[(len(out) + 4) & 7]")

    # -- fields ------------------------------------------------------------------------------

    def field(self, ftype: FieldType, v: str) -> None:
        if ftype.is_primitive:
            if ftype.base in _STRING_TYPES:
                if ftype.array or ftype.base == "wstring":
                    self.delegate(ftype, v)
                else:
                    self.string(v, ftype.string_bound)
            elif ftype.array:
                self.primitive_array(ftype, v)
            else:
                self.scalar(ftype.base, v, _check(ftype.base, v))
        elif ftype.array:
            self.message_array(ftype, v)
        elif self.counter > _INLINE_LIMIT or ftype.base in self.stack:
            self.settle()
            self.emit(f"{self.comp.writer(ftype.base)}(out, {v})")
            self.unknown()
        else:
            self.message(ftype.base, v)

    def message(self, type_name: str, v: str) -> None:
        fields = message_spec(type_name).fields
        self.emit(f"if type({v}) is not dict or len({v}) != {len(fields)}: raise _Slow")
        if not fields:  # an empty message is serialised as one uint8, as rosidl does
            self.open_run()
            self.run_items.append(("x", 1))
        self.stack.append(type_name)
        for f in fields:
            u = self.var()
            self.emit(f"{u} = {v}[{f.name!r}]")
            self.field(f.type, u)
        self.stack.pop()

    def string(self, v: str, bound: int | None) -> None:
        self.emit(f"if type({v}) is not str: raise _Slow")
        self.emit(f"{v} = {v}.encode()")
        limit = f" or len({v}) > {bound}" if bound is not None else ""
        self.emit(f"if b'\\x00' in {v}{limit}: raise _Slow")
        self.scalar("uint32", f"len({v}) + 1", None)
        self.flush()
        self.emit(f"out += {v}")
        self.nul = True
        self.unknown()

    def delegate(self, ftype: FieldType, v: str) -> None:
        self.settle()
        self.emit(f"{self.comp.checked(ftype)}(out, {v})")
        self.unknown()

    def count(self, ftype: FieldType, v: str) -> str:
        k = self.var("k")
        self.emit(f"{k} = len({v})")
        if ftype.array == "fixed":
            self.emit(f"if {k} != {ftype.length}: raise _Slow")
        else:
            if ftype.array == "bounded" and ftype.length is not None:
                self.emit(f"if {k} > {ftype.length}: raise _Slow")
            self.scalar("uint32", k, None)
        return k

    def primitive_array(self, ftype: FieldType, v: str) -> None:
        base = ftype.base
        size = _PRIMITIVES[base][1]
        exact = f"type({v}) is not _nd or {v}.dtype is not {self.comp.dtype(base)} or {v}.ndim != 1"
        if base in ("uint8", "byte", "char"):  # payloads: bytes as they are
            exact = f"type({v}) is not bytes and ({exact})"
        self.emit(f"if {exact}: {v} = _conv({v}, {base!r})")
        if ftype.array == "fixed":
            self.count(ftype, v)
            if ftype.length:
                self.align(size)
            self.settle()
            self.emit(f"out.extend({v})")
            self.advance((ftype.length or 0) * size)
            return
        k = self.count(ftype, v)
        self.flush()
        self.pad_if(k, size)
        self.emit(f"out.extend({v})")
        self.phase, self.mod = 0, min(size, 4)  # empty: after the count; else after elements

    def message_array(self, ftype: FieldType, v: str) -> None:
        self.emit(f"if type({v}) is not list and type({v}) is not tuple: raise _Slow")
        k = self.count(ftype, v)
        fixed = ftype.array == "fixed"
        flat = self.comp.flat(ftype.base)
        if flat is None or not flat.repeats:
            self.settle()
            e = self.var("e")
            self.emit(f"for {e} in {v}:")
            self.emit(f"    {self.comp.writer(ftype.base)}(out, {e})")
            self.unknown()
            return
        if fixed and ftype.length:
            self.align(flat.align)
            self.settle()
        else:
            self.flush()
            self.pad_if(k, flat.align)
        e = self.var("e")
        self.emit(f"for {e} in {v}:")
        self.depth += 1
        leaves: list[str] = []
        checks: list[str] = []
        self.flat_leaves(ftype.base, e, leaves, checks)
        for i in range(0, len(checks), 6):
            self.emit(f"if {' or '.join(checks[i : i + 6])}: raise _Slow")
        if leaves:
            self.emit(f"out += {self.comp.packer(flat.fmt)}({', '.join(leaves)})")
        else:
            self.emit(f"out += {self.comp.zeros(flat.size)}")
        self.depth -= 1
        self.phase, self.mod = 0, flat.align if fixed else min(flat.align, 4)

    def flat_leaves(self, type_name: str, e: str, leaves: list[str], checks: list[str]) -> None:
        fields = message_spec(type_name).fields
        self.emit(f"if type({e}) is not dict or len({e}) != {len(fields)}: raise _Slow")
        for f in fields:
            u = self.var("t")
            self.emit(f"{u} = {e}[{f.name!r}]")
            if f.type.is_primitive:
                leaves.append(u)
                check = _check(f.type.base, u)
                if check:
                    checks.append(check)
            else:
                self.flat_leaves(f.type.base, u, leaves, checks)

    def source(self, name: str, *, returns: bool) -> str:
        self.settle()
        if returns:
            self.emit("return out")
        head = f"def {name}(v):" if returns else f"def {name}(out, v):"
        return head + "\n" + "\n".join(self.lines)


def _check(base: str, v: str) -> str:
    """The condition under which compiled code leaves scalar ``v`` of ``base`` to the checked
    path (values of the right type out of range make ``struct`` raise, with the same effect)."""
    kind = _PRIMITIVES[base][3]
    if kind == "bool":
        return f"type({v}) not in _B"
    if kind == "int":
        return f"type({v}) not in _I"
    if base == "float32":  # struct rounds values just past the float32 range to its maximum
        return f"type({v}) not in _F or _F32MAX < abs({v}) < _INF"
    return f"type({v}) not in _F"


_COMPILED: dict[str, tuple[Callable[[Any], bytearray], str]] = {}


def _compiled(type_name: str) -> tuple[Callable[[Any], bytearray], str]:
    entry = _COMPILED.get(type_name)
    if entry is None:
        entry = _COMPILED[type_name] = _Compiler(type_name).build()
    return entry


# --- the encoder ---------------------------------------------------------------------------


class MessageEncoder:
    """Serialises dicts of one message type to CDR bytes.

    ``MessageEncoder("sensor_msgs/msg/LaserScan").encode(msg)`` → ``bytes``, starting with the
    4-byte encapsulation header. Raises ``RecordingError`` for an unknown type (at construction)
    or a missing, unexpected or mistyped field (at ``encode``), naming the field's path.
    ``source`` is the generated Python of the compiled path; ``checked_encodes`` counts the
    messages it left to the checked path.
    """

    def __init__(self, type_name: str) -> None:
        self.type_name = normalize_type_name(type_name)
        self._write = _message_writer(self.type_name)  # eager: unknown types fail here
        self._fast, self.source = _compiled(self.type_name)
        self.checked_encodes = 0

    def encode(self, message: Mapping[str, Any], *, where: str = "") -> bytes:
        """CDR bytes of ``message``; ``where`` (e.g. ``"topic '/scan'"``) prefixes errors."""
        return bytes(self.encode_buffer(message, where=where))

    def encode_buffer(self, message: Mapping[str, Any], *, where: str = "") -> bytearray:
        """``encode``'s bytes in a new bytearray the caller owns: no copy of the whole message
        (for a writer that copies it anyway; a 200 kB PointCloud2 costs ~30 µs a copy)."""
        try:
            return self._fast(message)
        except Exception:  # noqa: BLE001 - whatever it was, the checked path decides
            pass
        self.checked_encodes += 1
        return self._encode_checked(message, where)

    def _encode_checked(self, message: Mapping[str, Any], where: str) -> bytearray:
        out = bytearray(_HEADER)
        try:
            self._write(out, message)
        except _FieldError as err:
            prefix = f"{where} ({self.type_name})" if where else self.type_name
            if err.path:
                field = _join_path(err.path)
                raise RecordingError(f"{prefix}: field '{field}' {err.detail}") from None
            raise RecordingError(f"{prefix}: {err.detail}") from None
        return out


def encode_message(type_name: str, message: Mapping[str, Any]) -> bytes:
    """One-shot ``MessageEncoder(type_name).encode(message)``."""
    return MessageEncoder(type_name).encode(message)


__all__ = ["MessageEncoder", "encode_message"]
