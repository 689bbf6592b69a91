"""The plan message: one atomic ``std_msgs/Float64MultiArray`` per plan (docs/ros_interface.md).

* ``layout.dim[0..2]`` are *shape* entries: labels ``nodes``, ``nx``, ``nu``,
  ``size`` = N, nx, nu, ``stride`` = 0.
* ``layout.dim[3..]`` are *blocks*, in this order: ``plan_start`` (1), ``seq`` (1),
  ``times`` (N), ``x_nom`` (N*nx), ``u_nom`` (N*nu), ``u_ff`` (N*nu), ``K`` (N*nu*nx);
  ``size`` = number of doubles, ``stride`` = offset of the block in ``data``.
  Blocks are contiguous, row-major (C order), ``data_offset`` = 0.
* ``plan_start`` is the absolute plan start time [s] on the publishing node's
  clock (ROS time or sim time); ``times`` are node times *relative* to it [s]
  (so float64 keeps sub-microsecond resolution), ``times[0] == 0``.

:func:`plan_from_msg` validates at the boundary and raises
:class:`~slq_mpc.core.errors.PolicyError` naming the bad field.
"""
from __future__ import annotations

import array
from dataclasses import dataclass

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from slq_mpc.core.errors import PolicyError
from slq_mpc.core.policy import Policy

PLAN_SHAPE_LABELS = ('nodes', 'nx', 'nu')
PLAN_BLOCK_LABELS = ('plan_start', 'seq', 'times', 'x_nom', 'u_nom', 'u_ff', 'K')


@dataclass(frozen=True)
class PlanMessage:
    """A decoded plan: the policy (absolute times [s]) and the planner's sequence number."""

    policy: Policy
    seq: int


