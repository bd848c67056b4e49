"""MPPI kernels written once in the dataflow DSL: the quadrotor and a planar double integrator."""

from .model import Model, ParamLayout, tree_sum, rollout_stage_fn, terminal_stage_fn, trace_stages
from .quadrotor import Quadrotor, QuadrotorParams
from .double_integrator import DoubleIntegrator

__all__ = ["Model", "ParamLayout", "tree_sum", "rollout_stage_fn", "terminal_stage_fn", "trace_stages",
           "Quadrotor", "QuadrotorParams", "DoubleIntegrator", "MODELS", "get_model"]

#: Model name -> class, for configuration files and the command line.
MODELS = {"quadrotor": Quadrotor, "double_integrator": DoubleIntegrator}


def get_model(name, vehicle=None):
    """The model ``name`` built for ``vehicle`` (``None``: the model's default).

    ``ValueError`` naming an unknown model, or a vehicle given to a model without vehicle parameters;
    ``TypeError`` for a vehicle of the wrong class. An array's model comes from
    :meth:`hw.config.ArrayConfig.build_model`, which passes the configuration's vehicle.
    """
    if name not in MODELS:
        raise ValueError(f"Unknown model {name!r}; expected one of {', '.join(MODELS)}")
    cls = MODELS[name]
    if vehicle is None:
        return cls()
    if cls.vehicle_type is None:
        raise ValueError(f"model {name!r} has no vehicle parameters (its constants are fixed); got {vehicle!r}")
    if not isinstance(vehicle, cls.vehicle_type):
        raise TypeError(f"model {name!r} takes a {cls.vehicle_type.__name__} vehicle, not {type(vehicle).__name__}")
    return cls(vehicle)
