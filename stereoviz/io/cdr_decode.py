"""Fast CDR decoding of ROS 2 messages: one decoder compiled per ``ros2msg`` schema.

:func:`compile_decoder` parses a channel's own concatenated ``ros2msg`` schema text (the
recording's definitions, not ours: ``MSG: pkg/Type`` blocks between ``===`` lines, parsed by
the rosidl grammar that ``mcap_ros2`` vendors) and generates Python source for that schema: one
reader function per message type and byte order, with every alignment that can be known from
the schema computed at compile time. At run time there is no per-field type dispatch:

* consecutive fixed-size primitives — across nested messages, which are inlined (``Header``'s
  stamp, a ``Pose``'s seven float64) — are read by one ``struct.Struct.unpack_from``;
* numeric arrays (``float32[] ranges``, ``float64[9] k``) by one ``np.frombuffer`` and a copy
  into a native-order, aligned, writable array (the copy also converts big-endian data);
* ``uint8[]`` / ``byte[]`` (image and cloud payloads) are zero-copy ``memoryview`` slices of the
  payload (read-only; ``bytes(...)`` or ``np.frombuffer`` them);
* arrays of fixed-size messages (``Point[]``) by one ``struct.iter_unpack``.

Wire rules are those of ``mcap_ros2`` (``_cdr.py`` / ``_dynamic.py``), so values are the same:
XCDR1, encapsulation ``00 01`` (little-endian) or ``00 00`` (big-endian), alignment to the
primitive's size (8 for 64-bit) counted from the byte after the 4-byte header; strings are a
uint32 length that includes the NUL, then the UTF-8 bytes (a length of 0 or 1 is ``""``);
sequences a uint32 count, then the elements (an empty sequence is not aligned); fixed arrays no
count; a message without fields one byte; ``char`` is int8, ``byte`` uint8. Where the wire
value was a Python list in ``mcap_ros2`` it is a numpy array here (``bool[]`` → bool, ``char[]``
→ int8); arrays of strings and of messages stay lists. Deliberate differences, all on damaged
or unusual data:

* ``builtin_interfaces/Time`` and ``Duration`` without a definition in the text get ROS 2's
  (``int32 sec``; mcap_ros2 assumes uint32);
* a string, sequence or array that runs past the end of the payload, a count larger than the
  bytes left could hold, a bounded string/sequence over its bound, or an encapsulation other
  than plain CDR (PL_CDR, XCDR2) raises :class:`CdrError` (mcap_ros2 returns a short ``bytes``
  or decodes garbage) — before anything of the claimed size is allocated;
* ``wstring`` (whose wire width differs between Fast-CDR 1.x and 2.x), ROS 1 ``time`` /
  ``duration`` and definitions that do not resolve raise :class:`UnsupportedSchema` at compile
  time: the reader then falls back to mcap_ros2's decoder, whose behaviour is unchanged.

Decoded messages are instances of generated ``__slots__`` classes (subclasses of
:class:`CdrMessage`) with attribute access as mcap_ros2's (``msg.header.stamp.sec``), ``_type``
(``"pkg/Type"``), ``_field_types`` (field → type as written), the definition's constants as
class attributes (``Marker.CUBE``), equality and a readable ``repr``.
"""

from __future__ import annotations

import contextlib
import io
import keyword
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from stereoviz.errors import RecordingError

__all__ = [
    "CdrDecoder",
    "CdrError",
    "CdrMessage",
    "UnsupportedSchema",
    "compile_decoder",
]


class CdrError(RecordingError):
    """A CDR payload does not decode with its schema (truncated, corrupt, hostile lengths)."""


class UnsupportedSchema(RecordingError):
    """The schema does not parse, or uses something this compiler does not decode."""


# --------------------------------------------------------------------------------------------
# Decoded message objects
# --------------------------------------------------------------------------------------------


