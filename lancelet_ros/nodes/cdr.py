"""Publishing the stack's messages without rclpy's field-by-field conversion.

rclpy serializes a message by converting it, field by field, into the C message of its type
and handing that to the rmw: 15 to 25 us for an Odometry or an Imu on the development machine,
of which the rmw's publish of the serialized bytes is about 3. The stack publishes ~1,000
messages per sim second, each publisher the same strings (frame ids, joint names) and the same
sequence lengths every time: its messages share one CDR layout, and only the numbers change.

`Packer(msg)` serializes `msg` once with rclpy, finds where each number sits in those bytes
(trials.mcap_columns.cdr_layout, from the type's ros2msg definition) and compiles a function
that packs a message's numbers between the template's constant bytes (length prefixes,
strings) with one `struct` call: bytes of rclpy's length that rclpy reads back as the message
rclpy's own bytes give (tested for every type the stack publishes); where rclpy leaves
alignment and the end of its buffer as it finds them in memory, they are zeros here. A message
whose strings or sequence lengths differ from the template's is not packed (`packer(msg)`
returns None).

`fast_publish(pub)` makes `pub.publish(msg)` publish the packed bytes; a message the packer
does not fit gets a new template, and a publisher whose layout keeps changing (a
DiagnosticArray) goes back to rclpy's serialization for good after REBUILDS templates.
`fast_publishers(node)` does it for every publisher of a node.
"""
from __future__ import annotations

import re
import struct
import sys
from collections.abc import Callable
from typing import Any

from rclpy.serialization import serialize_message

# numpy dtypes of trials.mcap_columns.PRIMITIVES -> struct codes
_CODES = {'<f8': 'd', '<f4': 'f', '<i8': 'q', '<u8': 'Q', '<i4': 'i', '<u4': 'I', '<i2': 'h',
          '<u2': 'H', 'i1': 'b', 'u1': 'B'}
_PATH = re.compile(r'^[A-Za-z_]\w*(\[\d+\])?(\.[A-Za-z_]\w*(\[\d+\])?)*$')
REBUILDS = 3      # new templates a publisher may need before it stays with rclpy's serializer


class Unsupported(Exception):
    """A message this packer cannot lay out (a field type or name it does not handle)."""


def type_name(msg_type: type) -> str:
    """'pkg/Name' of a generated message class (its module is pkg.msg._name)."""
    return f'{msg_type.__module__.split(".")[0]}/{msg_type.__name__}'


_SCHEMAS: dict[str, dict] = {}


def _schemas(name: str) -> dict:
    if name not in _SCHEMAS:
        from lancelet_ros.nodes.recorder import message_definition
        from lancelet_ros.trials.mcap_columns import parse_schema
        _SCHEMAS[name] = parse_schema(name, message_definition(name))
    return _SCHEMAS[name]


class Packer:
    """The CDR bytes of messages with `template`'s strings and sequence lengths (see the
    module docstring): `packer(msg)` -> bytes, or None when `msg` does not fit."""

    def __init__(self, template: Any):
        from lancelet_ros.trials.mcap_columns import Unindexed, cdr_layout
        if sys.byteorder != 'little':
            raise Unsupported('arrays are copied as they sit in memory: little-endian only')
        name = type_name(type(template))
        data = serialize_message(template)
        try:
            layout = cdr_layout(_schemas(name), name, data)
        except Unindexed as e:
            raise Unsupported(f'{name}: {e}') from None
        # rclpy's buffer may run past the message (its size estimate; what is there is left
        # as found in memory): the packed bytes keep its length, with zeros
        if layout.size > len(data):
            raise Unsupported(f'{name}: the layout needs {layout.size} of {len(data)} bytes')
        # what the bytes between the numbers hold: the encapsulation header, the length
        # prefixes and the strings; the rest is alignment, which rclpy's serializer leaves
        # as it finds it in memory (here: zeros)
        kept = bytearray(len(data))
        kept[:4] = data[:4]
        for p in layout.prefixes:
            kept[p:p + 4] = data[p:p + 4]
        for offset, dtype, count in layout.fields.values():
            if dtype == 'S':
                kept[offset:offset + count] = data[offset:offset + count]
        fmt, args, consts = ['<'], [], {}
        checks = _shape_checks(template, 'm', consts)
        pos = 0

        def const(chunk: bytes) -> None:
            if chunk:
                key = f'_c{len(consts)}'
                consts[key] = chunk
                fmt.append(f'{len(chunk)}s')
                args.append(key)

        for path, (offset, dtype, count) in sorted(layout.fields.items(),
                                                   key=lambda item: item[1][0]):
            if not _PATH.match(path):
                raise Unsupported(f'{name}: field {path!r} is not a Python attribute path')
            value = _value(template, path)
            if dtype == 'S':                         # a string: part of the template
                continue
            if offset < pos:
                raise Unsupported(f'{name}: fields overlap at {path}')
            const(bytes(kept[pos:offset]))
            size = struct.calcsize(_CODES[dtype])
            if count is None:
                if not isinstance(value, (int, float)):
                    raise Unsupported(f'{name}: {path} is a {type(value).__name__}')
                fmt.append(_CODES[dtype])
                args.append(f'm.{path}')
                pos = offset + size
            else:
                if not hasattr(value, 'tobytes') or _itemsize(value) != size:
                    raise Unsupported(f'{name}: {path} is not an array of {dtype}')
                fmt.append(f'{count * size}s')
                args.append(f'm.{path}.tobytes()')
                pos = offset + count * size
        const(bytes(kept[pos:]))
        source = (f'def pack(m):\n'
                  f'    if {" or ".join(checks) or "False"}:\n'
                  f'        return None\n'
                  f'    return _pack({", ".join(args)})\n')
        scope = dict(consts, _pack=struct.Struct(''.join(fmt)).pack)
        exec(compile(source, f'<cdr packer of {name}>', 'exec'), scope)   # noqa: S102
        self._pack: Callable[[Any], bytes | None] = scope['pack']

    def __call__(self, msg: Any) -> bytes | None:
        return self._pack(msg)


