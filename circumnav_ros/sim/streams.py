"""
The random streams of a simulation, in one place: which draw comes from which seed.

A run's ``seed`` spawns one stream per use by key (numpy ``SeedSequence`` spawn keys), so a
stream added later never changes the draws of the others: the range noise (``NOISE``), the
dropouts (``DROPOUT``), the target's random walk (``TARGET``), the NLOS outliers
(``OUTLIER``, ``OUTLIER_SIZE``) and the command delays (``DELAY``) of ``sim.sensing``. In
a fleet, robot i's seed is ``seed + i``. A fleet's ``fleet_seed`` gives its start poses
(``start_stream``) and its inter-robot ranges' noise, loss and outliers (``inter_streams``).

``Draws`` takes a stream's draws a block of steps at a time: the same values as one call
per step (numpy fills arrays in order), at a fraction of the calls; ``BatchDraws`` does the
same for every run of a batch at once. The scalar loop and the simulator nodes draw through
the one, the batch simulator through the other, so the same seed gives the same run in
each.
"""
from __future__ import annotations

from typing import Any, Callable, Collection, Sequence

import numpy as np
from numpy.random.bit_generator import ISeedSequence

# spawn keys of a run's seed: the range noise, the losses, the target's walk, whether a range
# is an outlier and how long, whether a command's delay spikes
NOISE, DROPOUT, TARGET, OUTLIER, OUTLIER_SIZE, DELAY = range(6)
INTER = 1  # a fleet's inter-robot streams: SeedSequence([fleet_seed, INTER]) and its keys
BLOCK = 256  # steps drawn at once by one generator (a robot)
# a batch's blocks: at most BATCH_DRAWS draws of a stream held at once (8 bytes each), so m
# generators draw BATCH_DRAWS // m steps at once, from BLOCK to MAX_BLOCK; TILE generators'
# rows are derived and copied step-major at a time (so the copy stays in cache)
BATCH_DRAWS, MAX_BLOCK, TILE = 1 << 22, 1024, 16


def stream(seed: int, key: int) -> np.random.Generator:
    """Return the generator of stream ``key`` of the seed ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))


# numpy's SeedSequence hash (its pool of 4 words, constants of its mixing), for ``streams``
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43b0d7e5, 0x931e8875, 0x8b51f9dd, 0x58f38ded
_MIX_L, _MIX_R, _XSHIFT, _POOL = 0xca01f9dd, 0x4973f715, 16, 4


class _State(ISeedSequence):
    """A seed sequence whose state is known already: what ``SeedSequence`` would give PCG64."""

    def __init__(self, words: np.ndarray) -> None:
        self.words = words

    def generate_state(self, n_words: int, dtype: Any = np.uint32) -> np.ndarray:
        assert n_words == len(self.words) and dtype == np.uint64, 'PCG64 seeds itself so'
        return self.words


def _pcg64_seeds(seeds: np.ndarray, key: int) -> np.ndarray:
    """
    Return SeedSequence(seed, spawn_key=(key,)).generate_state(4, uint64) for every seed.

    numpy's algorithm on arrays: the entropy [seed's two 32-bit words, 0, 0, key] (a seed
    below 2^64, padded to the pool, then the spawn key) is hashed into the pool, and the
    pool into the state; a test holds it to ``SeedSequence`` over the seeds a batch uses.
    """
    u = np.uint32
    entropy = [(seeds & 0xFFFFFFFF).astype(u), (seeds >> 32).astype(u),
               np.zeros(len(seeds), u), np.zeros(len(seeds), u), np.full(len(seeds), key, u)]
    hash_const = [u(_INIT_A)]

    def hashmix(value: np.ndarray) -> np.ndarray:
        value = value ^ hash_const[0]
        hash_const[0] = u(hash_const[0] * u(_MULT_A))
        value = value * hash_const[0]
        return value ^ (value >> u(_XSHIFT))

    def mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        result = u(_MIX_L) * x - u(_MIX_R) * y
        return result ^ (result >> u(_XSHIFT))

    with np.errstate(over='ignore'):  # uint32 arithmetic wraps, as the C code's
        pool = [hashmix(entropy[i]) for i in range(_POOL)]
        for src in range(_POOL):
            for dst in range(_POOL):
                if src != dst:
                    pool[dst] = mix(pool[dst], hashmix(pool[src]))
        for extra in entropy[_POOL:]:
            for dst in range(_POOL):
                pool[dst] = mix(pool[dst], hashmix(extra))
        words, const = [], u(_INIT_B)
        for i in range(8):  # 4 uint64 words, as uint32 pairs (little-endian)
            value = pool[i % _POOL] ^ const
            const = u(const * u(_MULT_B))
            value = value * const
            words.append(value ^ (value >> u(_XSHIFT)))
    return np.ascontiguousarray(np.stack(words, axis=1)).view('<u8')


def streams(seeds: Sequence[int], key: int) -> list[np.random.Generator]:
    """
    Return ``stream(seed, key)`` for every seed: the same generators, several times faster.

    A batch makes a generator per run and stream; numpy's ``SeedSequence`` costs about 20 us
    each, its hash on arrays a fraction of that (seeds outside [0, 2^64): one at a time).
    """
    values = list(seeds)
    if not values or min(values) < 0 or max(values) >= 1 << 64:
        return [stream(seed, key) for seed in values]
    state = _pcg64_seeds(np.array(values, dtype=np.uint64), key)
    return [np.random.Generator(np.random.PCG64(_State(words))) for words in state]


def target_stream(seed: int) -> np.random.Generator:
    """Return the generator of a run's random-walk draws (``sim.target``)."""
    return stream(seed, TARGET)


