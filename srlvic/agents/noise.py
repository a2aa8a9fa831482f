"""Temporally correlated exploration noise for the task policy's training actions (D-LEARN-8).

SAC acts with a = tanh(mean(s) + std(s) * eps). With white eps (the default) one step's push is
independent of the next, so a push that pays only when it is kept up for several actions (the
ball row: about 9 N for 8 actions moves it, one action moves it barely) is seldom tried. Coloured
eps keeps every step's marginal N(0, 1), so the policy's log-prob and every update are unchanged,
but gives it a power spectrum S(f) ~ 1 / f^beta along the episode: beta = 0 white, 1 pink, 2 red
(Brownian-like). The sequence is drawn whole, one per training episode.
"""

from __future__ import annotations

import numpy as np


def powerlaw_noise(beta: float, steps: int, dims: int, rng: np.random.Generator) -> np.ndarray:
    """(steps, dims) Gaussian noise, each column of mean 0 and variance 1 over the sequence's
    ensemble, with power spectrum proportional to f^-beta (beta >= 0).

    Frequency-domain synthesis: independent Gaussian coefficients at the rfft frequencies,
    scaled by f^(-beta/2), then the inverse transform. The zero-frequency bin takes the weight of
    the lowest frequency (1 / steps), so a sequence has a random offset, as a window of a longer
    process would. Dividing by the theoretical standard deviation keeps each step N(0, 1) in
    distribution.
    """
    if beta < 0:
        raise ValueError(f"beta must be >= 0, got {beta}")
    if steps < 1 or dims < 1:
        raise ValueError(f"steps and dims must be >= 1, got {steps}, {dims}")
    if beta == 0:
        return rng.standard_normal((steps, dims))
    f = np.fft.rfftfreq(steps)
    f[0] = 1.0 / steps  # the zero-frequency bin gets the lowest frequency's weight
    scale = f ** (-beta / 2.0)
    # Real-valued bins (0, and steps / 2 for an even length) have no imaginary part.
    real_bins = np.zeros(f.size, dtype=bool)
    real_bins[0] = True
    if steps % 2 == 0:
        real_bins[-1] = True
    w = np.where(real_bins, scale, scale / np.sqrt(2.0))  # a complex bin: half in each part
    re = rng.standard_normal((dims, f.size)) * w
    im = rng.standard_normal((dims, f.size)) * w
    im[:, real_bins] = 0.0
    x = np.fft.irfft(re + 1j * im, n=steps, axis=-1)
    # steps * x[t] = the real bins' values (+/-) + 2 Re(X_k e^(2 pi i k t / steps)) over the
    # complex bins, so Var x[t] = sum(scale^2 over real bins, 2 scale^2 over complex) / steps^2.
    sigma = np.sqrt(np.sum(np.where(real_bins, 1.0, 2.0) * scale ** 2)) / steps
    return (x / sigma).T
