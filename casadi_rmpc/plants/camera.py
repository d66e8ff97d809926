"""A simulated camera: noisy positions at its own frame rate, read at the control rate (§9.3.3).

Noise model (9.15): per axis q a truncated normal N_trunc(μ_q, σ_q², k) (k = 3 in the text),
independent across axes and frames. Frames arrive at ``rate_hz`` (60 FPS, the RealSense D435 of
§9.4.3); a controller running at 1/control_dt reads the latest frame (zero-order hold), so
consecutive control steps can see the same frame and the same noise.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_rng, as_vector
from ..errors import InvalidArgumentError

__all__ = ["Camera"]


class Camera:
    """``measure(t, position)``: the latest frame's noisy position at time t; ``static_samples(n)``:
    n noise samples of a still ball (the data collection of §9.3.3)."""

    def __init__(self, sigma, mu=None, k: float = 3.0, rate_hz: float = 60.0, seed: int = 0):
        self.sigma = as_vector(sigma, "sigma")
        if np.any(self.sigma <= 0):
            raise InvalidArgumentError("sigma: the noise scales must be positive")
        self.mu = np.zeros_like(self.sigma) if mu is None else as_vector(mu, "mu", len(self.sigma))
        if not (k > 0 and rate_hz > 0):
            raise InvalidArgumentError(f"k = {k}, rate_hz = {rate_hz}: both must be positive")
        self.k, self.rate_hz = float(k), float(rate_hz)
        self.rng = as_rng(seed)
        self._frame, self._noise = None, None  # the current frame's index and its reading
        self._batch = np.zeros((0, len(self.sigma)))  # frames' noise, drawn in batches (one scipy call each)
        #: when the current frame's position was recorded (its first read), s
        self.stamp = None

    @property
    def support(self) -> tuple[np.ndarray, np.ndarray]:
        """The true noise support V = [μ - kσ, μ + kσ] per axis."""
        return self.mu - self.k * self.sigma, self.mu + self.k * self.sigma

    def noise(self, n: int) -> np.ndarray:
        """n independent noise vectors (n, d) from (9.15)."""
        from scipy.stats import truncnorm

        z = truncnorm.rvs(-self.k, self.k, size=(int(n), len(self.sigma)), random_state=self.rng)
        return self.mu + self.sigma * z

    def static_samples(self, n: int, position=None) -> np.ndarray:
        """§9.3.3: n measurements of a ball held still at a known position, minus that position."""
        pos = np.zeros(len(self.sigma)) if position is None else as_vector(position, "position", len(self.sigma))
        return (pos + self.noise(n)) - pos

    def measure(self, t: float, position) -> np.ndarray:
        """The position seen at time t: the latest frame (index floor(t * rate)). A new frame
        records ``position`` plus fresh noise; later reads within that frame return the same,
        now stale, value."""
        frame = int(np.floor(float(t) * self.rate_hz + 1e-9))
        if frame != self._frame:
            self._frame = frame
            if len(self._batch) == 0:
                self._batch = self.noise(256)
            self._noise = as_vector(position, "position", len(self.sigma)) + self._batch[0]
            self._batch = self._batch[1:]
            self.stamp = float(t)
        return self._noise.copy()

    def reset(self) -> None:
        """Forget the current frame (a new episode)."""
        self._frame, self._noise, self.stamp = None, None, None
