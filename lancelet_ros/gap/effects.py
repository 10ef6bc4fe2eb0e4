"""The effect library: candidate unmodelled effects, in the `--inject` vocabulary.

One vocabulary for two users: `lancelet trial --inject SPEC` changes the simulated truth with
these effects, and the gap diagnosis (step 4) fits and reports them in the same words. A spec is

    EFFECT[:TARGET]=V[,V...]

    buoyancy_offset=N          N, added to B - W (params.mass.buoyancy_offset)
    cg_offset=X,Y,Z            m, body FLU, added to r_G
    thrust_loss:ACTUATOR=F     fraction of thrust lost, 0..1 (thruster gain times 1 - F)
    thruster_lag=S             s, every thruster's motor time constant
    thruster_deadband=D        duty fraction, every thruster's dead zone, 0..1
    current=X,Y,Z              m/s, ENU, added to the environment's current
    drag_scale=K               factor on the damping (times the file's scale)
    added_mass_scale=K         factor on the added mass (times the file's scale)
    sensor_bias:CHANNEL=V      channel units, added to a measured trial channel
    sensor_gain:CHANNEL=K      factor on a measured trial channel
    sensor_latency:CHANNEL=S   s, delay of a measured trial channel

Plant effects change a copy of the `VehicleParams` (`apply_to_params`); sensor effects change
the measured channels of a trial and nothing in the plant (`sensor_effects` picks them out).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.trials.trial_csv import UNITS


class EffectError(InputError):
    """A spec that does not parse or does not fit the vehicle; the message names the spec."""


@dataclass(frozen=True)
class EffectKind:
    """What one effect name means: its target, its numbers, their unit and their bounds."""
    name: str
    target: str | None          # 'actuator' | 'channel' | None (applies to the whole vehicle)
    fields: tuple[str, ...]     # names of the numbers, in spec order
    unit: str
    lo: float = -math.inf       # bounds, inclusive, on every number
    hi: float = math.inf
    sensor: bool = False        # True: changes a measured channel, not the plant
    help: str = ''


KINDS: dict[str, EffectKind] = {k.name: k for k in (
    EffectKind('buoyancy_offset', None, ('force',), 'N', help='added to B - W'),
    EffectKind('cg_offset', None, ('x', 'y', 'z'), 'm', help='added to r_G, body FLU'),
    EffectKind('thrust_loss', 'actuator', ('fraction',), '1', 0.0, 1.0,
               help='fraction of the thruster\'s thrust lost'),
    EffectKind('thruster_lag', None, ('time_constant',), 's', 0.0, 60.0,
               help='every thruster\'s motor time constant'),
    EffectKind('thruster_deadband', None, ('deadband',), '1', 0.0, 0.99,
               help='every thruster\'s dead zone, duty fraction'),
    EffectKind('current', None, ('x', 'y', 'z'), 'm/s', -20.0, 20.0,
               help='water current, ENU, added to the file\'s'),
    EffectKind('drag_scale', None, ('factor',), '1', 0.0, 100.0, help='factor on damping'),
    EffectKind('added_mass_scale', None, ('factor',), '1', 0.0, 100.0,
               help='factor on added mass'),
    EffectKind('sensor_bias', 'channel', ('bias',), 'channel units', sensor=True,
               help='added to the channel'),
    EffectKind('sensor_gain', 'channel', ('gain',), '1', -100.0, 100.0, sensor=True,
               help='factor on the channel'),
    EffectKind('sensor_latency', 'channel', ('latency',), 's', 0.0, 10.0, sensor=True,
               help='delay of the channel'),
)}


@dataclass(frozen=True)
class Effect:
    """One effect: `effect` is a name in KINDS, `target` an actuator or channel name or None,
    `params` its numbers by field name (e.g. {'x': 0.0, 'y': 0.0, 'z': -0.002})."""
    effect: str
    target: str | None
    params: Mapping[str, float]

    def __post_init__(self):
        kind = KINDS.get(self.effect)
        spec = format_effect(self, check=False)
        if kind is None:
            raise EffectError(f'`{spec}`: unknown effect `{self.effect}`; valid: '
                              f'{", ".join(KINDS)}')
        if kind.target and not self.target:
            raise EffectError(f'`{spec}`: {self.effect} needs a target '
                              f'({self.effect}:{kind.target.upper()}=...)')
        if not kind.target and self.target:
            raise EffectError(f'`{spec}`: {self.effect} takes no target, got `{self.target}`')
        if set(self.params) != set(kind.fields):
            raise EffectError(f'`{spec}`: {self.effect} needs {len(kind.fields)} number(s) '
                              f'({", ".join(kind.fields)}), got {len(self.params)}')
        clean = {}
        for f in kind.fields:
            v = self.params[f]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise EffectError(f'`{spec}`: {f} must be a number, got {v!r}')
            v = float(v)
            if math.isnan(v) or math.isinf(v):
                raise EffectError(f'`{spec}`: {f} must be finite, got {v}')
            if not kind.lo <= v <= kind.hi:
                raise EffectError(f'`{spec}`: {f} must be in [{_num(kind.lo)}, '
                                  f'{_num(kind.hi)}] {kind.unit}, got {_num(v)}')
            clean[f] = v
        # an ordered plain dict of floats; the dataclass stays frozen (no reassignment)
        object.__setattr__(self, 'params', clean)

    def __hash__(self) -> int:
        return hash((self.effect, self.target, tuple(self.params.items())))

    @property
    def kind(self) -> EffectKind:
        return KINDS[self.effect]

    @property
    def values(self) -> tuple[float, ...]:
        """The numbers in spec order (what a fit varies)."""
        return tuple(self.params[f] for f in self.kind.fields)

    @property
    def is_sensor(self) -> bool:
        return self.kind.sensor

    def with_values(self, values: Sequence[float]) -> Effect:
        """The same effect with other numbers (validated), e.g. from a fit."""
        values = list(values)
        if len(values) != len(self.kind.fields):
            raise EffectError(f'`{format_effect(self)}`: needs {len(self.kind.fields)} '
                              f'number(s), got {len(values)}')
        return Effect(self.effect, self.target, dict(zip(self.kind.fields, values)))

    def __str__(self) -> str:
        return format_effect(self)


def _num(v: float) -> str:
    """Shortest text that reads back to the same float ('0.02', '-3', '1e-05')."""
    if math.isinf(v):
        return 'inf' if v > 0 else '-inf'
    r = repr(float(v))
    return r.removesuffix('.0')


def format_effect(effect: Effect, check: bool = True) -> str:
    """The spec string of an effect; `parse_effect(format_effect(e)) == e`."""
    head = effect.effect + (f':{effect.target}' if effect.target else '')
    kind = KINDS.get(effect.effect)
    names = kind.fields if kind and set(kind.fields) == set(effect.params) else effect.params
    vals = []
    for f in names:
        v = effect.params[f]
        vals.append(_num(v) if isinstance(v, (int, float)) and not isinstance(v, bool)
                    else str(v))
    return f'{head}={",".join(vals)}'


def parse_effect(spec: str) -> Effect:
    """Parse one `EFFECT[:TARGET]=V[,V...]` spec; EffectError names the spec and the fault."""
    if not isinstance(spec, str):
        raise EffectError(f'an effect spec must be text, got {spec!r}')
    text = spec.strip()
    if '=' not in text:
        raise EffectError(f'`{spec}`: expected EFFECT[:TARGET]=VALUE, e.g. buoyancy_offset=-0.1')
    head, _, rhs = text.partition('=')
    name, colon, target = head.strip().partition(':')
    name, target = name.strip(), target.strip()
    kind = KINDS.get(name)
    if kind is None:
        raise EffectError(f'`{spec}`: unknown effect `{name}`; valid: {", ".join(KINDS)}')
    if kind.target and not target:
        raise EffectError(f'`{spec}`: {name} needs a target: {name}:{kind.target.upper()}=...')
    if not kind.target and colon:
        raise EffectError(f'`{spec}`: {name} takes no target (got `:{target}`)')
    parts = [p.strip() for p in rhs.split(',')]
    if len(parts) != len(kind.fields) or any(p == '' for p in parts):
        raise EffectError(f'`{spec}`: {name} takes {len(kind.fields)} number(s) '
                          f'({",".join(kind.fields)}) in {kind.unit}, got '
                          f'{len([p for p in parts if p])}')
    values = []
    for f, p in zip(kind.fields, parts):
        try:
            values.append(float(p))
        except ValueError:
            raise EffectError(f'`{spec}`: {f} must be a number in {kind.unit}, got `{p}`') \
                from None
    return Effect(name, target or None, dict(zip(kind.fields, values)))


def parse_effects(specs: Iterable[str], params: VehicleParams | None = None,
                  channels: Sequence[str] | None = None) -> list[Effect]:
    """Parse several specs; with `params` / `channels`, also check the targets exist."""
    effects = [parse_effect(s) for s in specs]
    for e in effects:
        check_target(e, params, channels)
    return effects


def check_target(effect: Effect, params: VehicleParams | None = None,
                 channels: Sequence[str] | None = None) -> None:
    """Raise EffectError if the target is not a thruster of `params` / one of `channels`."""
    kind = effect.kind
    if kind.target == 'actuator' and params is not None:
        valid = [t.name for t in params.thrusters]
        if effect.target not in valid:
            raise EffectError(f'`{format_effect(effect)}`: {params.name} has no thruster '
                              f'`{effect.target}`; valid: {", ".join(valid)}')
    if kind.target == 'channel' and channels is not None and effect.target not in channels:
        raise EffectError(f'`{format_effect(effect)}`: no measured channel `{effect.target}`; '
                          f'valid: {", ".join(channels)}')


def describe_effect(effect: Effect) -> str:
    """One line for a person: what the effect does, with units."""
    p, e = effect.params, effect.effect
    if e == 'buoyancy_offset':
        return f'net buoyancy B - W {p["force"]:+.4g} N'
    if e == 'cg_offset':
        return f'CG moved by ({p["x"]:+.4g}, {p["y"]:+.4g}, {p["z"]:+.4g}) m (body FLU)'
    if e == 'thrust_loss':
        return f'{effect.target} loses {100 * p["fraction"]:.3g}% of its thrust'
    if e == 'thruster_lag':
        return f'thruster time constant {p["time_constant"]:.4g} s'
    if e == 'thruster_deadband':
        return f'thruster dead zone {p["deadband"]:.4g} duty'
    if e == 'current':
        return f'water current ({p["x"]:+.4g}, {p["y"]:+.4g}, {p["z"]:+.4g}) m/s (ENU)'
    if e == 'drag_scale':
        return f'damping times {p["factor"]:.4g}'
    if e == 'added_mass_scale':
        return f'added mass times {p["factor"]:.4g}'
    if e == 'sensor_bias':
        unit = UNITS.get(effect.target, '(channel units)')
        side = 'high' if p['bias'] >= 0 else 'low'
        return f'{effect.target} reads {abs(p["bias"]):.4g} {unit} too {side}'
    if e == 'sensor_gain':
        return f'{effect.target} reads {p["gain"]:.4g} times the truth'
    return f'{effect.target} arrives {p["latency"]:.4g} s late'


# ---- applying -------------------------------------------------------------------------------

def plant_effects(effects: Iterable[Effect]) -> list[Effect]:
    return [e for e in effects if not e.is_sensor]


def sensor_effects(effects: Iterable[Effect]) -> list[Effect]:
    """The sensor_* effects, which the trial writer applies to the measured channels."""
    return [e for e in effects if e.is_sensor]


def apply_to_params(params: VehicleParams, effects: Iterable[Effect]) -> VehicleParams:
    """A new VehicleParams with the plant effects applied; `params` is not changed.

    Offsets (buoyancy, CG, current) and factors (thrust loss, scales) compose when repeated;
    thruster_lag and thruster_deadband set the value. Sensor effects are skipped: they change
    the measurement, not the vehicle (see `sensor_effects`).
    """
    mass, hydro, env = params.mass, params.hydro, params.environment
    thrusters = list(params.thrusters)
    for e in effects:
        if e.is_sensor:
            continue
        check_target(e, params)
        p = e.params
        if e.effect == 'buoyancy_offset':
            mass = dataclasses.replace(mass, buoyancy_offset=mass.buoyancy_offset + p['force'])
        elif e.effect == 'cg_offset':
            mass = dataclasses.replace(mass, r_G=mass.r_G + np.array([p['x'], p['y'], p['z']]))
        elif e.effect == 'thrust_loss':
            thrusters = [dataclasses.replace(t, gain=t.gain * (1.0 - p['fraction']))
                         if t.name == e.target else t for t in thrusters]
        elif e.effect == 'thruster_lag':
            thrusters = [dataclasses.replace(t, time_constant=p['time_constant'])
                         for t in thrusters]
        elif e.effect == 'thruster_deadband':
            thrusters = [dataclasses.replace(t, deadband=p['deadband']) for t in thrusters]
        elif e.effect == 'current':
            env = dataclasses.replace(
                env, current=env.current + np.array([p['x'], p['y'], p['z']]))
        elif e.effect == 'drag_scale':
            hydro = dataclasses.replace(hydro, drag_scale=hydro.drag_scale * p['factor'])
        elif e.effect == 'added_mass_scale':
            hydro = dataclasses.replace(hydro,
                                        added_mass_scale=hydro.added_mass_scale * p['factor'])
        else:  # pragma: no cover - KINDS and this chain are kept in step
            raise EffectError(f'`{format_effect(e)}`: no rule to apply {e.effect}')
    return params.replace(mass=mass, hydro=hydro, environment=env, thrusters=tuple(thrusters))


def sensor_faults(effects: Iterable[Effect]) -> tuple[dict, dict, dict]:
    """(bias, gain, latency) dicts channel -> value from the sensor effects (composed)."""
    bias: dict[str, float] = {}
    gain: dict[str, float] = {}
    latency: dict[str, float] = {}
    for e in sensor_effects(effects):
        ch = e.target
        if e.effect == 'sensor_bias':
            bias[ch] = bias.get(ch, 0.0) + e.params['bias']
        elif e.effect == 'sensor_gain':
            gain[ch] = gain.get(ch, 1.0) * e.params['gain']
        else:
            latency[ch] = latency.get(ch, 0.0) + e.params['latency']
    return bias, gain, latency


def apply_to_channels(t: np.ndarray, channels: Mapping[str, np.ndarray],
                      effects: Iterable[Effect]) -> dict[str, np.ndarray]:
    """New channel arrays with the sensor effects: y = gain * x(t - latency) + bias.

    Delegates to `sensors.channels.apply_channel_faults` (linear interpolation for the delay,
    the first value held until t0 + latency, roll and yaw kept wrapped). Inputs are not changed.
    """
    from lancelet_ros.sensors.channels import apply_channel_faults
    effects = sensor_effects(effects)
    for e in effects:
        check_target(e, channels=list(channels))
    bias, gain, latency = sensor_faults(effects)
    return apply_channel_faults(np.asarray(t, dtype=float), dict(channels), bias, gain, latency)
