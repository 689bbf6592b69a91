# Constrained SLQ settings (SlqSettings, slq_mpc/core/solver_settings.py), one section per
# use; unset names keep their defaults. Every name, unit and allowed range: the settings table
# of docs/algorithm.md. Times in s; tolerances are the adaptive integrators' relative /
# absolute error bounds.

# Offline planning (Table I tasks, tests): tight tolerances.
default:
  max_iterations: 30
  cost_tol: 1.0e-4          # converged if the predicted decrease <= cost_tol*max(1,|J|)
  ise_tol: 1.0e-6           # ... and ISE(g1), ISE(g2) below this
  rtol_forward: 1.0e-6
  atol_forward: 1.0e-6
  rtol_backward: 1.0e-6
  atol_backward: 1.0e-6
  backward_method: dp5
  max_step_s: 0.1           # s, largest integrator step = largest node spacing
  merit_g1_weight: 10.0     # mu in merit = J + (g2 term) + mu/2 ISE(g1)
  g2_method: multipliers    # g2 by an augmented Lagrangian (docs/algorithm.md) ...
  multiplier_penalty: 30.0  # ... with this fixed rho, cost / (g^2 s)
  multiplier_terminal_penalty: 10.0   # rho_f of the terminal term at tf, cost / g^2

# IF2 tasks of Table I: 12 wheel constraints. The forward pass projects u onto the wheel
# constraints (exact: they are linear in u), so every iterate rolls without skidding;
# without it IF2-B drifts off the constraints and stalls (40 iterations, not converged).
table1_if2:
  max_iterations: 200       # IF2-B needs 166 to a local minimum (docs/algorithm.md)
  cost_tol: 1.0e-4
  ise_tol: 1.0e-6
  merit_g1_weight: 1.0e+4
  project_rollout: true
  backward_method: bs3      # 3(2) Riccati sweep: 20 % less CPU on nx = 26, same optimum

table1_if1:
  max_iterations: 30
  cost_tol: 1.0e-4
  ise_tol: 1.0e-6

# IF1 repositioning with the end effector held (bench peers IF1-hold): the projected forward
# pass, as for IF2, keeps every iterate exactly on the non-holonomic and end-effector
# constraints. 15 s: 11 iterations instead of 16, 17 % less CPU. On the fine grid its cost
# (0.383557) is within 1e-4 of trapezoidal collocation (0.383517, ISE 3e-10); without the
# projection (table1_if1), the solver ends 0.25 % lower, at 1.6x the ISE (4.6e-8).
if1_hold:
  max_iterations: 30
  cost_tol: 1.0e-4
  ise_tol: 1.0e-6
  project_rollout: true

# IF1-inf with the end-effector velocity constraint (eq. 11, g1): 0.025-s nodes put the
# interpolation floor of ISE(g1) at ~2.4e-6, so convergence asks for 1e-5 (bound: 1e-4).
table1_if1_inf:
  max_iterations: 30
  cost_tol: 1.0e-4
  ise_tol: 1.0e-5
  max_step_s: 0.025

# Receding-horizon IF1 planner (Sec. II-C): looser tolerances for speed, as in the paper.
receding_horizon:
  max_iterations: 10
  cost_tol: 1.0e-3
  ise_tol: 1.0e-4
  rtol_forward: 1.0e-4
  atol_forward: 1.0e-4
  rtol_backward: 1.0e-4
  atol_backward: 1.0e-4
  backward_method: dp5
  max_step_s: 0.1
  merit_g1_weight: 10.0
  multiplier_penalty: 10.0  # g2 multipliers: at these forward tolerances rho = 30 lets the
                            # re-solves of TIAGo's hold plan creep up 10 % (rho = 10: 0.1 %)
  retry_input_shift: 0.0    # no regularised retry after a failed line search: in bench replan
                            # the retries failed (2 of 300 replans) and raised the worst replan
                            # from 30 to 48 ms; the last good plan stays in use instead
