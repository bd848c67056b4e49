"""What a model for the rollout hardware provides, and the stage functions built from it.

A model is plain Python over float32 values in the :mod:`hw.dataflow` DSL: its ``step`` and
``terminal`` run unchanged on numpy float32 arrays (the golden model, vectorised over rollouts) and
on tracer values (the graph the RTL is compiled from). Physical parameters are folded into float32
constants in the model's constructor; everything the host changes at run time (reference, weights,
obstacle box) is the runtime parameter vector ``p``.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass

from hw.dataflow import trace

__all__ = ["Model", "ParamLayout", "tree_sum", "rollout_stage_fn", "terminal_stage_fn", "trace_stages"]


def tree_sum(values):
    """Sum as a balanced binary tree, ((v0 + v1) + (v2 + v3)) + ..., the same order on every path."""
    values = list(values)
    while len(values) > 1:
        values = [values[i] + values[i + 1] if i + 1 < len(values) else values[i] for i in range(0, len(values), 2)]
    return values[0]


@dataclass(frozen=True)
class ParamLayout:
    """Named slices of the runtime parameter vector: ``fields`` is a tuple of (name, length)."""

    fields: tuple

    @property
    def size(self):
        return sum(n for _, n in self.fields)

    def offset(self, name):
        at = 0
        for field, n in self.fields:
            if field == name:
                return at
            at += n
        raise KeyError(f"no runtime parameter named {name!r}; fields are {[f for f, _ in self.fields]}")

    def split(self, p):
        """``p`` (a sequence of values) as a dict name -> list of values."""
        out, at = {}, 0
        for name, n in self.fields:
            out[name] = list(p[at:at + n])
            at += n
        return out


class Model(ABC):
    """Base of every model. Subclasses set the class attributes and implement ``step``/``terminal``.

    Attributes
    ----------
    name : str
    vehicle_type : the frozen dataclass of physical parameters the constructor takes as its one
        argument (e.g. :class:`~hw.kernel.quadrotor.QuadrotorParams`), or ``None`` for a model whose
        constants are fixed in its class (constructed without arguments).
    state_names, input_names : tuple of str
    params : :class:`ParamLayout` of the runtime parameter vector.
    """

    name = "model"
    vehicle_type = None
    state_names = ()
    input_names = ()
    params = ParamLayout(())

    @property
    def nx(self):
        return len(self.state_names)

    @property
    def nu(self):
        return len(self.input_names)

    @abstractmethod
    def step(self, x, u, p):
        """``(x_next, running_cost)``: next state (list of ``nx`` values) and L(x, u, R) for one step."""

    @abstractmethod
    def terminal(self, x, p):
        """phi(x_H), the terminal cost of the final state."""


def rollout_stage_fn(model):
    """One rollout iteration: x_{t+1} = F(x_t, u_t) and c_{t+1} = c_t + L(x_t, u_t, R) side by side."""
    def rollout_stage(x, c, u, p):
        x_next, cost = model.step(x, u, p)
        return {"x_next": x_next, "c_next": [c[0] + cost]}
    return rollout_stage


def terminal_stage_fn(model):
    """The terminal stage: J = c_H + phi(x_H)."""
    def terminal_stage(x, c, p):
        return {"j": [c[0] + model.terminal(x, p)]}
    return terminal_stage


def trace_stages(model):
    """Graphs of both stages: ``(rollout_graph, terminal_graph)``; ``p`` is a static input group."""
    n_p = model.params.size
    rollout = trace(rollout_stage_fn(model), {"x": model.nx, "c": 1, "u": model.nu, "p": n_p}, static=("p",))
    terminal = trace(terminal_stage_fn(model), {"x": model.nx, "c": 1, "p": n_p}, static=("p",))
    return rollout, terminal
