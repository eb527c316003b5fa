"""The PD law of pd.py with NumPy arrays (NumPy is needed for this example only)."""

import numpy as np

from puma_rt import Controller
from puma_rt.pd_defaults import pd_gains


class NumpyPD(Controller):
    def setup(self, scenario):
        kp, kd = pd_gains(scenario)
        self.kp, self.kd = np.array(kp), np.array(kd)

    def on_state(self, state, reference):
        e = np.array(reference.q) - np.array(state.q)
        ed = np.array(reference.qd) - np.array(state.qd)
        return self.kp * e + self.kd * ed


if __name__ == "__main__":
    NumpyPD().run()
