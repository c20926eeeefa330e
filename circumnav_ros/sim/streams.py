"""
The random streams of a simulation, in one place: which draw comes from which seed.

A run's ``seed`` spawns one stream per use by key (numpy ``SeedSequence`` spawn keys), so a
stream added later never changes the draws of the others: the range noise (``NOISE``), the
dropouts (``DROPOUT``), the target's random walk (``TARGET``), the NLOS outliers
(``OUTLIER``, ``OUTLIER_SIZE``) and the command delays (``DELAY``) of ``sim.sensing``. In
a fleet, robot i's seed is ``seed + i``. A fleet's ``fleet_seed`` gives its start poses
(``start_stream``) and its inter-robot ranges' noise and loss (``inter_streams``).

``Draws`` takes a stream's draws a block of steps at a time: the same values as one call
per step (numpy fills arrays in order), at a fraction of the calls. The scalar loop, the
batch simulator and the simulator nodes all draw through it, so the same seed gives the
same run in each.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

# spawn keys of a run's seed: the range noise, the losses, the target's walk, whether a range
# is an outlier and how long, whether a command's delay spikes
NOISE, DROPOUT, TARGET, OUTLIER, OUTLIER_SIZE, DELAY = range(6)
INTER = 1  # a fleet's inter-robot streams: SeedSequence([fleet_seed, INTER]) and its keys
BLOCK = 256  # steps drawn at once


def stream(seed: int, key: int) -> np.random.Generator:
    """Return the generator of stream ``key`` of the seed ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))


def target_stream(seed: int) -> np.random.Generator:
    """Return the generator of a run's random-walk draws (``sim.target``)."""
    return stream(seed, TARGET)


def start_stream(fleet_seed: int) -> np.random.Generator:
    """Return the generator of a fleet's start poses (``sim.fleet.starts``)."""
    return np.random.default_rng(fleet_seed)


def inter_streams(fleet_seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Return the (noise, loss) generators of a fleet's inter-robot ranges."""
    noise, loss = np.random.SeedSequence([fleet_seed, INTER]).spawn(2)
    return np.random.default_rng(noise), np.random.default_rng(loss)


class Draws:
    """
    The next draw of each of m generators, taken ``BLOCK`` steps at a time.

    Parameters
    ----------
    generators : sequence of numpy Generator
        One per run (the batch) or a single one (a robot).
    kind : str
        ``standard_normal``, ``standard_exponential`` or ``random`` (uniform in [0, 1)).
    shape : tuple of int
        The shape of one step's draw of one generator (() for a number).
    scale : float
        Every draw is multiplied by this (a noise's standard deviation).

    """

    def __init__(self, generators: Sequence[np.random.Generator], kind: str,
                 shape: tuple[int, ...] = (), scale: float = 1.0) -> None:
        self.generators = list(generators)
        self.kind, self.shape, self.scale = kind, shape, scale
        self.buffer = np.empty((len(self.generators), BLOCK, *shape))
        self.index = BLOCK  # the next step's place in the buffer (BLOCK: draw a new block)
        self.drawn = False
        self._values: list = []  # the first generator's block, as Python values

    def _refill(self) -> None:
        for row, g in zip(self.buffer, self.generators):
            getattr(g, self.kind)(row.shape, out=row)
        if self.scale != 1.0:
            np.multiply(self.buffer, self.scale, out=self.buffer)
        self.index = 0
        self.drawn = True
        self._values = []

    def next(self) -> np.ndarray:
        """Return the next step's draws, shape (m, *shape)."""
        if self.index == BLOCK:
            self._refill()
        self.index += 1
        return self.buffer[:, self.index - 1]

    @property
    def last(self) -> np.ndarray:
        """Return the last step's draws (a step sent again draws nothing new)."""
        assert self.drawn, 'nothing drawn yet'
        return self.buffer[:, self.index - 1]

    def next_value(self):
        """
        Return the next step's draw of the first generator as Python values.

        A float, or nested lists for a ``shape``: one robot's draws, without numpy's cost
        per element.
        """
        if self.index == BLOCK:
            self._refill()
        if not self._values:
            self._values = self.buffer[0].tolist()
        self.index += 1
        return self._values[self.index - 1]

    def last_value(self):
        """Return the last draw of the first generator as ``next_value`` gave it."""
        return self.last[0].tolist()
