"""System identification: fit the physical model's parameters to recorded episodes.

``fit(trajectories)`` works in two stages on the ``.npz`` episodes of the evaluation harness
(``evaluation.trajectory``: commanded heights, actual heights, ball positions and velocities per step):

1. **Actuators** from commands against heights alone (``sim.actuators``' model replayed on the
   recorded commands): the delay d (whole control periods, scanned), the lag tau (s) and the top speed
   (mm/s, 0 = none) by least squares over every actuator and step, then each actuator's gain as the
   regression of its recorded heights on the unit-gain model: ``gain_spread`` is their spread.
2. **Ball** from positions against the recorded skin: many short windows (``window_steps``) are replayed
   in one ``AnalyticBatch`` from the recorded state at their start, under the recorded heights; the
   rolling-resistance arm (mm) and damping rate (1/s) are fitted by least squares of the predicted
   positions, for each camera latency L (whole control periods, scanned: a delayed camera shifts the
   positions against the heights that moved the ball), keeping the best.

Uncertainty: the Gauss-Newton covariance s^2 (J^T J)^-1 of each stage's residuals at the optimum (1
sigma; residuals within a window are correlated, so read it as a lower bound). The ball's mass cancels
out of rolling and is not identifiable from kinematics.
"""

from .fit import SysIdResult, fit

__all__ = ["SysIdResult", "fit"]
