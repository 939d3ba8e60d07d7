"""An example controller from outside the package: ``u = K (y_d - y) + bias`` per channel.

Used by ``scenario.toml`` here as ``type = "p_controller:ProportionalController"``
(this directory on ``PYTHONPATH``).
"""
from flightmfsmc.schema import Field


class ProportionalController:
    """Example external controller: proportional rate feedback per channel, gains per channel."""

    SCHEMA = {"bias": Field("float", 0.0, doc="added to every command (input unit)")}
    CHANNEL_SCHEMA = {"gain": Field("float", 1.0, low=0.0, doc="K (input unit per unit of y)")}
    MODEL_BASED = False

    def __init__(self, dt, gains, bias, y_index, names):
        self.dt, self.gains, self.bias, self.y_index = float(dt), list(gains), float(bias), list(y_index)
        self.channel_names = tuple(names)
        self.diagnostic_names = tuple(f"{n}_e" for n in names)
        self._e = [0.0] * len(names)

    @classmethod
    def from_config(cls, cfg, channels, measurement_names, dt, file=None, plant=None, actuators=None):
        """Build from the validated ``[controller]`` table and the scenario's channels."""
        names = list(measurement_names)
        return cls(dt, [cfg[ch.name]["gain"] for ch in channels], cfg["bias"], [names.index(ch.y) for ch in channels],
                   [ch.name for ch in channels])

    def reset(self, seed=None):
        self._e = [0.0] * len(self.gains)

    def update(self, y, r):
        self._e = [rk[0] - y[i] for rk, i in zip(r, self.y_index)]
        return [k * e + self.bias for k, e in zip(self.gains, self._e)]

    def diagnostics(self):
        return list(self._e)
