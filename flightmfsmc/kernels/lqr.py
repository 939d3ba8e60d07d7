"""The LQR servo law step (the baseline of ``flightmfsmc.controllers.lqr``), compiled.

``m`` channels, one controller step: ``u = F y_d - K_z z - K_i xi`` with ``xi`` the integrals of
``e = y - y_d`` (forward Euler at the step ``dt``), on float arrays: the gains ``F`` (m, m),
``K_z`` (m, n_z) and ``K_i`` (m, m) of the design, the integrator state ``xi`` (m), the step's
inputs (the fed-back states ``z``, the channels' outputs ``y`` and references ``y_d``), the
commands ``u`` (m) and the diagnostics ``diag`` (4 per channel: ``e``, ``xi``, ``F y_d`` and the
design model's ``b``, given in ``b_design``).  The design (Riccati equation, feedforward) is
the controller's; this module only applies it.  The float operations are those of the
plain-Python law it replaced, in the same order.  Units: the design model's.  Imports nothing of
the package.
"""
from __future__ import annotations

from .jit import kernel

__all__ = ["N_DIAG", "lqr_step"]

N_DIAG = 4


@kernel
def lqr_step(F, Kz, Ki, b_design, dt, xi, z, y, yd, u, diag):
    """One step of the LQR servo law; ``xi`` advanced in place, ``u`` and ``diag`` written.

    Parameters
    ----------
    F, Kz, Ki : (m, m), (m, n_z), (m, m) float
        Feedforward, state and integrator gains.
    b_design : (m,) float
        Each channel's ``dydot/du`` in the design model (diagnostics only).
    dt : float
        Controller step (s).
    xi : (m,) float
        Integrals of ``y - y_d`` (units of y times s).
    z : (n_z,) float
        The fed-back states (design states, then lagged inputs).
    y, yd : (m,) float
        The channels' outputs and references.
    u : (m,) float
        Commands (written).
    diag : (N_DIAG m,) float
        Per channel ``e, xi, F y_d, b_design`` (written).
    """
    m = u.shape[0]
    for i in range(m):
        ff = 0.0
        for j in range(m):
            ff += F[i, j] * yd[j]
        kz = 0.0
        for j in range(z.shape[0]):
            kz += Kz[i, j] * z[j]
        ki = 0.0
        for j in range(m):
            ki += Ki[i, j] * xi[j]
        u[i] = ff - kz - ki
        b = N_DIAG * i
        diag[b] = y[i] - yd[i]
        diag[b + 1] = xi[i]
        diag[b + 2] = ff
        diag[b + 3] = b_design[i]
    for i in range(m):
        xi[i] = xi[i] + dt * (y[i] - yd[i])