def _f64_array(a: np.ndarray) -> array.array:
    out = array.array('d')
    out.frombytes(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return out


def window(policy: Policy, window_s: float) -> Policy:
    """The nodes of ``policy`` that cover its first ``window_s`` seconds (one node past the
    window's end, so the plan is defined up to it); the whole policy for 0 or a longer
    window."""
    if window_s <= 0.0 or policy.t_end <= policy.t_start + window_s:
        return policy
    k = int(np.searchsorted(policy.times, policy.t_start + window_s, side='left')) + 1
    return Policy(policy.times[:k], policy.x_nom[:k], policy.u_nom[:k], policy.u_ff[:k],
                  policy.K[:k])


def plan_to_msg(policy: Policy, seq: int = 0, window_s: float = 0.0) -> Float64MultiArray:
    """Encode a :class:`Policy` (its first ``window_s`` seconds, 0: all) as one labelled
    ``Float64MultiArray`` (layout in the module doc)."""
    policy = window(policy, window_s)
    n, nx, nu = len(policy.times), policy.nx, policy.nu
    t0 = float(policy.times[0])
    blocks = (
        ('plan_start', np.array([t0])),
        ('seq', np.array([float(seq)])),
        ('times', policy.times - t0),
        ('x_nom', policy.x_nom),
        ('u_nom', policy.u_nom),
        ('u_ff', policy.u_ff),
        ('K', policy.K),
    )
    msg = Float64MultiArray()
    dims = [MultiArrayDimension(label=lab, size=s, stride=0)
            for lab, s in zip(PLAN_SHAPE_LABELS, (n, nx, nu))]
    offset = 0
    for label, a in blocks:
        dims.append(MultiArrayDimension(label=label, size=int(a.size), stride=offset))
        offset += int(a.size)
    msg.layout.dim = dims
    msg.layout.data_offset = 0
    msg.data = _f64_array(np.concatenate([np.ravel(a) for _, a in blocks]))
    return msg


@dataclass(frozen=True)
class _PlanShape:
    """The shape entries of a plan message: nodes N, state size nx, input size nu."""

    n: int
    nx: int
    nu: int

    def block_sizes(self) -> dict[str, int]:
        """Number of doubles of each block, by label."""
        n, nx, nu = self.n, self.nx, self.nu
        return dict(plan_start=1, seq=1, times=n, x_nom=n * nx, u_nom=n * nu, u_ff=n * nu,
                    K=n * nu * nx)


def _check_layout(msg: Float64MultiArray) -> list:
    """The layout's entries: count, labels, data_offset, integer sizes and strides, shape
    strides 0; returns ``layout.dim`` as a list."""
    dims = list(msg.layout.dim)
    want = len(PLAN_SHAPE_LABELS) + len(PLAN_BLOCK_LABELS)
    if len(dims) != want:
        raise PolicyError(f'plan layout.dim has {len(dims)} entries, expected {want}')
    labels = tuple(d.label for d in dims)
    if labels != PLAN_SHAPE_LABELS + PLAN_BLOCK_LABELS:
        bad = next(i for i, (a, b) in enumerate(
            zip(labels, PLAN_SHAPE_LABELS + PLAN_BLOCK_LABELS)) if a != b)
        raise PolicyError(f'plan layout.dim[{bad}] label is {labels[bad]!r}, expected '
                          f'{(PLAN_SHAPE_LABELS + PLAN_BLOCK_LABELS)[bad]!r}')
    if msg.layout.data_offset != 0:
        raise PolicyError(f'plan layout.data_offset must be 0, got {msg.layout.data_offset}')
    for i, d in enumerate(dims):
        for f in ('size', 'stride'):
            v = getattr(d, f)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise PolicyError(f'plan layout.dim[{i}] ({d.label!r}) {f} must be an '
                                  f'integer, got {v!r}')
    for i, d in enumerate(dims[:3]):
        if d.stride != 0:
            raise PolicyError(f'plan layout.dim[{i}] ({d.label!r}) is a shape entry: stride '
                              f'must be 0, got {d.stride}')
    return dims


def _plan_shape(dims: list) -> _PlanShape:
    """The shape entries as sizes: nodes >= 2, nx >= 1, nu >= 1."""
    n, nx, nu = (int(d.size) for d in dims[:3])
    if n < 2 or nx < 1 or nu < 1:
        raise PolicyError(f'plan shape nodes={n}, nx={nx}, nu={nu} is invalid '
                          '(need nodes >= 2, nx >= 1, nu >= 1)')
    return _PlanShape(n, nx, nu)


def _split_blocks(msg: Float64MultiArray, dims: list, shape: _PlanShape) -> dict:
    """``data`` cut into the blocks (flat float64 arrays by label), sizes, offsets and
    finiteness checked."""
    expect = shape.block_sizes()
    try:
        data = np.asarray(msg.data, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise PolicyError(f'plan data is not a float64 array: {exc}') from None
    offset = 0
    vals = {}
    for d in dims[3:]:
        if int(d.size) != expect[d.label]:
            raise PolicyError(f'plan block {d.label!r} has size {d.size}, '
                              f'expected {expect[d.label]}')
        if int(d.stride) != offset:
            raise PolicyError(f'plan block {d.label!r} starts at {d.stride}, expected {offset}')
        vals[d.label] = data[offset:offset + d.size]
        offset += int(d.size)
    if data.size != offset:
        raise PolicyError(f'plan data has {data.size} values, layout describes {offset}')
    for label, v in vals.items():
        if not np.all(np.isfinite(v)):
            raise PolicyError(f'plan block {label!r} contains NaN/Inf')
    return vals


def _check_times_and_seq(vals: dict) -> None:
    """plan_start >= 0, relative times from 0 and strictly increasing (also once made
    absolute), seq a non-negative integer."""
    if vals['plan_start'][0] < 0:
        raise PolicyError(f'plan block \'plan_start\' must be >= 0, got {vals["plan_start"][0]}')
    rel = vals['times']
    if rel[0] != 0.0:
        raise PolicyError(f'plan block \'times\' must start at 0 (relative), got {rel[0]}')
    if np.any(np.diff(rel) <= 0):
        raise PolicyError('plan block \'times\' is not strictly increasing')
    seq = vals['seq'][0]
    if seq != int(seq) or seq < 0:
        raise PolicyError(f'plan block \'seq\' must be a non-negative integer, got {seq}')
    if np.any(np.diff(vals['plan_start'][0] + rel) <= 0):
        raise PolicyError('plan blocks \'plan_start\' + \'times\' are not strictly increasing '
                          f'in float64 (plan_start {vals["plan_start"][0]:.6g} s too large)')


def plan_from_msg(msg: Float64MultiArray) -> PlanMessage:
    """Decode and validate a plan message; raise :class:`PolicyError` naming the bad field."""
    dims = _check_layout(msg)
    shape = _plan_shape(dims)
    vals = _split_blocks(msg, dims, shape)
    _check_times_and_seq(vals)
    n, nx, nu = shape.n, shape.nx, shape.nu
    policy = Policy(vals['plan_start'][0] + vals['times'],
                    vals['x_nom'].reshape(n, nx).copy(),
                    vals['u_nom'].reshape(n, nu).copy(),
                    vals['u_ff'].reshape(n, nu).copy(),
                    vals['K'].reshape(n, nu, nx).copy())
    return PlanMessage(policy=policy, seq=int(vals['seq'][0]))
