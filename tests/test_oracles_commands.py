"""Second derivative of the first-order command filter against closed forms and numerical differentiation.

Oracles: the step response of ``K/(tau s + 1)`` and its derivatives in closed
form (``y = A K (1 - e^{-t/tau})``, ``ydot = A K/tau e^{-t/tau}``, ``yddot =
-A K/tau^2 e^{-t/tau}``); the ramp response (``ydot = a K (1 - e^{-t/tau})``,
``yddot = a K/tau e^{-t/tau}``: positive, where a step's is negative, so a
sign error cannot pass both); and, for a sine, the central difference of the
filter's own ``ydot``, whose truncation error ``dt^2/6 max|y'''|`` is stated
with each tolerance.
"""

import numpy as np

from flightmfsmc.commands import FirstOrderFilter, Ramp, Reference, SignalSum, Sine, Step

DT = 0.001


def _sample(signal, K, tau, n):
    return np.array(Reference(SignalSum([signal]), FirstOrderFilter(K, tau, DT)).trajectory(n, DT))


def test_first_order_step_second_derivative_is_the_closed_form():
    A, K, tau, n = 3.0, 2.5, 0.3, 3000
    out = _sample(Step(A), K, tau, n)
    t = np.arange(n) * DT
    # exact ZOH discretization, derivatives from the exact state: round-off only (A K / tau^2 = 83, 1e-12 of it)
    np.testing.assert_allclose(out[:, 1], A * K / tau * np.exp(-t / tau), rtol=0, atol=1e-11)
    np.testing.assert_allclose(out[:, 2], -A * K / tau ** 2 * np.exp(-t / tau), rtol=0, atol=1e-10)
    assert out[0, 2] < 0                       # decelerating towards the final value


def test_first_order_ramp_second_derivative_is_the_closed_form():
    a, K, tau, n = 2.0, 1.5, 0.2, 2000        # ramp slope a from t = 0
    out = _sample(Ramp(a), K, tau, n)
    t = np.arange(n) * DT
    # the ramp is held over each step (ZOH), so the sampled response lags the continuous one by dt/2 on the
    # ramp: y differs from a K (t - tau (1 - e^{-t/tau})) by a K dt / 2 (1 - e^{-t/tau}) + O(dt^2); ydot and
    # yddot are computed from the sampled y and the signal's own derivative, off by a K dt/(2 tau) at most
    # (measured 0.0075059 on ydot against a K dt/(2 tau) = 0.0075; 1 % margin for the O(dt^2) rest)
    lag = a * K * DT / (2 * tau)
    np.testing.assert_allclose(out[:, 1], a * K * (1 - np.exp(-t / tau)), rtol=0, atol=lag * 1.01)
    np.testing.assert_allclose(out[:, 2], a * K / tau * np.exp(-t / tau), rtol=0, atol=lag / tau * 1.01)
    assert out[0, 2] > 0


def test_first_order_sine_second_derivative_is_the_derivative_of_ydot():
    amp, w, K, tau, n = 1.0, 3.0, 1.2, 0.3, 6000
    out = _sample(Sine(amp, w), K, tau, n)
    ydot, yddot = out[:, 1], out[:, 2]
    central = (ydot[2:] - ydot[:-2]) / (2 * DT)
    # two errors, both stated: (1) truncation of the central difference, dt^2/6 max|d^3 ydot/dt^3|
    # <= dt^2/6 K amp w^4 (1.6e-5); (2) the sine is held over each step (ZOH), so between samples the filter
    # follows the staircase, which lags the sine by dt/2: the difference of the sampled ydot sees
    # K udot dt/(2 tau) less than the filter's ydot, i.e. central - yddot = K udot dt/(2 tau^2) + O(dt^2),
    # at most K amp w dt/(2 tau^2) = 0.020 (measured 0.0200); 10 % margin on it.  The start-up transient
    # (the filter starts at rest) is skipped: 5 tau.
    tol = DT ** 2 / 6 * K * amp * w ** 4 + 1.1 * K * amp * w * DT / (2 * tau ** 2)
    skip = int(5 * tau / DT)
    np.testing.assert_allclose(yddot[1:-1][skip:], central[skip:], rtol=0, atol=tol)
    # the tolerance is far below the signal itself (a flipped sign misses by 2 |yddot|, up to 2 K amp w^2 / 1.35)
    assert tol < 0.01 * np.max(np.abs(yddot[skip:]))
