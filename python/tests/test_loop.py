"""The controller loop against services made here (Python playing supervisor and plant):
the start-up repeat, the fault count, stale and non-finite states, lock-step wake-ups, safe
stop and shutdown."""

import ctypes
import math
import os
import shutil
import sys
import tempfile
import threading
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

try:
    import iceoryx2 as iox
except ImportError:  # pragma: no cover
    iox = None

from puma_rt import Command, Controller  # noqa: E402
from puma_rt import env as E  # noqa: E402
from puma_rt import messages as m  # noqa: E402
from puma_rt.controller import _Runner  # noqa: E402


class Law(Controller):
    def __init__(self):
        self.calls = []

    def setup(self, scenario):
        self.setup_with = scenario

    def on_state(self, state, reference):
        self.calls.append((state.seq, reference.seq, reference.x))
        v = [state.seq + 0.5 * i + reference.q[i] for i in range(6)]
        if state.seq == 5:
            return Command(v, sigma=[1.0] * 6, weight_norm=2.5)
        return v


@unittest.skipIf(iox is None, "iceoryx2 not installed")
class Loop(unittest.TestCase):
    def setUp(self):
        iox.set_log_level(iox.LogLevel.Fatal)
        self.dir = tempfile.mkdtemp(prefix="pr", dir="/tmp")
        scen = os.path.join(self.dir, "s.toml")
        with open(scen, "w") as f:
            f.write('name = "t"\n[controller.pd]\nkp = 1\n')
        run = f"t{os.getpid()}"
        self.cfg = E.RunConfig(
            run_id=run,
            scenario_path=scen,
            ipc_root=os.path.join(self.dir, "r") + "/",
            ipc_prefix=f"pumapytest{os.getpid()}_",
            service_prefix=f"pumapytest/{run}",
            node_name=f"puma-controller/{run}",
            connect_timeout_ms=5000,
            watchdog_ms=60_000,
        )
        os.mkdir(self.cfg.ipc_root, 0o700)
        c = iox.config.default()
        c.global_cfg.root_path = iox.Path.new(self.cfg.ipc_root)
        c.global_cfg.prefix = iox.FileName.new(self.cfg.ipc_prefix)
        self.node = (
            iox.NodeBuilder.new()
            .name(iox.NodeName.new(f"puma-supervisor/{run}"))
            .config(c)
            .signal_handling_mode(iox.SignalHandlingMode.Disabled)
            .create(iox.ServiceType.Ipc)
        )

        def pubsub(suffix, t, w, r, n):
            return (
                self.node.service_builder(iox.ServiceName.new(self.cfg.service(suffix)))
                .publish_subscribe(t)
                .max_publishers(w)
                .max_subscribers(r)
                .max_nodes(n)
                .history_size(1)
                .subscriber_max_buffer_size(1024)
                .subscriber_max_borrowed_samples(2)
                .enable_safe_overflow(True)
                .create()
            )

        def event(suffix):
            return (
                self.node.service_builder(iox.ServiceName.new(self.cfg.service(suffix)))
                .event()
                .max_notifiers(2)
                .max_listeners(1)
                .max_nodes(3)
                .event_id_max_value(1)
                .create()
            )

        self.svc = [
            pubsub("tick", m.Tick, 1, 2, 3),
            pubsub("state", m.State, 1, 2, 3),
            pubsub("voltage", m.Voltage, 1, 2, 3),
            pubsub("controller-fault", m.ControllerFault, 1, 1, 2),
            event("plant/wake"),
            event("controller/wake"),
            event("supervisor/wake"),
        ]
        tick, state, voltage, fault, plant, ctrl, sup = self.svc
        self.tick_pub = tick.publisher_builder().create()
        self.state_pub = state.publisher_builder().create()
        self.fault_pub = fault.publisher_builder().create()
        self.volt_sub = voltage.subscriber_builder().buffer_size(1024).create()
        self.wake_ctrl = ctrl.notifier_builder().create()
        self.plant_listener = plant.listener_builder().create()
        self.sup_listener = sup.listener_builder().create()

        self.law = Law()
        self.status = None

        def run():
            self.status = _Runner(self.law, self.cfg).run()

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def tearDown(self):
        self.thread.join(5)
        self.tick_pub = self.state_pub = self.fault_pub = self.volt_sub = None
        self.wake_ctrl = self.plant_listener = self.sup_listener = None
        self.svc = None
        self.node = None
        shutil.rmtree(self.dir, ignore_errors=True)

    def send(self, tick=None, state=None):
        if tick is not None:
            self.tick_pub.send_copy(tick)
        if state is not None:
            self.state_pub.send_copy(state)
        self.wake_ctrl.notify()

    def voltages(self, wait=0.1):
        time.sleep(wait)
        out = []
        while True:
            s = self.volt_sub.receive()
            if s is None:
                return out
            out.append(m.Voltage.from_buffer_copy(m.Voltage.from_address(s.payload_ptr)))
            s.delete()

    @staticmethod
    def tick(seq, mode=m.TICK_RUN, flags=0):
        t = m.Tick(seq=seq, mode=mode, flags=flags, sim_time_ns=seq * 1_000_000)
        t.q_d[:] = [0.01 * i for i in range(6)]
        t.x_d[:] = [1.0, 2.0, 3.0]
        return t

    @staticmethod
    def state(seq, q=0.0):
        s = m.State(seq=seq)
        s.q[:] = [q] * 6
        return s

    def test_protocol(self):
        # Start-up: hello tick 0 repeated until voltage 0 is back (as the supervisor does).
        got = []
        for _ in range(300):
            self.send(self.tick(0, m.TICK_HELLO), self.state(0))
            got = self.voltages(0.02)
            if got:
                break
        self.assertTrue(got, "no voltage 0")
        v = got[-1]
        self.assertEqual((v.seq, v.controller, v.faults_applied, v.flags), (0, 3, 0, 0))
        self.assertEqual(v.v[:], [0.0 + 0.5 * i + 0.01 * i for i in range(6)])
        self.assertEqual(self.law.setup_with["controller"]["pd"]["kp"], 1)
        self.assertEqual(self.law.calls[0], (0, 0, None))
        # Fault commands are counted, once each, and the repeated tick 0 carries the count
        # without running the law again.
        for seq in (1, 2, 2):
            self.fault_pub.send_copy(m.ControllerFault(seq=seq))
        self.send(self.tick(0, m.TICK_HELLO))
        got = self.voltages()
        self.assertTrue(got)
        self.assertEqual((got[-1].seq, got[-1].faults_applied), (0, 2))
        self.assertEqual(got[-1].v[:], v.v[:])
        self.assertEqual(len(self.law.calls), 1)
        self.plant_listener.try_wait()
        self.sup_listener.try_wait()
        # Tick 1 with state 0: stale, nothing. Then state 1: voltage 1, plant and (lock-step)
        # supervisor woken.
        self.send(self.tick(1, m.TICK_RUN, m.TICK_FLAG_LOCKSTEP | m.TICK_FLAG_CARTESIAN))
        self.assertEqual(self.voltages(), [])
        self.send(state=self.state(1))
        got = self.voltages()
        self.assertEqual([x.seq for x in got], [1])
        self.assertGreaterEqual(got[0].t_sent_ns, got[0].t_state_received_ns)
        self.assertGreater(got[0].t_state_received_ns, 0)
        self.assertEqual(got[0].faults_applied, 2)
        self.assertTrue(self.plant_listener.try_wait())
        self.assertTrue(self.sup_listener.try_wait())
        self.assertEqual(self.law.calls[-1], (1, 1, [1.0, 2.0, 3.0]))
        # Not lock-step: the supervisor is not woken.
        self.send(self.tick(2), self.state(2))
        self.assertEqual([x.seq for x in self.voltages()], [2])
        self.assertFalse(self.sup_listener.try_wait())
        # A non-finite state: nothing.
        self.send(self.tick(3), self.state(3, q=math.nan))
        self.assertEqual(self.voltages(), [])
        # An older tick than the one handled: nothing.
        self.send(self.tick(1), self.state(1))
        self.assertEqual(self.voltages(), [])
        # Sigma and the rest when the law gives them, zeros again when it does not.
        self.send(self.tick(5), self.state(5))
        got = self.voltages()
        self.assertEqual((got[0].sigma[:], got[0].weight_norm), ([1.0] * 6, 2.5))
        self.send(self.tick(6), self.state(6))
        got = self.voltages()
        self.assertEqual((got[0].sigma[:], got[0].weight_norm), ([0.0] * 6, 0.0))
        # Safe stop: nothing sent, the law not run.
        n = len(self.law.calls)
        self.send(self.tick(7, m.TICK_SAFE_STOP), self.state(7))
        self.assertEqual(self.voltages(), [])
        self.assertEqual(len(self.law.calls), n)
        # Shutdown ends the loop with status 0.
        self.send(self.tick(8, m.TICK_SHUTDOWN))
        self.thread.join(5)
        self.assertFalse(self.thread.is_alive())
        self.assertEqual(self.status, 0)


if __name__ == "__main__":
    unittest.main()
