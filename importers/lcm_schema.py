"""Return LCM message types parsed from ``.lcm`` definitions, with their fingerprints, decoders and encoders.

LCM (Lightweight Communications and Marshalling) messages are big-endian and start with an 8-byte
fingerprint computed from the type definition, so a log can be decoded from the ``.lcm`` files alone
without lcm-gen's generated code. Implemented from the LCM type specification
(https://lcm-proj.github.io/lcm/content/lcm-type-ref.html):

- base hash: ``v = 0x12345678``; per member, the member name, then (primitive members only) the type
  name, then the number of dimensions and per dimension its mode (0 fixed, 1 variable) and size text;
  each string is hashed as its length then its characters, each step ``v = ((v << 8) ^ (v >> 55)) + c``
  on a signed 64-bit integer;
- fingerprint: the base hash plus the fingerprints of the struct's struct-typed members (0 for a type
  already being hashed further up), rotated left by one bit.

Primitive members, fixed and variable-length arrays (sized by an earlier integer member), strings and
nested structs are supported. A variable length is checked against the bytes left before anything is
allocated, so a damaged length cannot make the decoder expand.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rina_logs.errors import ConfigError, CorruptLog

PRIMITIVES: dict[str, str] = {
    "int8_t": "b", "int16_t": "h", "int32_t": "i", "int64_t": "q", "byte": "B",
    "float": "f", "double": "d", "boolean": "b", "string": "",
}  # fmt: skip
INTEGER_TYPES = frozenset({"int8_t", "int16_t", "int32_t", "int64_t", "byte"})
MAX_ELEMENTS = 1 << 24  # a fixed array larger than this in a type file is refused (bounds what a parser expands)
_MASK = (1 << 64) - 1
_IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
_MEMBER = re.compile(rf"^({_IDENT}(?:\.{_IDENT})?)\s+(.+)$", re.S)
_NAME_DIMS = re.compile(rf"^({_IDENT})((?:\s*\[\s*[^\]]*\s*\])*)$")
_DIM = re.compile(r"\[\s*([^\]]*?)\s*\]")


@dataclass(frozen=True)
class Member:
    """One member of an LCM struct: type name, member name and dimensions (int: fixed, str: sized by a member)."""

    type: str
    name: str
    dims: tuple[int | str, ...] = ()

    @property
    def primitive(self) -> bool:
        """Return True when the member's type is an LCM primitive (not a struct)."""
        return self.type in PRIMITIVES


@dataclass
class LcmStruct:
    """One parsed ``struct`` of an ``.lcm`` file (``package`` applied to its full name)."""

    name: str  # the struct's own name, e.g. leg_control_data_lcmt
    package: str
    members: list[Member]
    source: str = ""  # the file it came from, for error messages

    @property
    def full_name(self) -> str:
        """Return ``package.name`` (or ``name`` when the file has no package)."""
        return f"{self.package}.{self.name}" if self.package else self.name

    def base_hash(self) -> int:
        """Return the struct's own hash (members only, struct members' contents excluded), unsigned 64 bit."""
        v = 0x12345678
        for m in self.members:
            v = _hash_string(v, m.name)
            if m.primitive:
                v = _hash_string(v, m.type)
            v = _hash_byte(v, len(m.dims))
            for d in m.dims:
                v = _hash_byte(v, 1 if isinstance(d, str) else 0)
                v = _hash_string(v, str(d))
        return v & _MASK


def _signed(v: int) -> int:
    v &= _MASK
    return v - (1 << 64) if v >> 63 else v


def _hash_byte(v: int, c: int) -> int:
    # lcm-gen adds a C ``char``: signed on the platforms it is built for, so bytes over 127 count negative
    c = c - 256 if c > 127 else c
    v = _signed(v)
    return _signed(((v << 8) ^ (v >> 55)) + c)


def _hash_string(v: int, s: str) -> int:
    data = s.encode("utf-8")
    v = _hash_byte(v, len(data) & 0xFF)
    for c in data:
        v = _hash_byte(v, c)
    return v


def _strip_comments(text: str) -> str:
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    return re.sub(r"//[^\n]*", " ", text)


