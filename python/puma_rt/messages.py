"""ctypes mirrors of the samples of a puma-rt run (``shared/runtime/src/messages.rs``).

Same field names, order and types as the Rust ``#[repr(C)]`` structs, and the same iceoryx2
type names (``type_name()``), so a Python process opens the services the supervisor created.
None of them has implicit padding (``layout()`` and the unit tests check it; a Rust test
compares ``python3 -m puma_rt.layout`` with ``std::mem::offset_of!``).
"""

import ctypes

N_JOINTS = 6

#: ``seq`` value meaning "none".
NO_SEQ = 2**64 - 1

# TickMode
TICK_HELLO = 0
TICK_RUN = 1
TICK_SAFE_STOP = 2
TICK_SHUTDOWN = 3

#: Tick.flags bit: the reference is Cartesian and ``x_d`` is valid.
TICK_FLAG_CARTESIAN = 1
#: Tick.flags bit: lock-step mode; the controller also wakes the supervisor.
TICK_FLAG_LOCKSTEP = 2

# State.flags bits
STATE_FLAG_BRAKED = 1
STATE_FLAG_VOLTAGE_HELD = 2
STATE_FLAG_FAULT = 4

# ControllerKind
CONTROLLER_ANSMC = 0
CONTROLLER_SMC = 1
CONTROLLER_PD = 2
#: What a controller outside the workspace (this package) publishes.
CONTROLLER_EXTERNAL = 3

#: Voltage.flags bit: this tick's command was withheld.
VOLTAGE_FLAG_WITHHELD = 1

_u64 = ctypes.c_uint64
_u32 = ctypes.c_uint32
_f64 = ctypes.c_double
_vec6 = _f64 * N_JOINTS
_vec3 = _f64 * 3


class Tick(ctypes.Structure):
    """Supervisor -> plant, controller: release of tick ``seq`` with the reference."""

    _fields_ = [
        ("seq", _u64),
        ("mode", _u32),
        ("flags", _u32),
        ("t_release_ns", _u64),
        ("t_sent_ns", _u64),
        ("sim_time_ns", _u64),
        ("q_d", _vec6),
        ("qd_d", _vec6),
        ("qdd_d", _vec6),
        ("x_d", _vec3),
    ]

    @staticmethod
    def type_name() -> str:
        return "puma::Tick"


class State(ctypes.Structure):
    """Plant -> controller, supervisor: the joint state at the end of tick ``seq``'s step."""

    _fields_ = [
        ("seq", _u64),
        ("applied_voltage_seq", _u64),
        ("t_voltage_received_ns", _u64),
        ("t_tick_received_ns", _u64),
        ("t_sent_ns", _u64),
        ("compute_ns", _u64),
        ("late_voltage_seq", _u64),
        ("t_late_voltage_received_ns", _u64),
        ("rejected_voltages", _u64),
        ("stale_voltages", _u64),
        ("poll_ns", _u64),
        ("build_id", _u64),
        ("flags", _u32),
        ("saturated_mask", _u32),
        ("rt_granted", _u32),
        ("commands_applied", _u32),
        ("q", _vec6),
        ("qd", _vec6),
        ("v_applied", _vec6),
        ("tau_motor", _vec6),
        ("disturbance", _vec6),
    ]

    @staticmethod
    def type_name() -> str:
        return "puma::State"


class Voltage(ctypes.Structure):
    """Controller -> plant, supervisor: the voltage command of tick ``seq``."""

    _fields_ = [
        ("seq", _u64),
        ("t_state_received_ns", _u64),
        ("t_sent_ns", _u64),
        ("compute_ns", _u64),
        ("poll_ns", _u64),
        ("build_id", _u64),
        ("controller", _u32),
        ("rt_granted", _u32),
        ("faults_applied", _u32),
        ("flags", _u32),
        ("v", _vec6),
        ("sigma", _vec6),
        ("u_eq", _vec6),
        ("corrective", _vec6),
        ("weight_norm", _f64),
    ]

    @staticmethod
    def type_name() -> str:
        return "puma::Voltage"


class ControllerFault(ctypes.Structure):
    """Supervisor -> controller: a stack fault (an external controller only counts them)."""

    _fields_ = [
        ("seq", _u64),
        ("kind", _u32),
        ("reserved", _u32),
        ("start_tick", _u64),
        ("end_tick", _u64),
        ("value", _f64),
        ("seed", _u64),
    ]

    @staticmethod
    def type_name() -> str:
        return "puma::ControllerFault"


MESSAGE_TYPES = (Tick, State, Voltage, ControllerFault)


def layout() -> dict:
    """``{type_name: {"size", "align", "fields": {name: offset}}}`` of the four samples."""
    out = {}
    for t in MESSAGE_TYPES:
        out[t.type_name()] = {
            "size": ctypes.sizeof(t),
            "align": ctypes.alignment(t),
            "fields": {name: getattr(t, name).offset for name, _ in t._fields_},
        }
    return out


def padding_bytes(t) -> int:
    """Bytes of ``t`` not covered by a field (0 for every sample)."""
    return ctypes.sizeof(t) - sum(getattr(t, name).size for name, _ in t._fields_)