class CdrMessage:
    """Base of the generated message classes: fields in ``__slots__`` (wire order)."""

    __slots__ = ()
    _type = ""  # pkg/Type
    _full_text = ""  # the definition, as rosidl prints it
    _field_types: dict[str, str] = {}  # field name → type as written (``float32[]``)

    def __repr__(self) -> str:
        names: tuple[str, ...] = tuple(type(self).__slots__)
        inner = ", ".join(f"{k}={getattr(self, k, None)!r}" for k in names)
        return f"{type(self).__name__}({inner})"

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return False
        names: tuple[str, ...] = tuple(type(self).__slots__)
        for k in names:
            a, b = getattr(self, k, None), getattr(other, k, None)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
                    return False
                if a.shape != b.shape or not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]  # mutable, compared by value


# --------------------------------------------------------------------------------------------
# Schema model
# --------------------------------------------------------------------------------------------

#: ros2msg primitive → (struct code, size in bytes, numpy type code without byte order).
_PRIMITIVES: dict[str, tuple[str, int, str]] = {
    "bool": ("?", 1, "u1"),
    "byte": ("B", 1, "u1"),
    "char": ("b", 1, "i1"),  # mcap_ros2 reads char as int8
    "int8": ("b", 1, "i1"),
    "uint8": ("B", 1, "u1"),
    "int16": ("h", 2, "i2"),
    "uint16": ("H", 2, "u2"),
    "int32": ("i", 4, "i4"),
    "uint32": ("I", 4, "u4"),
    "int64": ("q", 8, "i8"),
    "uint64": ("Q", 8, "u8"),
    "float32": ("f", 4, "f4"),
    "float64": ("d", 8, "f8"),
}
_BYTES_TYPES = ("byte", "uint8")  # arrays of these are memoryview slices
_BUILTIN_TEXT = {  # ROS 2's definitions, used when the schema text carries none
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec",
}
_SEPARATOR = re.compile(r"^={3,}$", flags=re.MULTILINE)
_MSG_LINE = re.compile(r"^MSG:\s+(\S+)$", flags=re.MULTILINE)


@dataclass(frozen=True)
class _Prim:
    name: str  # ros2msg primitive name

    @property
    def code(self) -> str:
        return _PRIMITIVES[self.name][0]

    @property
    def size(self) -> int:
        return _PRIMITIVES[self.name][1]


@dataclass(frozen=True)
class _Str:
    bound: int | None  # string<=N: at most N bytes


@dataclass(frozen=True)
class _Array:
    """``T[]`` (count None), ``T[N]`` (count N) or ``T[<=N]`` (count None, bound N)."""

    element: _Prim | _Str | _Msg
    count: int | None
    bound: int | None


@dataclass(eq=False)
class _Msg:
    name: str  # pkg/Type
    cls: type = CdrMessage
    fields: list[tuple[str, _Prim | _Str | _Array | _Msg]] = field(default_factory=list)


def _split(schema_name: str, text: str) -> list[tuple[str, str]]:
    """``(pkg/Type, definition)`` blocks of a concatenated schema, as mcap_ros2 splits it."""
    text = "\n".join(line for line in text.splitlines() if line.strip())
    blocks = []
    name = schema_name
    for block in _SEPARATOR.split(text):
        block = block.strip()
        match = _MSG_LINE.match(block)
        if match:
            name = match.group(1)
            block = _MSG_LINE.sub("", block)
        parts = name.split("/")
        blocks.append((f"{parts[0]}/{parts[-1]}", block))
    return blocks


def _parse(schema_name: str, text: str) -> tuple[str, dict[str, Any]]:
    """(top-level pkg/Type, pkg/Type → rosidl MessageSpecification)."""
    try:
        from mcap_ros2._vendor.rosidl_adapter.parser import parse_message_string
    except ImportError as exc:  # a future mcap_ros2 without the vendored rosidl parser
        raise UnsupportedSchema(f"{schema_name}: no ros2msg parser ({exc})") from None
    specs: dict[str, Any] = {}
    top = ""
    blocks = _split(schema_name, text)
    try:
        # The rosidl parser prints its complaint to stderr besides raising it.
        with contextlib.redirect_stderr(io.StringIO()):
            for short, body in blocks:
                pkg, msg = short.split("/")
                specs[short] = parse_message_string(pkg, msg, body)
                top = top or short
            for short, body in _BUILTIN_TEXT.items():
                if short not in specs:
                    pkg, msg = short.split("/")
                    specs[short] = parse_message_string(pkg, msg, body)
    except Exception as exc:  # the rosidl parser raises assorted types
        raise UnsupportedSchema(f"{schema_name}: schema does not parse ({exc})") from None
    return top, specs


