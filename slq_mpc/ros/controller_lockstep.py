"""The controller node's side of lockstep (:mod:`slq_mpc.ros.lockstep`): wait for the
step's sensor messages and the planner's answer, activate plans from their latency on.
A mixin of :class:`slq_mpc.ros.controller_node.ControllerNode` (its attributes: ``cfg``,
``controller``, the answers, ``_received``, ``_inputs``, ``_pending_plans``)."""
from __future__ import annotations

import time

from slq_mpc.core.errors import PolicyError
from slq_mpc.ros import lockstep as ls


class ControllerLockstep:
    """Lockstep waits and plan activation of the controller node."""

    def _lockstep_inputs(self, t: float) -> bool:
        """Wait until the step's manifest, the sensors it names and the planner's answer for
        the newest instant a plan may come from (and that plan) are in; False after
        ``timeout_s`` (logged)."""
        s = self.cfg.sync
        missing = self._wait_step(t, s.timeout_s)
        if not missing and self._planner_answers.seen:
            need = ls.latest_instant(t - s.plan_latency_s, s.replan_period_s)
            if not self._planner_answers.wait_for(need, s.timeout_s, self._stop):
                missing = f"the planner's answer for {need:.3f} s"
            else:
                seq = ls.parse_manifest(self._planner_answers.text_at(need)).get('plan')
                if seq is not None and not self._wait_plan(seq, time.monotonic()
                                                           + s.timeout_s):
                    missing = f'plan {seq}'
        if missing and not self._stop.is_set():
            self.get_logger().error(f'lockstep: no {missing} for t = {t:.3f} s within '
                                    f'{s.timeout_s} s; ticking without (the run is no longer '
                                    'deterministic)', throttle_duration_sec=5.0)
        return not missing

    def _wait_step(self, t: float, timeout_s: float) -> str:
        """Until the step's manifest and the sensor messages it names are in; '' or what
        is missing."""
        if not self._step_answers.wait_for(t, timeout_s, self._stop):
            return 'step manifest'
        want = ls.parse_manifest(self._step_answers.text_at(t))
        end = time.monotonic() + timeout_s
        with self._inputs:
            while True:
                late = [n for n, ns in want.items()
                        if self._received.get(n, ns * 1e-9) < ns * 1e-9 - ls.STAMP_EPS_S]
                if not late:
                    return ''
                if time.monotonic() > end or self._stop.is_set():
                    return ', '.join(late)
                self._inputs.wait(0.1)

    def _wait_plan(self, seq: int, end: float) -> bool:
        """Until the plan ``seq`` (named by the planner's answer) has arrived."""
        with self._inputs:
            while self._newest_seq < seq:
                if time.monotonic() > end or self._stop.is_set():
                    return False
                self._inputs.wait(0.1)
        return True

    def _activate_plans(self, t: float) -> None:
        """Lockstep: the newest plan that started at least ``plan_latency_s`` ago becomes the
        controller's (call under the lock)."""
        due = [pm for pm in self._pending_plans
               if pm.policy.t_start + self.cfg.sync.plan_latency_s <= t + ls.STAMP_EPS_S]
        if not due:
            return
        self._pending_plans = [pm for pm in self._pending_plans if pm not in due]
        pm = max(due, key=lambda p: p.policy.t_start)
        try:
            self.controller.set_plan(pm.policy)
            self.plan_seq = pm.seq
        except PolicyError as e:
            self.rejected_plans += 1
            self.get_logger().error(f'rejected plan: {e}')
