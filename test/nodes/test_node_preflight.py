"""The controller node checks its configuration with the preflight grid at the measured rate."""
from __future__ import annotations

import math
import os
import time

from diagnostic_msgs.msg import DiagnosticStatus

from circumnav_ros.core.params import ControllerParams, PAPER_DESIGN
from circumnav_ros.ros.preflight_monitor import (InlineRunner, PreflightMonitor,
                                                 ProcessRunner, SAMPLES)
from node_support import connect

PAPER_LAW = dict(PAPER_DESIGN, k1=14.0, k2=0.5, kappa=7.0, saturation='clip')


def _feed(ros, ctrl, peer, n: int = 30, period_ns: int = 10_000_000) -> None:
    for k in range(1, n + 1):
        peer.send(0.9, sec=k * period_ns // 10 ** 9, nanosec=k * period_ns % 10 ** 9)
        assert ros.spin_until(lambda: ctrl.supervisor.accepted == k)


def test_a_configuration_the_grid_marks_unsafe_warns_even_while_stopped(ros):
    """The WARN of the preflight shows beside the watchdog's ERROR: nothing masks it."""
    ctrl, peer = connect(ros, range_timeout=0.2, **PAPER_LAW)
    _feed(ros, ctrl, peer)
    # the check ran (synchronously in tests) at the measured 100 Hz; the timer takes it
    assert ros.spin_until(lambda: ctrl.monitor.rate == 100.0)
    assert ctrl.monitor.warnings and 'cross a barrier at 100 Hz' in ctrl.monitor.warnings[0]
    # ranges stop: ERROR (no usable range) and the preflight WARN reason, together
    assert ros.spin_until(lambda: any(lv == DiagnosticStatus.ERROR and 'no usable range' in m
                                      and 'preflight' in m for lv, m in peer.levels))


def test_the_default_design_passes_and_a_retune_checks_again(ros):
    from rclpy.parameter import Parameter
    ctrl, peer = connect(ros, range_timeout=60.0)
    _feed(ros, ctrl, peer)
    assert ros.spin_until(lambda: ctrl.monitor.rate == 100.0)
    assert ctrl.monitor.warnings == []
    assert ctrl.set_parameters_atomically([Parameter(k, value=v) for k, v in PAPER_LAW.items()])
    assert ctrl.params.saturation == 'clip'
    peer.send(0.9, sec=1)
    assert ros.spin_until(lambda: ctrl.supervisor.accepted == 31)
    assert ros.spin_until(lambda: ctrl.monitor.warnings != [])
    ctrl.publish_diagnostics()
    assert ros.spin_until(lambda: any(lv == DiagnosticStatus.WARN and 'preflight' in m
                                      for lv, m in peer.levels))


def test_diagnostics_carry_the_damping_boost_and_a_retune_turns_it_off(ros):
    from rclpy.parameter import Parameter

    from circumnav_ros.core import law
    ctrl, peer = connect(ros, range_timeout=60.0)
    _feed(ros, ctrl, peer, n=3)
    # constant range: r_f is that range (float32 on the wire)
    expected = law.Law(ctrl.params).boost(ctrl.supervisor.last.range)
    assert expected > 1.0 and math.isclose(ctrl.supervisor.last.boost, expected, rel_tol=1e-12)
    ctrl.publish_diagnostics()
    assert ros.spin_until(lambda: 'damping_boost_gain' in peer.values)
    assert math.isclose(float(peer.values['damping_boost_gain']), expected, rel_tol=1e-6)
    assert ctrl.set_parameters([Parameter('damping_boost', value=0.0)])[0].successful
    peer.send(0.9, sec=1)
    assert ros.spin_until(lambda: ctrl.supervisor.accepted == 4)
    assert ctrl.supervisor.last.boost == 1.0


class _Recorder:
    """A runner that records jobs and finishes one when given its ``result``."""

    def __init__(self) -> None:
        self.jobs: list[tuple[ControllerParams, float]] = []
        self.result: tuple[list[str], str] | None = None
        self.busy = False

    def submit(self, params, rate):
        self.jobs.append((params, rate))
        self.busy = True

    def poll(self):
        result, self.result = self.result, None
        self.busy = self.busy and result is None
        return result

    def close(self):
        pass


def test_the_monitor_checks_once_per_parameters_and_rate():
    runner = InlineRunner()
    monitor = PreflightMonitor(runner)
    p = ControllerParams()
    for k in range(SAMPLES - 1):
        monitor.on_sample(k * 0.01, p)
    assert runner.submitted == 0  # not enough samples for a rate yet
    for k in range(SAMPLES - 1, 3 * SAMPLES):
        monitor.on_sample(k * 0.01, p)
    assert runner.submitted == 1 and monitor.poll() == [] and monitor.rate == 100.0
    q = p.with_changes(k1=5.0)
    monitor.on_sample(1.0, q)
    assert runner.submitted == 2  # a retune is checked again
    for k in range(1, 3 * SAMPLES):
        monitor.on_sample(1.0 + k * 0.02, q)  # a new rate too
    assert runner.submitted == 3 and monitor.poll() == [] and monitor.rate == 50.0


def test_a_result_for_parameters_retuned_meanwhile_is_dropped():
    runner = _Recorder()
    monitor = PreflightMonitor(runner)
    p = ControllerParams()
    for k in range(SAMPLES):
        monitor.on_sample(k * 0.01, p)
    assert len(runner.jobs) == 1
    monitor.on_sample(1.0, p.with_changes(k1=5.0))  # retuned while the check ran
    assert len(runner.jobs) == 1
    runner.result = (['stale verdict'], '')
    assert monitor.poll() is None and monitor.warnings == []


def test_the_process_runner_works_at_idle_priority_without_blocking():
    """The worker gets a CPU only when nobody else wants one, and poll never waits."""
    runner = ProcessRunner()
    try:
        pid = runner._proc.pid
        deadline = time.monotonic() + 30.0
        while os.sched_getscheduler(pid) != os.SCHED_IDLE and time.monotonic() < deadline:
            time.sleep(0.01)  # the worker lowers itself first thing
        assert os.sched_getscheduler(pid) == os.SCHED_IDLE
        assert runner.poll() is None and not runner.busy
        runner.submit(ControllerParams().with_changes(**PAPER_LAW), 100.0)
        start = time.monotonic()
        assert runner.poll() is None  # not done yet, and no wait
        assert time.monotonic() - start < 0.5
        # idle priority gets no CPU while the machine is busy (two CPU hogs: never): the
        # priority is what was tested; give the worker a normal one to finish the check
        os.sched_setscheduler(pid, os.SCHED_OTHER, os.sched_param(0))
        result = None
        deadline = time.monotonic() + 120.0
        while result is None and time.monotonic() < deadline:
            result = runner.poll()
            time.sleep(0.01)
        assert result is not None
        warnings, error = result
        assert error == '' and 'cross a barrier at 100 Hz' in warnings[0]
    finally:
        runner.close()
    assert runner._proc is None


def test_no_check_without_a_sample_rate():
    runner = InlineRunner()
    monitor = PreflightMonitor(runner)
    for _ in range(SAMPLES):
        monitor.on_sample(1.0, ControllerParams())  # every period 0: no rate
    assert runner.submitted == 0