def _constant_attrs(spec: Any, field_names: set[str]) -> dict[str, Any]:
    return {
        c.name: c.value
        for c in spec.constants
        if c.name not in field_names and not c.name.startswith("_")
    }


def _resolve(schema_name: str, top: str, specs: dict[str, Any]) -> _Msg:
    """The message tree of ``top``, with one generated class per type."""
    done: dict[str, _Msg] = {}

    def msg(short: str, where: str) -> _Msg:
        if short in done:
            return done[short]
        spec = specs.get(short)
        if spec is None:
            raise UnsupportedSchema(f"{schema_name}: {where}: no definition of {short}")
        m = done[short] = _Msg(short)  # before the fields: a type may hold itself in an array
        names = [f.name for f in spec.fields]
        m.cls = type(
            spec.msg_name,
            (CdrMessage,),
            {
                "__slots__": tuple(names),
                "_type": short,
                "_full_text": str(spec),
                "_field_types": {f.name: str(f.type) for f in spec.fields},
                **_constant_attrs(spec, set(names)),
            },
        )
        for f in spec.fields:
            m.fields.append((f.name, node(f.type, f"{short}.{f.name}")))
        return m

    def node(t: Any, where: str) -> _Prim | _Str | _Array | _Msg:
        element: _Prim | _Str | _Msg
        if t.is_primitive_type():
            if t.type == "string":
                element = _Str(t.string_upper_bound)
            elif t.type in _PRIMITIVES:
                element = _Prim(t.type)
            else:  # wstring (Fast-CDR 1.x writes 4 bytes a character, 2.x two), time, duration
                raise UnsupportedSchema(f"{schema_name}: {where}: {t.type} is not decoded")
        else:
            element = msg(f"{t.pkg_name}/{t.type}", where)
        if not t.is_array:
            return element
        if t.is_fixed_size_array():
            return _Array(element, int(t.array_size), None)
        return _Array(element, None, int(t.array_size) if t.is_upper_bound else None)

    root = msg(top, "top level")
    # A message inside itself (not through an array) would have no end.
    state: dict[str, int] = {}

    def visit(m: _Msg) -> None:
        state[m.name] = 1
        for _, f in m.fields:
            if isinstance(f, _Msg):
                if state.get(f.name) == 1:
                    raise UnsupportedSchema(f"{schema_name}: {f.name} contains itself")
                if f.name not in state:
                    visit(f)
            elif (
                isinstance(f, _Array)
                and isinstance(f.element, _Msg)
                and f.element.name not in state
            ):
                visit(f.element)
        state[m.name] = 2

    visit(root)
    return root


# --------------------------------------------------------------------------------------------
# Code generation
# --------------------------------------------------------------------------------------------

#: Runtime alignment of ``p`` (an offset into the payload) to ``a`` bytes counted from the
#: byte after the 4-byte header; for 2 and 4 that is the same as counting from byte 0.
_ALIGN = {2: "p += p & 1", 4: "p += -p & 3", 8: "p += (4 - p) & 7"}
#: Locals one reader function creates before nested messages are read by calls instead of
#: inline: deep nesting would otherwise grow the source exponentially.
_INLINE_LIMIT = 400


def _store(obj: str, name: str, value: str) -> str:
    if name.isidentifier() and not keyword.iskeyword(name):
        return f"{obj}.{name} = {value}"
    return f"setattr({obj}, {name!r}, {value})"


