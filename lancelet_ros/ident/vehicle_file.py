"""The vehicle file with identified values written in, everything else as it was.

A careful text edit, not a re-dump: ruamel.yaml's round-trip parser gives the line and column
of each value, and only that value's characters change, so comments, flow lists, nulls and
line breaks stay byte for byte. A key the file leaves out (`mass.buoyancy_offset`, a unit's
own `gain`, a new `coefficients:` section) is inserted before the first key of its mapping
(inline for a flow mapping), or at the end of the file for a new top-level section. The
result is read back and checked to give the identified values.
"""
from __future__ import annotations

import io
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import yaml

from lancelet_ros.ident.parameters import ParameterError, get_value, parse_path

_TOKEN = re.compile(r'[^\s,\]\}#]+')


def format_number(v: float) -> str:
    """A YAML 1.1 float (PyYAML reads `1e-05` as a string: the mantissa keeps a dot)."""
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f'cannot write a non-finite value {v!r} into a vehicle file')
    s = f'{v:.10g}'
    mant, e, exp = s.partition('e')
    if '.' not in mant:
        mant += '.0'
    return mant + (e + exp if e else '')


def _flow(value: Any) -> str:
    if isinstance(value, dict):
        return '{' + ', '.join(f'{k}: {_flow(v)}' for k, v in value.items()) + '}'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_flow(v) for v in value) + ']'
    if isinstance(value, bool) or value is None:
        return {True: 'true', False: 'false', None: 'null'}[value]
    if isinstance(value, (int, float)):
        return format_number(value) if isinstance(value, float) else str(value)
    return str(value)


def _parse(text: str):
    from ruamel.yaml import YAML
    return YAML(typ='rt').load(io.StringIO(text))


def _position(parent, key) -> tuple[int, int]:
    """(line, column), 0-based, where the value parent[key] starts in the text."""
    if isinstance(parent, dict):
        return parent.lc.value(key)
    return parent.lc.item(key)


def _replace_token(lines: list[str], pos: tuple[int, int], new: str) -> None:
    """Replace the value starting at pos: a plain scalar, or a flow list / mapping up to its
    matching bracket (which may be on a later line)."""
    line, col = pos
    if lines[line][col:col + 1] in ('[', '{'):
        depth, i, j = 0, line, col
        while i < len(lines):
            ch = lines[i][j] if j < len(lines[i]) else '\n'
            if ch in '[{':
                depth += 1
            elif ch in ']}':
                depth -= 1
                if depth == 0:
                    rest = lines[i][j + 1:]
                    lines[line] = lines[line][:col] + new + rest
                    del lines[line + 1:i + 1]
                    return
            j += 1
            if j >= len(lines[i]):
                i, j = i + 1, 0
        raise ValueError(f'line {line + 1}: unclosed bracket')
    m = _TOKEN.match(lines[line], col)
    if m is None:
        raise ValueError(f'line {line + 1}: no value at column {col + 1}')
    lines[line] = lines[line][:col] + new + lines[line][m.end():]


def _edit_one(text: str, keys: tuple[str, ...], identified: dict) -> str:
    """`text` with the value at `keys` from the `identified` document written in."""
    root = _parse(text)
    lines = text.splitlines(keepends=True)
    node, parent, pkey = root, None, None
    for i, key in enumerate(keys):
        if not isinstance(node, (dict, list)):
            # a scalar where the path goes on (a sensor's scalar bias): the whole value anew
            _replace_token(lines, _position(parent, pkey), _flow(_at(identified, keys[:i])))
            return ''.join(lines)
        if isinstance(node, dict):
            if key not in node:
                return _insert(text, lines, root, node, parent, pkey, key,
                               _at(identified, keys[:i + 1]))
            if node[key] is None and i < len(keys) - 1:
                _replace_token(lines, _position(node, key),
                               _flow(_at(identified, keys[:i + 1])))
                return ''.join(lines)
            parent, pkey, node = node, key, node[key]
        else:
            idx = _index(node, key)
            parent, pkey, node = node, idx, node[idx]
    _replace_token(lines, _position(parent, pkey), _flow(_at(identified, keys)))
    return ''.join(lines)


def _index(items: list, key: str) -> int:
    if key.lstrip('-').isdigit():
        return int(key) % len(items)
    for i, item in enumerate(items):
        if isinstance(item, dict) and item.get('name') == key:
            return i
    raise ParameterError(f'no item named `{key}`')


def _at(doc: Any, keys: Sequence[str]) -> Any:
    for key in keys:
        doc = doc[_index(doc, key)] if isinstance(doc, list) else doc[key]
    return doc


def _insert(text: str, lines: list[str], root, node, parent, pkey, key: str, value) -> str:
    if not isinstance(node, dict):
        raise ParameterError(f'cannot add `{key}` to a list')
    entry = f'{key}: {_flow(value)}'
    if node is root:
        out = text if text.endswith('\n') else text + '\n'
        if isinstance(value, dict):
            body = ''.join(f'  {k}: {_flow(v)}\n' for k, v in value.items())
            return out + f'{key}:\n' + body
        return out + entry + '\n'
    if len(node) == 0:
        # an empty flow mapping `{}` (or a null): the whole value anew
        _replace_token(lines, _position(parent, pkey), '{' + entry + '}')
        return ''.join(lines)
    first = next(iter(node))
    line, col = node.lc.key(first)
    if node.fa.flow_style():
        lines[line] = lines[line][:col] + entry + ', ' + lines[line][col:]
    else:
        lines.insert(line, ' ' * col + entry + '\n')
    return ''.join(lines)


def edit_vehicle_text(text: str, identified: dict, paths: Iterable[str],
                      header: Sequence[str] = ()) -> str:
    """The vehicle file `text` with each path's value taken from the `identified` document
    (the one `parameters.set_values` made); `header` lines go on top as comments."""
    for path in paths:
        text = _edit_one(text, parse_path(path), identified)
    if header:
        text = ''.join(f'# {h}\n' if h else '#\n' for h in header) + text
    return text


def write_vehicle_file(source_path: str, identified: dict, values: Mapping[str, Any],
                       out_path: str, header: Sequence[str] = ()) -> str:
    """Write `out_path`: the file at `source_path` with the values at the paths of `values`
    (path -> number or a whole YAML value, as set in `identified`) written in; checked by
    reading it back. Returns out_path."""
    with open(source_path) as f:
        text = f.read()
    out = edit_vehicle_text(text, identified, list(values), header)
    back = yaml.safe_load(out)
    for path, v in values.items():
        if not isinstance(v, (int, float)):
            got, want = _at(back, parse_path(path)), _at(identified, parse_path(path))
            try:
                ok = bool(np.allclose(np.asarray(got, float), np.asarray(want, float),
                                      rtol=1e-9, atol=1e-15))
            except (TypeError, ValueError):
                ok = got == want
            if not ok:
                raise ValueError(f'{out_path}: `{path}` does not read back as written')
            continue
        got = get_value(back, path, out_path)
        if not math.isclose(got, float(v), rel_tol=1e-9, abs_tol=1e-15):
            raise ValueError(f'{out_path}: `{path}` reads back as {got!r}, wrote {v!r}')
    with open(out_path, 'w') as f:
        f.write(out)
    return out_path