def parse_lcm(text: str, *, where: str = "type file") -> list[LcmStruct]:
    """Return the structs an ``.lcm`` file defines; ConfigError names the file, the struct and the bad text."""
    body = _strip_comments(text)
    package = ""
    found = re.match(rf"\s*package\s+({_IDENT}(?:\.{_IDENT})*)\s*;", body)
    if found:
        package = found.group(1)
        body = body[found.end() :]
    structs: list[LcmStruct] = []
    pos = 0
    pattern = re.compile(rf"\s*struct\s+({_IDENT})\s*\{{([^{{}}]*)\}}\s*;?", re.S)
    while pos < len(body):
        if not body[pos:].strip():
            break
        m = pattern.match(body, pos)
        if m is None:
            snippet = " ".join(body[pos:].split())[:60]
            raise ConfigError(f"{where}: expected 'struct NAME {{ ... }}', found {snippet!r}")
        structs.append(_parse_struct(m.group(1), package, m.group(2), where))
        pos = m.end()
    if not structs:
        raise ConfigError(f"{where}: defines no struct")
    return structs


def _parse_struct(name: str, package: str, body: str, where: str) -> LcmStruct:
    ctx = f"{where}: struct {name}"
    members: list[Member] = []
    seen: dict[str, Member] = {}
    tail = body.rsplit(";", 1)[-1].strip()
    if tail:
        raise ConfigError(f"{ctx}: member {' '.join(tail.split())!r} must end with ';'")
    for raw in body.split(";"):
        decl = " ".join(raw.split())
        if not decl:
            continue
        if decl.startswith("const "):
            continue  # constants do not travel in messages and do not enter the hash
        m = _MEMBER.match(decl)
        if m is None:
            raise ConfigError(f"{ctx}: cannot parse member {decl!r} (expected 'TYPE NAME[DIM]...;')")
        typ = m.group(1)
        for part in m.group(2).split(","):
            nd = _NAME_DIMS.match(part.strip())
            if nd is None:
                raise ConfigError(f"{ctx}: cannot parse member name {part.strip()!r} of type {typ}")
            dims: list[int | str] = []
            for d in _DIM.findall(nd.group(2)):
                dims.append(_parse_dim(d, seen, f"{ctx}.{nd.group(1)}"))
            member = Member(typ, nd.group(1), tuple(dims))
            if member.name in seen:
                raise ConfigError(f"{ctx}: member {member.name!r} is declared twice")
            seen[member.name] = member
            members.append(member)
    if not members:
        raise ConfigError(f"{ctx} has no members")
    return LcmStruct(name=name, package=package, members=members, source=where)


def _parse_dim(text: str, seen: dict[str, Member], ctx: str) -> int | str:
    if text.isdigit():
        size = int(text)
        if not 0 < size <= MAX_ELEMENTS:
            raise ConfigError(f"{ctx}: array size {size} must be in 1..{MAX_ELEMENTS}")
        return size
    ref = seen.get(text)
    if ref is None or ref.type not in INTEGER_TYPES or ref.dims:
        raise ConfigError(f"{ctx}: array size {text!r} must be a number or an earlier integer member")
    return text


