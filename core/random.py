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


@njit(cache=True, nogil=True)
def seed_state(seed, state):
    """Fill ``state`` (uint64[4]) from an integer seed with splitmix64."""
    x = np.uint64(seed)
    for i in range(4):
        x += np.uint64(0x9E3779B97F4A7C15)
        z = x
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        state[i] = z ^ (z >> np.uint64(31))


@njit(cache=True, nogil=True, inline="always")
def next_u64(state):
    """The next 64-bit word of xoshiro256++ (state updated in place)."""
    s0 = state[0]
    s1 = state[1]
    s2 = state[2]
    s3 = state[3]
    a = s0 + s3
    result = ((a << np.uint64(23)) | (a >> np.uint64(41))) + s0
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << np.uint64(45)) | (s3 >> np.uint64(19))
    state[0] = s0
    state[1] = s1
    state[2] = s2
    state[3] = s3
    return result


@njit(cache=True, nogil=True, inline="always")
def uniform(state):
    """A uniform double in [0, 1) from the top 53 bits."""
    return np.float64(next_u64(state) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, nogil=True, inline="always")
def normal(state):
    """A standard normal draw (ziggurat)."""
    while True:
        r = next_u64(state)
        iz = np.int64(r & np.uint64(255))
        j = np.int64(r) >> np.int64(11)  # signed 53-bit value, bits 11-63
        x = j * _WN[iz]
        if abs(j) < _KN[iz]:
            return x
        if iz == 0:
            # the tail beyond _R (Marsaglia 1964)
            while True:
                xx = -np.log(1.0 - uniform(state)) / _R
                yy = -np.log(1.0 - uniform(state))
                if yy + yy >= xx * xx:
                    return _R + xx if j > 0 else -(_R + xx)
        if _FN[iz] + uniform(state) * (_FN[iz - 1] - _FN[iz]) < np.exp(-0.5 * x * x):
            return x


@njit(cache=True, nogil=True)
def fill_normal(state, out):
    """Fill the contiguous array ``out`` with standard normal draws, in memory order."""
    flat = out.reshape(-1)
    for i in range(flat.shape[0]):
        flat[i] = normal(state)