def start_stream(fleet_seed: int) -> np.random.Generator:
    """Return the generator of a fleet's start poses (``sim.fleet.starts``)."""
    return np.random.default_rng(fleet_seed)


def inter_streams(fleet_seed: int) -> tuple[np.random.Generator, ...]:
    """
    Return the (noise, loss, outlier, outlier size) generators of a fleet's inter-robot ranges.

    The spawned children of one ``SeedSequence`` in order, so the first two are the same
    however many there are (the outliers' came later).
    """
    return tuple(np.random.default_rng(child)
                 for child in np.random.SeedSequence([fleet_seed, INTER]).spawn(4))


class Draws:
    """
    The next draw of one generator, taken ``BLOCK`` steps at a time.

    Parameters
    ----------
    generator : numpy Generator
        A robot's stream.
    kind : str
        ``standard_normal``, ``standard_exponential`` or ``random`` (uniform in [0, 1)).
    shape : tuple of int
        The shape of one step's draw (() for a number).
    scale : float
        Every draw is multiplied by this (a noise's standard deviation).

    """

    def __init__(self, generator: np.random.Generator, kind: str,
                 shape: tuple[int, ...] = (), scale: float = 1.0) -> None:
        self.generator = generator
        self.kind, self.shape, self.scale = kind, shape, scale
        self.buffer = np.empty((BLOCK, *shape))
        self.index = BLOCK  # the next step's place in the buffer (BLOCK: draw a new block)
        self.drawn = False
        self._values: list = []  # the block as Python values

    def _refill(self) -> None:
        getattr(self.generator, self.kind)(self.buffer.shape, out=self.buffer)
        if self.scale != 1.0:
            np.multiply(self.buffer, self.scale, out=self.buffer)
        self.index = 0
        self.drawn = True
        self._values = []

    @property
    def last(self) -> np.ndarray:
        """Return the last step's draw (a step sent again draws nothing new)."""
        assert self.drawn, 'nothing drawn yet'
        return self.buffer[self.index - 1]

    def next_value(self):
        """
        Return the next step's draw as Python values.

        A float, or nested lists for a ``shape``: one robot's draws, without numpy's cost
        per element.
        """
        if self.index == BLOCK:
            self._refill()
        if not self._values:
            self._values = self.buffer.tolist()
        self.index += 1
        return self._values[self.index - 1]

    def last_value(self):
        """Return the last draw as ``next_value`` gave it."""
        return self.last.tolist()