@dataclass
class TypeRegistry:
    """Every known struct by full name, and the fingerprints that identify them in a log."""

    structs: dict[str, LcmStruct] = field(default_factory=dict)
    _fingerprints: dict[str, int] = field(default_factory=dict)

    def add(self, s: LcmStruct) -> None:
        """Register a struct (a later definition of the same full name replaces the earlier one)."""
        self.structs[s.full_name] = s
        self._fingerprints.clear()

    def add_file(self, path: Path) -> None:
        """Register every struct of one ``.lcm`` file; ConfigError names the file when it cannot be read."""
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError(f"cannot read LCM type file: {err}", path=path) from err
        for s in parse_lcm(text, where=str(path)):
            self.add(s)

    def add_dir(self, folder: Path) -> None:
        """Register every ``*.lcm`` file of a folder; ConfigError when it is not a folder or holds none."""
        if not folder.is_dir():
            raise ConfigError("LCM type folder not found", path=folder, parameter="lcm_types")
        files = sorted(folder.glob("*.lcm"))
        if not files:
            raise ConfigError("LCM type folder holds no .lcm files", path=folder)
        for f in files:
            self.add_file(f)

    def resolve(self, owner: LcmStruct, typ: str) -> LcmStruct:
        """Return the struct a member type names (same package first, then fully qualified, then bare)."""
        for key in (f"{owner.package}.{typ}" if owner.package and "." not in typ else None, typ):
            if key is not None and key in self.structs:
                return self.structs[key]
        bare = [s for s in self.structs.values() if s.name == typ]
        if len(bare) == 1:
            return bare[0]
        raise ConfigError(f"{owner.source}: struct {owner.name}: member type {typ!r} is not defined in any type file")

    def fingerprint(self, s: LcmStruct, parents: tuple[str, ...] = ()) -> int:
        """Return the 64-bit fingerprint a message of struct ``s`` starts with."""
        if s.full_name in parents:
            return 0
        if not parents and s.full_name in self._fingerprints:
            return self._fingerprints[s.full_name]
        v = s.base_hash()
        for m in s.members:
            if not m.primitive:
                v += self.fingerprint(self.resolve(s, m.type), (*parents, s.full_name))
        v &= _MASK
        v = ((v << 1) & _MASK) + (v >> 63)
        if not parents:
            self._fingerprints[s.full_name] = v
        return v

    def by_fingerprint(self) -> dict[int, LcmStruct]:
        """Return fingerprint -> struct for every registered struct."""
        return {self.fingerprint(s): s for s in self.structs.values()}


Decoded = dict[str, Any]
_FIXED = struct.Struct(">Q")


