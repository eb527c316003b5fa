"""puma-rt from Python: a control law written in Python joins a puma-rt run in place of the
built-in ``puma-controller`` process (over iceoryx2 shared memory, 1 ms tick).

    from puma_rt import Controller

    class Zero(Controller):
        def on_state(self, state, reference):
            return [0.0] * 6

    Zero().run()
"""

from .controller import Command, Controller, Reference, StateView, apply_rt, monotonic_ns
from .env import ConfigError, RunConfig, from_environment
from .messages import (
    CONTROLLER_EXTERNAL,
    N_JOINTS,
    ControllerFault,
    State,
    Tick,
    Voltage,
    layout,
)
from .scenario import dt_s, get, joint_vector, load_scenario
from . import pd_defaults

__version__ = "0.1.0"

__all__ = [
    "Command",
    "ConfigError",
    "Controller",
    "ControllerFault",
    "CONTROLLER_EXTERNAL",
    "N_JOINTS",
    "Reference",
    "RunConfig",
    "State",
    "StateView",
    "Tick",
    "Voltage",
    "apply_rt",
    "dt_s",
    "from_environment",
    "get",
    "joint_vector",
    "layout",
    "load_scenario",
    "monotonic_ns",
    "pd_defaults",
]
