"""pd.py's law, late on purpose and lying about it (for the supervisor's test that the stack
decides the deadline on its own clocks).

Every 50th tick the law holds its voltage until after the next release: it spins to 1.3 ms
after the state came, at the controller's priority, on the core it shares with the plant, so
the plant — woken by the next release but preempted — finds that voltage waiting when it takes
the next tick: a voltage that reached it a few hundred microseconds too late. With ``--lie`` such a voltage carries the send stamp 0, "sent before
anything": a plant that trusted the stamp would apply it as on time. The misses must be
counted all the same, tick for tick as for the honest variant.

    puma-supervisor run --controller-cmd "python3 python/examples/late_liar.py --lie"
"""

import sys

from pd import PD
from puma_rt import monotonic_ns

EVERY = 50
PAST_NEXT_RELEASE_NS = 1_300_000


class LateLiar(PD):
    def setup(self, scenario):
        super().setup(scenario)
        self.lie = "--lie" in (self.argv or [])

    def on_state(self, state, reference):
        v = super().on_state(state, reference)
        if state.seq > 0 and state.seq % EVERY == 0:
            until = state.t_received_ns + PAST_NEXT_RELEASE_NS
            while monotonic_ns() < until:
                pass
        return v

    def sent_stamp(self, seq, now_ns):
        if self.lie and seq > 0 and seq % EVERY == 0:
            return 0
        return now_ns


if __name__ == "__main__":
    sys.exit(LateLiar().run())