class MessageCodec:
    """Decodes and encodes one struct's messages (fingerprint checked; fixed layouts in one struct call)."""

    def __init__(self, registry: TypeRegistry, s: LcmStruct) -> None:
        self.struct = s
        self.fingerprint = registry.fingerprint(s)
        self.registry = registry
        self._flat = self._flat_format(s)

    def _flat_format(self, s: LcmStruct) -> tuple[struct.Struct, list[tuple[str, int, int, tuple[int, ...]]]] | None:
        """Return one struct.Struct for a struct of fixed-size primitives only, with member slices; else None."""
        fmt = ">"
        slices = []
        at = 0
        for m in s.members:
            if not m.primitive or m.type == "string" or any(isinstance(d, str) for d in m.dims):
                return None
            dims = tuple(int(d) for d in m.dims)
            count = 1
            for d in dims:
                count *= d
            fmt += f"{count}{PRIMITIVES[m.type]}"
            slices.append((m.name, at, at + count, dims))
            at += count
        return struct.Struct(fmt), slices

    def decode(self, data: bytes) -> Decoded:
        """Return the message as a dict of member -> value (numbers, tuples, nested dicts)."""
        if len(data) < 8:
            raise CorruptLog(f"{self.struct.name}: message of {len(data)} bytes is shorter than its fingerprint")
        (fp,) = _FIXED.unpack_from(data, 0)
        if fp != self.fingerprint:
            raise CorruptLog(f"{self.struct.name}: fingerprint {fp:#018x} is not the type's {self.fingerprint:#018x}")
        if self._flat is not None:
            st, slices = self._flat
            if len(data) != 8 + st.size:
                raise CorruptLog(f"{self.struct.name}: message has {len(data)} bytes, the type needs {8 + st.size}")
            values = st.unpack_from(data, 8)
            return {n: (values[a] if not dims else _shape(values[a:b], dims)) for n, a, b, dims in slices}
        out, end = self._decode_struct(self.struct, data, 8)
        if end != len(data):
            raise CorruptLog(f"{self.struct.name}: {len(data) - end} bytes left over after the message")
        return out

    def _decode_struct(self, s: LcmStruct, data: bytes, at: int) -> tuple[Decoded, int]:
        out: Decoded = {}
        for m in s.members:
            dims = [d if isinstance(d, int) else int(out[d]) for d in m.dims]
            if any(d < 0 for d in dims):
                raise CorruptLog(f"{s.name}.{m.name}: negative array length {dims}")
            out[m.name], at = self._decode_array(s, m, dims, data, at)
        return out, at

    def _decode_array(self, s: LcmStruct, m: Member, dims: list[int], data: bytes, at: int) -> tuple[Any, int]:
        if not dims:
            return self._decode_one(s, m, data, at)
        if m.primitive and m.type != "string" and len(dims) == 1:
            code = PRIMITIVES[m.type]
            size = struct.calcsize(f">{code}") * dims[0]
            if at + size > len(data):
                raise CorruptLog(f"{s.name}.{m.name}: {dims[0]} elements need {size} bytes, {len(data) - at} left")
            return struct.unpack_from(f">{dims[0]}{code}", data, at), at + size
        if dims[0] > len(data) - at:  # every element takes at least one byte: refuse before allocating
            raise CorruptLog(f"{s.name}.{m.name}: array length {dims[0]} exceeds the {len(data) - at} bytes left")
        items = []
        for _ in range(dims[0]):
            item, at = self._decode_array(s, m, dims[1:], data, at)
            items.append(item)
        return tuple(items), at

    def _decode_one(self, s: LcmStruct, m: Member, data: bytes, at: int) -> tuple[Any, int]:
        if m.type == "string":
            if at + 4 > len(data):
                raise CorruptLog(f"{s.name}.{m.name}: string length runs past the message end")
            (n,) = struct.unpack_from(">I", data, at)
            if n < 1 or at + 4 + n > len(data):
                raise CorruptLog(f"{s.name}.{m.name}: string of {n} bytes exceeds the {len(data) - at - 4} left")
            return data[at + 4 : at + 3 + n].decode("utf-8", errors="replace"), at + 4 + n
        if m.primitive:
            fmt = f">{PRIMITIVES[m.type]}"
            size = struct.calcsize(fmt)
            if at + size > len(data):
                raise CorruptLog(f"{s.name}.{m.name}: runs past the message end")
            value = struct.unpack_from(fmt, data, at)[0]
            return (bool(value) if m.type == "boolean" else value), at + size
        return self._decode_struct(self.registry.resolve(s, m.type), data, at)

    def encode(self, msg: Decoded) -> bytes:
        """Return the message bytes (fingerprint first) of a dict holding every member."""
        parts = [_FIXED.pack(self.fingerprint)]
        self._encode_struct(self.struct, msg, parts)
        return b"".join(parts)

    def _encode_struct(self, s: LcmStruct, msg: Decoded, parts: list[bytes]) -> None:
        for m in s.members:
            if m.name not in msg:
                raise ConfigError(f"{s.name}: no value for member {m.name!r}")
            dims = [d if isinstance(d, int) else int(msg[d]) for d in m.dims]
            self._encode_array(s, m, dims, msg[m.name], parts)

    def _encode_array(self, s: LcmStruct, m: Member, dims: list[int], value: Any, parts: list[bytes]) -> None:
        if not dims:
            if m.type == "string":
                raw = str(value).encode("utf-8")
                parts.append(struct.pack(">I", len(raw) + 1) + raw + b"\0")
            elif m.primitive:
                parts.append(struct.pack(f">{PRIMITIVES[m.type]}", value))
            else:
                self._encode_struct(self.registry.resolve(s, m.type), value, parts)
            return
        if len(value) != dims[0]:
            raise ConfigError(f"{s.name}.{m.name}: {len(value)} values for an array of {dims[0]}")
        if m.primitive and m.type != "string" and len(dims) == 1:
            parts.append(struct.pack(f">{dims[0]}{PRIMITIVES[m.type]}", *value))
            return
        for item in value:
            self._encode_array(s, m, dims[1:], item, parts)


def _shape(flat: tuple[Any, ...], dims: tuple[int, ...]) -> tuple[Any, ...]:
    if len(dims) == 1:
        return flat
    step = len(flat) // dims[0]
    return tuple(_shape(flat[i * step : (i + 1) * step], dims[1:]) for i in range(dims[0]))


Codec = Callable[[bytes], Decoded]


# the types bundled with rina-logs (importers/lcm_types/: MIT Cheetah-software's); the reader and the twin's
# writer share them, so they live with the codec rather than with either
BUNDLED_TYPES = Path(__file__).parent / "lcm_types"
BUNDLED = "<bundled>"


def type_registry(dirs: list[str] | None = None) -> TypeRegistry:
    """Return the bundled LCM types plus those of every folder in ``dirs`` (later folders override)."""
    reg = TypeRegistry()
    reg.add_dir(BUNDLED_TYPES)
    for d in dirs or []:
        if d != BUNDLED:
            reg.add_dir(Path(d))
    return reg
