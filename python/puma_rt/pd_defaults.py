"""The PD law's default gains, the one place they are defined (the Rust built-in ``pd`` uses
the same numbers). Scenario keys: ``[controller.pd] kp = [...], kd = [...]``."""

#: Proportional gains, V/rad.
KP = [300.0, 300.0, 300.0, 100.0, 100.0, 100.0]
#: Derivative gains, V/(rad/s).
KD = [15.0, 15.0, 15.0, 3.0, 3.0, 3.0]


def pd_gains(scenario: dict):
    """``(kp, kd)`` of the scenario's ``[controller.pd]`` table (a number or six numbers each,
    finite and >= 0, as the Rust scenario accepts), the defaults above where absent."""
    from .scenario import joint_vector

    out = []
    for key, default in (("kp", KP), ("kd", KD)):
        g = joint_vector(scenario, f"controller.pd.{key}", default)
        for i, x in enumerate(g):
            if x < 0.0:
                raise ValueError(
                    f"scenario: controller.pd.{key}: joint {i + 1} = {x} is out of range: "
                    "accepted a finite number >= 0"
                )
        out.append(g)
    return out[0], out[1]
