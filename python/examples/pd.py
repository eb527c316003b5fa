"""A PD law on the joint errors in plain Python floats: v = kp (q_d - q) + kd (qd_d - qd).

Gains: the scenario's [controller.pd] kp, kd (puma_rt.pd_defaults where absent).
    puma-supervisor run --controller-cmd "python3 python/examples/pd.py"
"""

from puma_rt import Controller
from puma_rt.pd_defaults import pd_gains


class PD(Controller):
    def setup(self, scenario):
        self.kp, self.kd = pd_gains(scenario)

    def on_state(self, state, reference):
        kp, kd, q, qd, q_d, qd_d = self.kp, self.kd, state.q, state.qd, reference.q, reference.qd
        v = []
        for i in range(6):
            e = q_d[i] - q[i]
            ed = qd_d[i] - qd[i]
            v.append(kp[i] * e + kd[i] * ed)
        return v


if __name__ == "__main__":
    PD().run()