@dataclass
class _Flat:
    """A message made of fixed-size primitives only: one struct format for all of it."""

    fmt: str  # struct codes with pad bytes, for a start aligned to ``align``
    size: int
    align: int  # the largest alignment of its primitives
    leaves: int  # values the format yields
    first_align: int  # alignment of the first primitive

    @property
    def repeats(self) -> bool:
        """Whether every element of an array of it lays out alike: CDR aligns primitives, not
        structs, so this holds when the first primitive needs the largest alignment (then
        each element starts aligned to it) and the size is a multiple of it."""
        return self.first_align == self.align and self.size % self.align == 0


class _Gen:
    """Source and namespace of one schema's reader functions for one byte order."""

    def __init__(self, schema_name: str, endian: str):
        self.schema_name = schema_name
        self.endian = endian
        self.ns: dict[str, Any] = {
            "_new": object.__new__,
            "_str": str,
            "_fb": np.frombuffer,
            "_u1": np.dtype("u1"),
            "_U32": struct.Struct(endian + "I").unpack_from,
            "_short": self._short,
            "_over": self._over,
            "_bound": self._bound,
        }
        self.names: dict[tuple[str, Any], str] = {}
        self.functions: list[str] = []
        self.readers: dict[str, str] = {}
        self.todo: list[_Msg] = []
        self.min_sizes: dict[str, int] = {}
        self.flats: dict[str, _Flat | None] = {}

    # -- errors raised by generated code (offsets count from the payload's first byte) -------

    def _short(self, p: int, need: int, n: int, what: str) -> None:
        raise CdrError(
            f"{self.schema_name}: {what}: needs {need} bytes at offset {p}, "
            f"the payload ends {max(n - p, 0)} bytes later"
        )

    def _over(self, p: int, need: int, n: int, what: str) -> None:
        raise CdrError(
            f"{self.schema_name}: {what}: length says {need} bytes at offset {p}, "
            f"only {max(n - p, 0)} left"
        )

    def _bound(self, count: int, bound: int, what: str, unit: str) -> None:
        raise CdrError(f"{self.schema_name}: {what}: {count} {unit}, its bound is {bound}")

    # -- namespace ---------------------------------------------------------------------------

    def const(self, kind: str, key: Any, make: Callable[[], Any]) -> str:
        name = self.names.get((kind, key))
        if name is None:
            name = self.names[(kind, key)] = f"_{kind}{len(self.names)}"
            self.ns[name] = make()
        return name

    def unpacker(self, fmt: str) -> str:
        return self.const("S", fmt, lambda: struct.Struct(self.endian + fmt).unpack_from)

    def iter_unpacker(self, fmt: str) -> str:
        return self.const("I", fmt, lambda: struct.Struct(self.endian + fmt).iter_unpack)

    def dtype(self, code: str, native: bool) -> str:
        order = "=" if native else self.endian
        return self.const("D", order + code, lambda: np.dtype(order + code))

    def cls(self, m: _Msg) -> str:
        return self.const("C", m.name, lambda: m.cls)

    # -- static facts about types -------------------------------------------------------------

    def min_size(self, m: _Msg) -> int:
        """Fewest bytes one ``m`` takes on the wire (>= 1): bounds a claimed count."""
        if m.name in self.min_sizes:
            return self.min_sizes[m.name]
        self.min_sizes[m.name] = 1  # a type inside itself (through an array) counts once
        total = 0
        for _, f in m.fields:
            if isinstance(f, _Prim):
                total += f.size
            elif isinstance(f, _Str):
                total += 4
            elif isinstance(f, _Msg):
                total += self.min_size(f)
            elif f.count is None:
                total += 4
            else:
                e = f.element
                one = e.size if isinstance(e, _Prim) else 4 if isinstance(e, _Str) else None
                total += f.count * (one if one is not None else self.min_size(e))  # type: ignore[arg-type]
        self.min_sizes[m.name] = max(total, 1)
        return self.min_sizes[m.name]

    def flat(self, m: _Msg) -> _Flat | None:
        """The one-format layout of ``m`` when it holds fixed-size primitives only."""
        if m.name in self.flats:
            return self.flats[m.name]
        self.flats[m.name] = None  # recursion is never flat
        codes: list[tuple[str, int]] = []

        def leaves(t: _Msg) -> bool:
            if not t.fields:
                codes.append(("x", 1))
            for _, f in t.fields:
                if isinstance(f, _Prim):
                    codes.append((f.code, f.size))
                elif isinstance(f, _Msg) and t.name != f.name and self.flat(f) is not None:
                    if not leaves(f):
                        return False
                else:
                    return False
            return True

        if not leaves(m):
            return None
        align = max(size for _, size in codes)
        fmt, pos, n_leaves = [], 0, 0
        for code, size in codes:
            pad = -pos % size
            if pad:
                fmt.append(f"{pad}x")
            fmt.append(code)
            pos += pad + size
            n_leaves += code != "x"
        self.flats[m.name] = _Flat("".join(fmt), pos, align, n_leaves, codes[0][1])
        return self.flats[m.name]

    def reader(self, m: _Msg) -> str:
        """Name of the function ``(b, p, n) -> (message, p)`` for one ``m`` at any offset."""
        name = self.readers.get(m.name)
        if name is None:
            name = self.readers[m.name] = f"_r{len(self.readers)}"
            self.todo.append(m)
        return name

    def build(self, top: _Msg) -> Callable[[memoryview, int, int], Any]:
        body = _Body(self, mod=8)  # the top level starts right after the header: aligned
        obj = body.message(top, "")
        self.functions.append(body.source("_top", obj, returns_pos=False))
        while self.todo:
            m = self.todo.pop()
            body = _Body(self, mod=1)
            obj = body.message(m, m.name.split("/")[1])
            self.functions.append(body.source(self.readers[m.name], obj, returns_pos=True))
        self.source = "\n\n".join(self.functions)
        exec(compile(self.source, f"<cdr {self.schema_name} {self.endian}>", "exec"), self.ns)  # noqa: S102
        return self.ns["_top"]  # type: ignore[no-any-return]


