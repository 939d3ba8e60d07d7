"""An example plant from outside the package: a first-order rate ``pdot = -a p + b d``.

Used by ``scenario.toml`` here as ``type = "first_order_plant:FirstOrderPlant"``
(this directory on ``PYTHONPATH``).  It is discretized exactly under a
zero-order hold, so that its step response has a closed form the test
compares against.
"""
import math

from flightmfsmc.schema import Field


class FirstOrderPlant:
    """Example external plant: first-order roll rate p (rad/s) driven by an aileron deflection da (rad)."""

    SCHEMA = {
        "a_ps": Field("float", 2.0, low=0.0, low_open=True, doc="pole magnitude a (1/s)"),
        "b_ps2": Field("float", 10.0, doc="input gain b (rad/s^2 per rad)"),
        "p0_radps": Field("float", 0.0, doc="initial rate (rad/s)"),
    }

    input_names = ("da_rad",)
    output_names = ("p_radps", "pdot_radps2")
    state_names = ("p_radps",)
    gains_time_varying = False

    def __init__(self, a, b, dt, p0=0.0):
        self.a, self.b, self.dt, self.p0 = float(a), float(b), float(dt), float(p0)
        self.ad = math.exp(-self.a * self.dt)
        self.bd = self.b * (1.0 - self.ad) / self.a
        self.name = "first_order"
        self.reset()

    @classmethod
    def from_config(cls, cfg, dt, ctx):
        """Build from the validated ``[plant]`` table (``ctx`` resolves paths; not needed here)."""
        return cls(cfg["a_ps"], cfg["b_ps2"], dt, cfg["p0_radps"])

    def reset(self, seed=None):
        self.p = self.p0
        return [self.p, -self.a * self.p]

    def step(self, d):
        u = d[0]
        self.p = self.ad * self.p + self.bd * u
        return [self.p, -self.a * self.p + self.b * u]

    def input_gain(self, output, input, t=0.0):
        return self.b if (output, input) == ("pdot_radps2", "da_rad") else 0.0

    def provenance(self):
        return {"model": "pdot = -a p + b da", "a_ps": self.a, "b_ps2": self.b}