Source = tuple[Sequence[np.random.Generator], str]  # one generator per run, and the kind


class BatchDraws:
    """
    The draws of m runs' streams, a block of steps at a time, as what each step needs.

    Each run's generators fill its row of a block (so a run draws the values one call per
    step would, as its ``Draws`` in the scalar loop); ``derive`` turns the rows into what
    the steps use (a comparison with a probability, an outlier's extra range), elementwise,
    and the result is stored step-major: a step's values are one contiguous array per name
    (a strided column costs numpy several times as much per operation).

    Parameters
    ----------
    sources : dict of name -> (generators, kind)
        A stream of each run (``kind``: as ``Draws``).
    derive : callable
        From {name: (n, block) draws} to {name: (n, block) array}: what a step needs; a
        sparse name's value is a pair of them, (which, values): which elements it has (a
        boolean array), and their values where it has them.
    sparse : collection of str
        Derived names that few runs have at a step (a rare outlier and its size): a step
        gives them as (indices, values), the runs that have one in increasing order.

    """

    def __init__(self, sources: dict[str, Source],
                 derive: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]],
                 sparse: Collection[str] = ()) -> None:
        self.sources = {name: (list(gens), kind) for name, (gens, kind) in sources.items()}
        self.derive = derive
        self.sparse = frozenset(sparse)
        # a sparse name's block: its runs and values ordered by step, and each step's bounds
        self._sparse: dict[str, tuple[np.ndarray, np.ndarray, list[int]]] = {}
        self.m = len(next(iter(self.sources.values()))[0]) if sources else 0
        self.block = min(max(BATCH_DRAWS // max(self.m, 1), BLOCK), MAX_BLOCK)
        n = min(self.m, TILE)
        self._tile = {name: np.empty((n, self.block)) for name in self.sources}
        self.buffers: dict[str, np.ndarray] = {}
        self.index = self.block  # the next step's place in the buffers (block: draw anew)

    def _refill(self) -> None:
        found: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {
            name: [] for name in self.sparse}
        for lo in range(0, self.m, TILE):
            hi = min(lo + TILE, self.m)
            rows = {}
            for name, (gens, kind) in self.sources.items():
                tile = self._tile[name][:hi - lo]
                for row, g in zip(tile, gens[lo:hi]):
                    getattr(g, kind)(row.shape, out=row)
                rows[name] = tile
            for name, values in self.derive(rows).items():
                if name in self.sparse:  # (a flat index of a boolean array: a fraction of
                    which, values = values  # nonzero's cost on two axes)
                    at = np.flatnonzero(which)
                    run, step = np.divmod(at, self.block)
                    found[name].append((step, run + lo, values.ravel()[at]))
                    continue
                if name not in self.buffers:
                    self.buffers[name] = np.empty((self.block, self.m), dtype=values.dtype)
                np.copyto(self.buffers[name][:, lo:hi], values.swapaxes(0, 1))
        for name, parts in found.items():
            if not parts:  # not derived
                continue
            step, run, values = (np.concatenate(a) for a in zip(*parts))
            order = np.argsort(step, kind='stable')  # by step, each step's runs in order
            bounds = np.searchsorted(step[order], np.arange(self.block + 1)).tolist()
            self._sparse[name] = run[order], values[order], bounds
        self.index = 0

    def next(self) -> dict[str, Any]:
        """Return the next step's values by name: an array of m, or a sparse (indices, values)."""
        if self.index == self.block:
            self._refill()
        i = self.index
        self.index += 1
        out: dict[str, Any] = {name: b[i] for name, b in self.buffers.items()}
        for name, (run, values, bounds) in self._sparse.items():
            lo, hi = bounds[i], bounds[i + 1]
            out[name] = run[lo:hi], values[lo:hi]
        return out