class _Body:
    """Statements of one reader function: ``b`` payload memoryview, ``p`` offset, ``n`` end.

    Tracks what is known about the alignment of ``p`` (``p - 4 ≡ phase (mod mod)``) so that
    padding is a constant wherever the schema fixes it, and collects runs of fixed-size
    primitives into one ``unpack_from``. Objects are built at the end, from the locals."""

    def __init__(self, gen: _Gen, mod: int):
        self.gen = gen
        self.lines: list[str] = []
        self.builds: list[str] = []
        self.phase, self.mod = 0, mod
        self.run_fmt: list[str] = []
        self.run_vars: list[str] = []
        self.run_paths: list[str] = []
        self.run_size = 0
        self.counter = 0
        self.stack: list[str] = []

    def var(self, prefix: str = "v") -> str:
        self.counter += 1
        return f"{prefix}{self.counter}"

    def emit(self, line: str) -> None:
        self.lines.append("    " + line)

    # -- alignment and runs ---------------------------------------------------------------

    def unknown(self) -> None:
        self.phase, self.mod = 0, 1

    def advance(self, size: int) -> None:
        self.phase = (self.phase + size) % self.mod

    def align(self, a: int) -> None:
        if a == 1:
            return
        if self.mod >= a:
            pad = -self.phase % a
            if pad:
                self.run_fmt.append(f"{pad}x")
                self.run_size += pad
                self.advance(pad)
        else:
            self.flush()
            self.emit(_ALIGN[a])
            self.phase, self.mod = 0, a

    def scalar(self, code: str, size: int, var: str | None, path: str) -> None:
        self.align(size)
        self.run_fmt.append(code)
        self.run_size += size
        self.run_paths.append(path)
        if var is not None:
            self.run_vars.append(var)
        self.advance(size)

    def flush(self) -> None:
        if not self.run_fmt:
            return
        size, paths = self.run_size, self.run_paths
        if not paths:  # only the padding before an array
            what = "alignment padding"
        else:
            what = paths[0] if len(paths) == 1 else f"{paths[0]} … {paths[-1]}"
        self.emit(f"if n - p < {size}: _short(p, {size}, n, {what!r})")
        if self.run_vars:
            targets = ", ".join(self.run_vars) + ("," if len(self.run_vars) == 1 else "")
            self.emit(f"{targets} = {self.gen.unpacker(''.join(self.run_fmt))}(b, p)")
        self.emit(f"p += {size}")
        self.run_fmt, self.run_vars, self.run_paths, self.run_size = [], [], [], 0

    def count(self, arr: _Array, path: str) -> str:
        """The element count of an array: a literal, or a local read from the wire."""
        if arr.count is not None:
            self.flush()
            return str(arr.count)
        k = self.var("k")
        self.scalar("I", 4, k, path)
        self.flush()
        if arr.bound is not None:
            self.emit(f"if {k} > {arr.bound}: _bound({k}, {arr.bound}, {path!r}, 'elements')")
        return k

    # -- fields -----------------------------------------------------------------------------

    def value(self, f: _Prim | _Str | _Array | _Msg, path: str) -> str:
        if isinstance(f, _Prim):
            v = self.var()
            self.scalar(f.code, f.size, v, path)
            return v
        if isinstance(f, _Str):
            return self.string(f, path)
        if isinstance(f, _Msg):
            if self.counter > _INLINE_LIMIT:  # a huge message: the rest of its parts by call
                return self.call(f)
            return self.message(f, path)
        if isinstance(f.element, _Prim):
            return self.prim_array(f, f.element, path)
        if isinstance(f.element, _Str):
            return self.string_array(f, f.element, path)
        return self.message_array(f, f.element, path)

    def message(self, m: _Msg, path: str) -> str:
        if m.name in self.stack:
            raise UnsupportedSchema(f"{self.gen.schema_name}: {m.name} contains itself")
        self.stack.append(m.name)
        if not m.fields:  # IDL needs a member: ROS 2 adds one uint8 (mcap_ros2 reads it too)
            member = "structure_needs_at_least_one_member"
            self.scalar("x", 1, None, f"{path}.{member}" if path else member)
        values = [(name, self.value(f, f"{path}.{name}" if path else name)) for name, f in m.fields]
        self.stack.pop()
        obj = self.var("o")
        self.builds.append(f"{obj} = _new({self.gen.cls(m)})")
        self.builds.extend(_store(obj, name, v) for name, v in values)
        return obj

    def call(self, m: _Msg) -> str:
        self.flush()
        obj = self.var("o")
        self.emit(f"{obj}, p = {self.gen.reader(m)}(b, p, n)")
        self.unknown()
        return obj

    def string(self, s: _Str, path: str) -> str:
        k, v = self.var("k"), self.var()
        self.scalar("I", 4, k, path)
        self.flush()
        self.emit(f"if {k} > n - p: _over(p, {k}, n, {path!r})")
        if s.bound is not None:
            self.emit(f"if {k} > {s.bound + 1}: _bound({k} - 1, {s.bound}, {path!r}, 'bytes')")
        self.emit(f"{v} = _str(b[p:p + {k} - 1], 'utf-8') if {k} > 1 else ''")
        self.emit(f"p += {k}")
        self.unknown()
        return v

    def prim_array(self, arr: _Array, e: _Prim, path: str) -> str:
        size = e.size
        if arr.count is not None:
            self.align(size)
        k = self.count(arr, path)
        if arr.count is None and size > 1:  # an empty sequence is not aligned
            if self.mod >= size:
                pad = -self.phase % size
                if pad:
                    self.emit(f"if {k}: p += {pad}")
            else:
                self.emit(f"if {k}: {_ALIGN[size]}")
        nbytes = k if size == 1 else f"{k} * {size}"
        self.emit(f"if {nbytes} > n - p: _over(p, {nbytes}, n, {path!r})")
        v = self.var()
        if e.name in _BYTES_TYPES:
            self.emit(f"{v} = b[p:p + {nbytes}]")
        elif e.name == "bool":
            self.emit(f"{v} = _fb(b, _u1, {k}, p) != 0")
        else:
            code = _PRIMITIVES[e.name][2]
            wire, native = self.gen.dtype(code, False), self.gen.dtype(code, True)
            self.emit(f"{v} = _fb(b, {wire}, {k}, p).astype({native})")
        self.emit(f"p += {nbytes}")
        if arr.count is not None:
            self.advance(arr.count * size)
        else:  # empty: 0 mod 4 after the count; else aligned to the element: both 0 mod min
            self.phase, self.mod = 0, min(size, 4)
        return v

    def string_array(self, arr: _Array, s: _Str, path: str) -> str:
        k = self.count(arr, path)
        if arr.count is None:
            self.emit(f"if {k} * 4 > n - p: _over(p, {k} * 4, n, {path!r})")
        v = self.var()
        self.emit(f"{v} = []")
        self.emit(f"for _ in range({k}):")
        self.emit("    p += -p & 3")
        self.emit(f"    if n - p < 4: _short(p, 4, n, {path!r})")
        self.emit("    m, = _U32(b, p)")
        self.emit("    p += 4")
        self.emit(f"    if m > n - p: _over(p, m, n, {path!r})")
        if s.bound is not None:
            self.emit(f"    if m > {s.bound + 1}: _bound(m - 1, {s.bound}, {path!r}, 'bytes')")
        self.emit(f"    {v}.append(_str(b[p:p + m - 1], 'utf-8') if m > 1 else '')")
        self.emit("    p += m")
        self.unknown()
        return v

    def message_array(self, arr: _Array, m: _Msg, path: str) -> str:
        k = self.count(arr, path)
        flat = self.gen.flat(m)
        if flat is not None and flat.repeats:
            v = self.var()
            self.flat_array(m, flat, k, v, arr.count is None, path)
            self.phase, self.mod = 0, flat.align if arr.count is not None else min(flat.align, 4)
            return v
        if arr.count is None:
            least = self.gen.min_size(m)
            need = k if least == 1 else f"{k} * {least}"
            self.emit(f"if {need} > n - p: _over(p, {need}, n, {path!r})")
        v = self.var()
        self.emit(f"{v} = []")
        self.emit(f"for _ in range({k}):")
        self.emit(f"    e, p = {self.gen.reader(m)}(b, p, n)")
        self.emit(f"    {v}.append(e)")
        self.unknown()
        return v

    def flat_array(self, m: _Msg, flat: _Flat, k: str, v: str, sequence: bool, path: str) -> None:
        """Every element by one ``iter_unpack`` (``flat.repeats``)."""
        ind = "    " if sequence else ""
        if sequence:
            self.emit(f"if {k}:")
        a = flat.align
        if a > 1:
            if self.mod >= a:
                pad = -self.phase % a
                if pad:
                    self.emit(f"{ind}p += {pad}")
            else:
                self.emit(f"{ind}{_ALIGN[a]}")
        nbytes = f"{k} * {flat.size}"
        self.emit(f"{ind}if {nbytes} > n - p: _over(p, {nbytes}, n, {path!r})")
        self.emit(f"{ind}{v} = []")
        leaves = [f"t{i}" for i in range(flat.leaves)]
        target = ", ".join(leaves) + ("," if len(leaves) == 1 else "") if leaves else "_"
        self.emit(f"{ind}for {target} in {self.gen.iter_unpacker(flat.fmt)}(b[p:p + {nbytes}]):")
        lines: list[str] = []
        obj = self.flat_build(m, iter(leaves), lines)
        for line in lines:
            self.emit(f"{ind}    {line}")
        self.emit(f"{ind}    {v}.append({obj})")
        self.emit(f"{ind}p += {nbytes}")
        if sequence:
            self.emit("else:")
            self.emit(f"    {v} = []")

    def flat_build(self, m: _Msg, leaves: Any, lines: list[str]) -> str:
        values = []
        for name, f in m.fields:
            if isinstance(f, _Msg):
                values.append((name, self.flat_build(f, leaves, lines)))
            else:
                values.append((name, next(leaves)))
        obj = self.var("q")
        lines.append(f"{obj} = _new({self.gen.cls(m)})")
        lines.extend(_store(obj, name, val) for name, val in values)
        return obj

    def source(self, name: str, obj: str, *, returns_pos: bool) -> str:
        self.flush()
        result = f"{obj}, p" if returns_pos else obj
        body = self.lines + ["    " + line for line in self.builds] + [f"    return {result}"]
        return f"def {name}(b, p, n):\n" + "\n".join(body)


