"""pd.py's law, failing at tick 500 (for the supervisor's test of a law that raises: the run
must end with the traceback's last line, `RuntimeError: law diverged at tick 500`)."""

from pd import PD

FAIL_AT = 500


class Raises(PD):
    def on_state(self, state, reference):
        if state.seq >= FAIL_AT:
            raise RuntimeError(f"law diverged at tick {state.seq}")
        return super().on_state(state, reference)


if __name__ == "__main__":
    Raises().run()
