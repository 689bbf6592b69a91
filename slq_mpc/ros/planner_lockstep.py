"""The planner node's side of lockstep (:mod:`slq_mpc.ros.lockstep`): replan at the
multiples of ``sync.replan_period_s`` of sim time once the controller has answered that
instant, from the estimate it names, and answer each instant. A mixin of
:class:`slq_mpc.ros.planner_node.PlannerNode`."""
from __future__ import annotations

import time

from slq_mpc.ros import lockstep as ls
from slq_mpc.ros.control_loop import TickClock


class PlannerLockstep:
    """Lockstep replanning of the planner node."""

    def _run_lockstep(self) -> None:
        """Replan at every multiple of ``sync.replan_period_s`` of sim time, from the
        estimate and joint state of that instant; answer each instant (slq_mpc.ros.lockstep).
        Instants are taken in order once the clock has reached them, also when the clock
        has run past several of them."""
        s = self.cfg.sync
        ticks = TickClock(self, s.replan_period_s)
        t_next = None
        try:
            while not self._stop.is_set():
                tick = ticks.wait(self._stop)
                if tick is None:
                    return
                if t_next is None:
                    t_next = ls.latest_instant(tick.t, s.replan_period_s)
                    if t_next < tick.t - ls.STAMP_EPS_S:
                        t_next += s.replan_period_s
                while t_next <= tick.t + ls.STAMP_EPS_S and not self._stop.is_set():
                    self._lockstep_instant(t_next)
                    t_next = round((t_next + s.replan_period_s) * 1e9) * 1e-9
        finally:
            ticks.close()

    def _lockstep_instant(self, t: float) -> None:
        """Replan at instant ``t`` (lockstep) and answer it."""
        if not self._wait_lockstep_state(t):
            self.get_logger().error(
                f'lockstep: no estimate and joint state stamped {t:.3f} s within '
                f'{self.cfg.sync.timeout_s} s; planning from what there is (the run is no '
                'longer deterministic)', throttle_duration_sec=5.0)
        res = self._solve(t)
        text = ''
        if res is not None:
            self._publish_result(res)
            text = f'plan@{self.seq}' if self.planner.plan is res.policy else ''
        self.answer_pub.publish(ls.header(t, text))

    def _wait_lockstep_state(self, t: float) -> bool:
        """Until the controller has answered instant ``t`` and the estimate it names and the
        joint state stamped ``t`` are in (lockstep)."""
        timeout = self.cfg.sync.timeout_s
        if not self._controller_answers.wait_for(t, timeout, self._stop):
            return False
        want = ls.parse_manifest(self._controller_answers.text_at(t))
        end = time.monotonic() + timeout
        while not self._stop.is_set():
            with self._lock:
                pose = self._pose
            have_pose = 'base_estimate' not in want or (
                pose is not None
                and abs(pose[1].t - want['base_estimate'] * 1e-9) < ls.STAMP_EPS_S)
            if have_pose and self._joint_states.at(t) is not None:
                return True
            if time.monotonic() > end:
                return False
            self._wake.wait(0.002)
            self._wake.clear()
        return False