# --------------------------------------------------------------------------------------------
# The decoder
# --------------------------------------------------------------------------------------------

_KIND_NAMES = {
    0: "CDR_BE", 1: "CDR_LE", 2: "PL_CDR_BE", 3: "PL_CDR_LE", 6: "CDR2_BE", 7: "CDR2_LE",
    8: "D_CDR2_BE", 9: "D_CDR2_LE", 10: "PL_CDR2_BE", 11: "PL_CDR2_LE",
}  # fmt: skip


class CdrDecoder:
    """``decoder(payload) -> message`` for one schema; ``payload`` is the whole CDR message
    (4-byte encapsulation header included) as ``bytes``, ``bytearray`` or ``memoryview``.
    Byte arrays in the message are views of ``payload``. Raises :class:`CdrError` for a
    payload that does not decode."""

    def __init__(self, schema_name: str, schema_text: str):
        top, specs = _parse(schema_name, schema_text)
        tree = _resolve(schema_name, top, specs)
        self.schema_name = schema_name
        #: The generated class of the top-level message.
        self.message_class: type = tree.cls
        gens = {endian: _Gen(schema_name, endian) for endian in "<>"}
        self._le = gens["<"].build(tree)
        self._be = gens[">"].build(tree)
        #: The generated source (little-endian), for inspection.
        self.source: str = gens["<"].source

    def __call__(self, data: bytes | bytearray | memoryview) -> Any:
        b = memoryview(data)
        if b.format != "B" or b.ndim != 1:
            b = b.cast("B")
        n = len(b)
        if n < 4:
            raise CdrError(
                f"{self.schema_name}: {n} bytes, expected at least the 4-byte CDR header"
            )
        kind = b[1]
        if b[0] != 0 or kind > 1:
            name = _KIND_NAMES.get(kind, "unknown") if b[0] == 0 else "not CDR"
            raise CdrError(
                f"{self.schema_name}: encapsulation {b[0]:02x} {kind:02x} ({name}): expected "
                "00 01 (CDR_LE) or 00 00 (CDR_BE)"
            )
        try:
            return (self._le if kind else self._be)(b, 4, n)
        except (UnicodeDecodeError, RecursionError, struct.error, ValueError) as exc:
            raise CdrError(f"{self.schema_name}: {type(exc).__name__}: {exc}") from None


@lru_cache(maxsize=256)
def _cached(schema_name: str, schema_text: str) -> CdrDecoder:
    return CdrDecoder(schema_name, schema_text)


def compile_decoder(schema_name: str, schema_text: str | bytes) -> CdrDecoder:
    """The decoder of ``schema_name`` (``pkg/msg/Type`` or ``pkg/Type``) from its concatenated
    ``ros2msg`` schema text; cached per (name, text). Raises :class:`UnsupportedSchema` when the
    text does not parse or uses what this compiler does not decode (the caller falls back)."""
    if isinstance(schema_text, bytes):
        try:
            schema_text = schema_text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise UnsupportedSchema(f"{schema_name}: schema text is not UTF-8 ({exc})") from None
    return _cached(schema_name, schema_text)
