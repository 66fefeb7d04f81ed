"""A small, fast, explicitly seeded random generator for the numba kernels (the particle
filter, the planner's and the fit's rollouts).

numba's ``np.random.standard_normal`` costs about 30 ns a draw (polar method), which was most
of a model step (8 draws): a rollout step took 285 ns with it and 100 ns with this generator.
xoshiro256++ (Blackman & Vigna 2018) gives the 64-bit words, seeded through splitmix64; the
ziggurat method of Marsaglia & Tsang (2000) with 256 layers turns them into standard normals
(about 3 ns a draw). Layer index and value come from disjoint bits of one word (bits 0-7 and
11-63). The "++" scrambler, not "+", because the ziggurat takes its layer from the lowest bits,
which in xoshiro256+ are weak linear functions of the state (its authors say so; a test checks
the low byte's frequencies and serial correlation). The state is a ``uint64[4]`` array the
caller owns, so draws repeat exactly for a seed whichever thread runs them.

The per-draw functions are inlined into their callers at numba's IR level (``inline="always"``,
as are :func:`core.model.synergy_step` and :func:`core.rollout.synergy_noise`): a call between
numba functions that passes arrays costs more than a draw (about 5 ns of argument marshalling
and reference counting), which had doubled a rollout step (102 ns -> 48 ns with inlining, the
same bits). numba's cache checks only the caller's own source file, so an edited inlined
function would leave its callers' cached code stale: ``curriculum-console`` and
``python -m benchmarks`` delete the kernel caches whenever a kernel source changed
(:func:`sessions.kernel_cache.clear_stale_kernels`); elsewhere, delete the ``*.nbi``/``*.nbc``
files by hand.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_R = 3.6541528853610088  #: start of the tail (right edge of the base layer)
_V = 4.92867323399e-3  #: area of every layer
_M = 2.0 ** 52


def _tables():
    """Ziggurat tables (Marsaglia & Tsang 2000, Sec. 4, with 256 layers and 52-bit values)."""
    kn = np.zeros(256, dtype=np.int64)
    wn = np.zeros(256)
    fn = np.zeros(256)
    dn = tn = _R
    q = _V / np.exp(-0.5 * dn * dn)
    kn[0] = int(dn / q * _M)
    kn[1] = 0
    wn[0] = q / _M
    wn[255] = dn / _M
    fn[0] = 1.0
    fn[255] = np.exp(-0.5 * dn * dn)
    for i in range(254, 0, -1):
        dn = np.sqrt(-2.0 * np.log(_V / dn + np.exp(-0.5 * dn * dn)))
        kn[i + 1] = int(dn / tn * _M)
        tn = dn
        fn[i] = np.exp(-0.5 * dn * dn)
        wn[i] = dn / _M
    return kn, wn, fn


_KN, _WN, _FN = _tables()


@njit(cache=True, nogil=True, inline="always")
def _splitmix(z):
    """splitmix64's output function of the counter value ``z``."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, nogil=True)
def seeded(seed):
    """The generator state for an integer seed, by splitmix64, as a value (see :func:`load`)."""
    x = np.uint64(seed)
    x += np.uint64(0x9E3779B97F4A7C15)
    a = _splitmix(x)
    x += np.uint64(0x9E3779B97F4A7C15)
    b = _splitmix(x)
    x += np.uint64(0x9E3779B97F4A7C15)
    c = _splitmix(x)
    x += np.uint64(0x9E3779B97F4A7C15)
    return a, b, c, _splitmix(x)


@njit(cache=True, nogil=True)
def seed_state(seed, state):
    """Fill ``state`` (uint64[4]) from an integer seed with splitmix64."""
    store(seeded(seed), state)


@njit(cache=True, nogil=True, inline="always")
def load(state):
    """The generator state ``state`` (uint64[4]) as a value: a 4-tuple the ``*_v`` functions
    take and return. A kernel that draws many numbers in a loop keeps this value in registers;
    through the array every draw stores and reloads the state, because numba cannot prove that
    the other arrays a loop writes do not overlap it (the particle filter: about 12 %)."""
    return state[0], state[1], state[2], state[3]


@njit(cache=True, nogil=True, inline="always")
def store(g, state):
    """Write the state value ``g`` (from :func:`load` or a ``*_v`` function) back to ``state``."""
    state[0] = g[0]
    state[1] = g[1]
    state[2] = g[2]
    state[3] = g[3]


@njit(cache=True, nogil=True, inline="always")
def next_u64_v(g):
    """The next 64-bit word of xoshiro256++ from the state value ``g``: ``(word, new g)``."""
    s0, s1, s2, s3 = g
    a = s0 + s3
    result = ((a << np.uint64(23)) | (a >> np.uint64(41))) + s0
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << np.uint64(45)) | (s3 >> np.uint64(19))
    return result, (s0, s1, s2, s3)


@njit(cache=True, nogil=True, inline="always")
def uniform_v(g):
    """A uniform double in [0, 1) from the top 53 bits: ``(value, new g)``."""
    r, g = next_u64_v(g)
    return np.float64(r >> np.uint64(11)) * (1.0 / 9007199254740992.0), g


@njit(cache=True, nogil=True, inline="always")
def normal_v(g):
    """A standard normal draw (ziggurat): ``(value, new g)``."""
    while True:
        r, g = next_u64_v(g)
        iz = np.int64(r & np.uint64(255))
        j = np.int64(r) >> np.int64(11)  # signed 53-bit value, bits 11-63
        x = j * _WN[iz]
        if abs(j) < _KN[iz]:
            return x, g
        if iz == 0:
            # the tail beyond _R (Marsaglia 1964)
            while True:
                u1, g = uniform_v(g)
                u2, g = uniform_v(g)
                xx = -np.log(1.0 - u1) / _R
                yy = -np.log(1.0 - u2)
                if yy + yy >= xx * xx:
                    return (_R + xx if j > 0 else -(_R + xx)), g
        u, g = uniform_v(g)
        if _FN[iz] + u * (_FN[iz - 1] - _FN[iz]) < np.exp(-0.5 * x * x):
            return x, g


@njit(cache=True, nogil=True, inline="always")
def next_u64(state):
    """The next 64-bit word of xoshiro256++ (state updated in place)."""
    r, g = next_u64_v(load(state))
    store(g, state)
    return r


@njit(cache=True, nogil=True, inline="always")
def uniform(state):
    """A uniform double in [0, 1) from the top 53 bits (state updated in place)."""
    u, g = uniform_v(load(state))
    store(g, state)
    return u


@njit(cache=True, nogil=True, inline="always")
def normal(state):
    """A standard normal draw (ziggurat; state updated in place)."""
    x, g = normal_v(load(state))
    store(g, state)
    return x


@njit(cache=True, nogil=True)
def fill_normal(state, out):
    """Fill the contiguous array ``out`` with standard normal draws, in memory order."""
    flat = out.reshape(-1)
    for i in range(flat.shape[0]):
        flat[i] = normal(state)
