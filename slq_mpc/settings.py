"""Documented settings: one frozen dataclass per component is the one source of each parameter.

A field made with :func:`setting` carries its default, description, unit and allowed range;
a field made with :func:`section` nests another settings class (dotted names, ``slip.chi``).
Everything else is generated from that: ROS parameters and their descriptors
(``slq_mpc.ros.params``), ``--help`` texts, the params files in ``config/`` and the
parameter tables in ``docs/`` (``slq-mpc config``), and the checks of user input::

    @dataclass(frozen=True)
    class GateSettings:
        stamp_timeout_s: float = setting(0.5, 'older header stamps are rejected', 's',
                                         lo=0.001, hi=60.0)

        def __post_init__(self):
            validate(self)

Values are checked by :func:`validate` (type, range, choices, length); a bad value raises
:class:`slq_mpc.errors.ConfigError` naming the parameter, the value and what is allowed.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, fields
from typing import Any, Iterable, Mapping

from slq_mpc.errors import ConfigError

KINDS = ('bool', 'int', 'float', 'str', 'floats', 'ints', 'strs')


@dataclass(frozen=True)
class Spec:
    """One parameter: dotted ``name``, ``default``, description ``doc``, ``unit``, inclusive
    bounds ``lo``/``hi`` (every element of a sequence; ``lo_open``: the lower bound is
    exclusive), ``choices``, a fixed ``length`` of a sequence (None: any), ``read_only``
    (set at start-up only) and ``kind`` (one of :data:`KINDS`)."""

    name: str
    default: Any
    doc: str
    unit: str = ''
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple | None = None
    length: int | None = None
    read_only: bool = False
    kind: str = 'float'

    @property
    def is_sequence(self) -> bool:
        return self.kind in ('floats', 'ints', 'strs')

    def range_text(self) -> str:
        """The allowed values in words, e.g. ``in (0, 10]`` or ``one of a, b``."""
        parts = []
        if self.choices:
            parts.append('one of ' + ', '.join(str(c) for c in self.choices))
        if self.lo is not None or self.hi is not None:
            lo = '-inf' if self.lo is None else f'{self.lo:g}'
            hi = 'inf' if self.hi is None else f'{self.hi:g}'
            br = '(' if self.lo_open or self.lo is None else '['
            parts.append(f'{"each " if self.is_sequence else ""}in {br}{lo}, {hi}'
                         f'{"]" if self.hi is not None else ")"}')
        if self.length is not None:
            parts.append(f'{self.length} values')
        return '; '.join(parts)

    def coerce(self, value: Any) -> Any:
        """``value`` converted to this kind (ints to float, lists to tuples); ConfigError if
        it has the wrong type. Ranges are checked by :meth:`check`."""
        try:
            return _coerce(self.kind, value)
        except (TypeError, ValueError):
            raise ConfigError(f'{self.name}={value!r}: expected {_KIND_TEXT[self.kind]}'
                              ) from None

    def check(self, value: Any) -> str:
        """'' if the (coerced) ``value`` is allowed, else the reason, naming the parameter."""
        items = list(value) if self.is_sequence else [value]
        if self.length is not None and len(items) != self.length:
            return f'{self.name} needs {self.length} values, got {len(items)}'
        for v in items:
            if isinstance(v, float) and not math.isfinite(v):
                return f'{self.name}={value!r} must be finite'
            if self.choices and v not in self.choices:
                return f'{self.name}={v!r} is not {self.range_text()}'
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                low = self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo)
                high = self.hi is not None and v > self.hi
                if low or high:
                    unit = f' {self.unit}' if self.unit else ''
                    return f'{self.name}={v!r}{unit} is not {self.range_text()}'
        return ''


_KIND_TEXT = {'bool': 'true or false', 'int': 'an integer', 'float': 'a number',
              'str': 'a string', 'floats': 'a list of numbers', 'ints': 'a list of integers',
              'strs': 'a list of strings'}


def _scalar(kind: str, v: Any) -> Any:
    if kind == 'bool':
        if not isinstance(v, bool):
            raise TypeError(v)
        return v
    if kind == 'str':
        if not isinstance(v, str):
            raise TypeError(v)
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)) and not hasattr(v, '__float__'):
        raise TypeError(v)
    if kind == 'int':
        if float(v) != int(v):
            raise ValueError(v)
        return int(v)
    return float(v)


def _coerce(kind: str, v: Any) -> Any:
    if kind in ('floats', 'ints', 'strs'):
        if isinstance(v, (str, bytes)) or not hasattr(v, '__iter__'):
            raise TypeError(v)
        return tuple(_scalar(kind[:-1], a) for a in v)
    return _scalar(kind, v)


def _kind_of(default: Any) -> str:
    if isinstance(default, bool):
        return 'bool'
    if isinstance(default, int):
        return 'int'
    if isinstance(default, float):
        return 'float'
    if isinstance(default, str):
        return 'str'
    if isinstance(default, tuple) and default:
        kinds = {_kind_of(a) for a in default}
        if kinds <= {'int', 'float'}:
            return 'floats' if 'float' in kinds else 'ints'
        if kinds == {'str'}:
            return 'strs'
    raise TypeError(f'cannot infer the kind of default {default!r}: pass kind=')


def setting(default: Any, doc: str, unit: str = '', lo: float | None = None,
            hi: float | None = None, *, lo_open: bool = False, choices: Iterable | None = None,
            length: int | None = None, read_only: bool = False, kind: str | None = None):
    """A dataclass field with its documentation and allowed values (see :class:`Spec`).

    Sequence defaults are tuples (immutable); ``kind`` is inferred from the default unless
    given (needed for an empty tuple).
    """
    kind = kind or _kind_of(default)
    if kind not in KINDS:
        raise TypeError(f'kind must be one of {KINDS}, got {kind!r}')
    meta = {'spec': Spec('', default, doc, unit, lo, hi, lo_open,
                         tuple(choices) if choices is not None else None, length, read_only,
                         kind)}
    return dataclasses.field(default=default, metadata=meta)


def section(cls: type, doc: str = '', prefix: str | None = None):
    """A nested settings field of class ``cls``; its parameters are ``<prefix>.<name>`` with
    ``prefix`` the field name by default ('' puts them at the top level)."""
    return dataclasses.field(default_factory=cls,
                             metadata={'section': cls, 'doc': doc, 'prefix': prefix})


def _prefix(f: dataclasses.Field) -> str:
    p = f.metadata.get('prefix')
    return f.name if p is None else p


def _join(prefix: str, name: str) -> str:
    return f'{prefix}.{name}' if prefix else name


def specs(cls: type, prefix: str = '') -> tuple[Spec, ...]:
    """Every parameter of settings class ``cls`` (sections flattened), with dotted names."""
    out = []
    for f in fields(cls):
        if 'section' in f.metadata:
            out += specs(f.metadata['section'], _join(prefix, _prefix(f)))
        elif 'spec' in f.metadata:
            out.append(dataclasses.replace(f.metadata['spec'], name=_join(prefix, f.name)))
    return tuple(out)


def validate(obj: Any, error: type = ConfigError) -> None:
    """Check every :func:`setting` field of ``obj`` (not its sections: they check
    themselves); converts values in place (ints to floats, lists to tuples). Raises
    ``error`` (a ConfigError subclass of the caller's layer)."""
    for f in fields(obj):
        spec = f.metadata.get('spec')
        if spec is None:
            continue
        spec = dataclasses.replace(spec, name=f.name)
        try:
            value = spec.coerce(getattr(obj, f.name))
        except ConfigError as exc:
            raise error(str(exc)) from None
        why = spec.check(value)
        if why:
            raise error(why)
        object.__setattr__(obj, f.name, value)


def to_flat(obj: Any, prefix: str = '') -> dict[str, Any]:
    """``{'dotted.name': value}`` of every parameter of ``obj`` (sequences as lists)."""
    out: dict[str, Any] = {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if 'section' in f.metadata:
            out.update(to_flat(v, _join(prefix, _prefix(f))))
        elif 'spec' in f.metadata:
            out[_join(prefix, f.name)] = list(v) if isinstance(v, tuple) else v
    return out


def flatten(nested: Mapping, prefix: str = '') -> dict[str, Any]:
    """A nested mapping (YAML sections) as dotted names."""
    out: dict[str, Any] = {}
    for k, v in nested.items():
        if isinstance(v, Mapping):
            out.update(flatten(v, _join(prefix, str(k))))
        else:
            out[_join(prefix, str(k))] = v
    return out


def unknown_names(cls: type, names: Iterable[str]) -> list[str]:
    """The names that are not parameters of ``cls``, each with a close match if one exists."""
    known = [s.name for s in specs(cls)]
    out = []
    for n in names:
        if n not in known:
            near = difflib.get_close_matches(n, known, n=1)
            out.append(f'{n!r}' + (f' (did you mean {near[0]!r}?)' if near else ''))
    return out


def from_flat(cls: type, flat: Mapping[str, Any], base: Any = None, where: str = '') -> Any:
    """An instance of ``cls`` from dotted (or nested) names over ``base`` (default: the
    defaults). Unknown names, wrong types and values out of range raise ConfigError naming
    the parameter (and ``where``, e.g. the file)."""
    flat = flatten(flat)
    bad = unknown_names(cls, flat)
    at = f' in {where}' if where else ''
    if bad:
        raise ConfigError(f'unknown parameter{"s" if len(bad) > 1 else ""} {", ".join(bad)}'
                          f'{at}')
    try:
        return _build(cls, flat, base if base is not None else cls(), '')
    except ConfigError as exc:
        raise type(exc)(f'{exc}{at}') from None


def _build(cls: type, flat: Mapping[str, Any], base: Any, prefix: str) -> Any:
    """``base`` with the values of ``flat`` for ``cls``'s fields; the class's own
    ``validate`` (in ``__post_init__``) checks and converts them, raising its layer's error,
    which gets the section prefix here."""
    kw = {}
    for f in fields(cls):
        if 'section' in f.metadata:
            sub = _join(prefix, _prefix(f))
            if not sub or any(k.startswith(sub + '.') for k in flat):
                kw[f.name] = _build(f.metadata['section'], flat, getattr(base, f.name), sub)
        elif 'spec' in f.metadata and _join(prefix, f.name) in flat:
            kw[f.name] = flat[_join(prefix, f.name)]
    try:
        return dataclasses.replace(base, **kw) if kw else base
    except ConfigError as exc:
        text = str(exc)
        raise type(exc)(f'{prefix}.{text}' if prefix and not text.startswith(prefix)
                        else text) from None


def markdown_table(cls: type, prefix: str = '') -> str:
    """The parameters of ``cls`` as a Markdown table (name, default, unit, range, meaning)."""
    rows = ['| parameter | default | unit | allowed | description |',
            '|---|---|---|---|---|']
    for s in specs(cls, prefix):
        default = list(s.default) if isinstance(s.default, tuple) else s.default
        doc = s.doc.replace('|', '\\|') + (' (start-up only)' if s.read_only else '')
        rows.append(f'| `{s.name}` | `{default!r}` | {s.unit} | {s.range_text()} | {doc} |')
    return '\n'.join(rows)


def nested(flat: Mapping[str, Any]) -> dict:
    """Dotted names back into nested mappings (for YAML)."""
    out: dict = {}
    for k, v in flat.items():
        d = out
        *heads, last = k.split('.')
        for h in heads:
            d = d.setdefault(h, {})
        d[last] = v
    return out