def _shape_checks(msg: Any, path: str, consts: dict) -> list[str]:
    """Conditions under which a message is not laid out as `msg` (a string or the length of a
    sequence, empty ones included, that differs), as expressions on `path`; the strings'
    values go into `consts`."""
    out = []
    for name, ftype in msg.get_fields_and_field_types().items():
        value, here = getattr(msg, name), f'{path}.{name}'
        if ftype.startswith(('string', 'wstring')):
            key = f'_s{len(consts)}'
            consts[key] = value
            out.append(f'{here} != {key}')
            continue
        if ftype.startswith('sequence<'):
            out.append(f'len({here}) != {len(value)}')
        if isinstance(value, (list, tuple)):         # of strings or of messages
            for i, item in enumerate(value):
                if isinstance(item, str):
                    key = f'_s{len(consts)}'
                    consts[key] = item
                    out.append(f'{here}[{i}] != {key}')
                elif hasattr(item, 'get_fields_and_field_types'):
                    out.extend(_shape_checks(item, f'{here}[{i}]', consts))
        elif hasattr(value, 'get_fields_and_field_types'):
            out.extend(_shape_checks(value, here, consts))
    return out


def _value(msg: Any, path: str) -> Any:
    for part in path.split('.'):
        attr, _, index = part.partition('[')
        msg = getattr(msg, attr)
        if index:
            msg = msg[int(index[:-1])]
    return msg


def _itemsize(array: Any) -> int:
    return getattr(array, 'itemsize', None) or getattr(getattr(array, 'dtype', None),
                                                       'itemsize', 0)


class PackedPublish:
    """`pub.publish` after fast_publish: Packer bytes when the message fits the template,
    rclpy's serialization otherwise (a new template first, REBUILDS of them at most)."""
    packed = True

    def __init__(self, pub: Any):
        self.publish, self.msg_type = pub.publish, pub.msg_type
        self.packer: Packer | None = None
        self.rebuilds = 0

    def __call__(self, msg: Any) -> None:
        if type(msg) is not self.msg_type:
            self.publish(msg)             # bytes as they are; rclpy refuses another type
            return
        if self.packer is not None:
            data = self.packer(msg)
            if data is not None:
                self.publish(data)
                return
        if self.rebuilds < REBUILDS:
            self.rebuilds += 1
            try:
                self.packer = Packer(msg)
            except Unsupported:
                self.rebuilds = REBUILDS
        self.publish(msg)


def fast_publish(pub: Any) -> None:
    """Make `pub.publish(msg)` publish `Packer` bytes (see the module docstring); bytes given
    to it are published as they are."""
    if not getattr(pub.publish, 'packed', False):
        pub.publish = PackedPublish(pub)


def fast_publishers(node: Any) -> None:
    """fast_publish for every publisher `node` has now."""
    for pub in node.publishers:
        fast_publish(pub)
