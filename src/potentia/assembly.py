"""Assembly of per-element 3x3 blocks into the sparse Jacobians ∂f/∂x, ∂f/∂v.

Terms never build sparse matrices. They hand dense per-element blocks to a
:class:`JacobianAccumulator` (the Witkin–Baraff "accumulator" idea, applied
to derivatives of forces), and the accumulator scatters them into CSR
matrices with one vectorised ``np.bincount``, no Python loop over elements.

The sparsity pattern (where each block entry lands in the CSR arrays) is
computed once and cached: it depends only on the index arrays the terms
pass, which are the same objects on every call for every built-in term.
The values are then added into the CSR data by compiled serial loops, in a
fixed order, so the result is the same to the bit on every run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

#: Sign pattern of a two-particle element whose force depends on d = p_k − p_l
#: only: ∂f_k/∂p_k = B, ∂f_k/∂p_l = −B, ∂f_l/∂p_k = −B, ∂f_l/∂p_l = B.
PAIR_SIGNS = np.array([[1.0, -1.0], [-1.0, 1.0]])


@dataclass
class _Part:
    indices: np.ndarray  # (m, q) particle indices of each element; (m,) for single particles
    blocks: np.ndarray  # (m, q, q, 3, 3); (m, 3, 3) when pair is True or indices is (m,)
    pair: bool  # blocks hold B only; expand with PAIR_SIGNS

    @property
    def elements(self) -> np.ndarray:
        """Indices as (m, q)."""
        return self.indices.reshape(-1, 1) if self.indices.ndim == 1 else self.indices


@dataclass
class _Pattern:
    signature: tuple
    keep_alive: list  # the index arrays, so that their ids stay unique
    slots: list  # per part: (m, q, q, 3, 3) position of each block entry in the CSR data
    indptr: np.ndarray
    indices: np.ndarray


class JacobianAccumulator:
    """Collects the 3x3 blocks of ∂f/∂x and ∂f/∂v that terms contribute.

    Parameters
    ----------
    n : int
        Number of particles; the matrices are 3n x 3n, in the order of the
        note's flat vector p = (p_1x, p_1y, p_1z, p_2x, ...).

    Notes
    -----
    Block ``[e, a, b]`` of an element with particles ``indices[e]`` is the
    3x3 matrix ∂f_{indices[e, a]} / ∂p_{indices[e, b]} (or ∂/∂v). Blocks of
    several elements that land on the same particle pair are summed.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self._parts: dict[str, list[_Part]] = {"dfdx": [], "dfdv": []}

    def add_blocks(self, indices: np.ndarray, dfdx=None, dfdv=None) -> None:
        """Add element blocks of shape (m, q, q, 3, 3) for elements ``indices`` (m, q)."""
        for key, blocks in (("dfdx", dfdx), ("dfdv", dfdv)):
            if blocks is not None:
                self._parts[key].append(_Part(indices, blocks, pair=False))

    def add_pair_blocks(self, pairs: np.ndarray, dfdx=None, dfdv=None) -> None:
        """Add the blocks B = ∂f_k/∂p_k (m, 3, 3) of pair elements whose forces depend on p_k − p_l.

        The four blocks of pair (k, l) are B·PAIR_SIGNS: +B on (k, k) and
        (l, l), −B on (k, l) and (l, k).
        """
        for key, blocks in (("dfdx", dfdx), ("dfdv", dfdv)):
            if blocks is not None:
                self._parts[key].append(_Part(pairs, blocks, pair=True))

    def add_particle_blocks(self, particles: np.ndarray, dfdx=None, dfdv=None) -> None:
        """Add single-particle blocks (m, 3, 3) on the diagonal, at ``particles`` (m,)."""
        for key, blocks in (("dfdx", dfdx), ("dfdv", dfdv)):
            if blocks is not None:
                self._parts[key].append(_Part(particles, blocks, pair=False))

    # -- assembly -----------------------------------------------------------
    def assemble(self, cache: dict | None = None) -> tuple[sp.csr_array, sp.csr_array]:
        """Return (∂f/∂x, ∂f/∂v) as CSR arrays of shape (3n, 3n).

        Both matrices share one sparsity pattern, the union of all blocks
        and the diagonal, so that combinations such as M − h D − h² K are
        plain operations on their ``data`` arrays. ``cache`` is a dict owned by
        the caller (the system) in which that pattern is kept between calls.
        """
        cache = {} if cache is None else cache
        N = 3 * self.n
        parts = [(key, p) for key in ("dfdx", "dfdv") for p in self._parts[key]]
        signature = (N,) + tuple((key, id(p.indices), p.indices.shape, p.pair) for key, p in parts)
        pattern = cache.get("pattern")
        if pattern is None or pattern.signature != signature:
            pattern = _build_pattern([p for _, p in parts], N, signature)
            cache["pattern"] = pattern
        data = {"dfdx": np.zeros(len(pattern.indices)), "dfdv": np.zeros(len(pattern.indices))}
        for (key, part), slots in zip(parts, pattern.slots, strict=True):
            blocks = np.ascontiguousarray(part.blocks, dtype=np.float64)
            if part.pair:
                _scatter_pair(blocks, slots, data[key])
            else:
                _scatter(blocks.reshape(-1), slots.reshape(-1), data[key])
        return tuple(_csr(data[key], pattern, N) for key in ("dfdx", "dfdv"))


def _csr(data: np.ndarray, pattern: _Pattern, N: int) -> sp.csr_array:
    A = sp.csr_array((data, pattern.indices, pattern.indptr), shape=(N, N))
    A.has_canonical_format = True  # sorted, no duplicates: np.unique built it
    return A


@njit(cache=True)
def _scatter(values, slots, data):
    """data[slots[i]] += values[i]."""
    for i in range(values.shape[0]):
        data[slots[i]] += values[i]


@njit(cache=True)
def _scatter_pair(B, slots, data):
    """The four blocks of each pair: data[slots[e, a, b]] += PAIR_SIGNS[a, b] B[e]."""
    for e in range(B.shape[0]):
        for a in range(2):
            for b in range(2):
                sign = 1.0 if a == b else -1.0
                for i in range(3):
                    for j in range(3):
                        data[slots[e, a, b, i, j]] += sign * B[e, i, j]


def _rows_cols(part: _Part) -> tuple[np.ndarray, np.ndarray]:
    idx = part.elements
    q = idx.shape[1]
    comp = np.arange(3)
    rows = 3 * idx[:, :, None, None, None] + comp[None, None, None, :, None]
    cols = 3 * idx[:, None, :, None, None] + comp[None, None, None, None, :]
    shape = (idx.shape[0], q, q, 3, 3)
    return np.broadcast_to(rows, shape).ravel(), np.broadcast_to(cols, shape).ravel()


def _build_pattern(parts: list[_Part], N: int, signature: tuple) -> _Pattern:
    pieces = [_rows_cols(p) for p in parts]
    diagonal = np.arange(N, dtype=np.int64)
    keys = np.concatenate([r * N + c for r, c in pieces] + [diagonal * N + diagonal])
    unique, slots = np.unique(keys, return_inverse=True)
    counts = np.bincount(unique // N, minlength=N)
    indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    sizes = np.cumsum([0] + [r.size for r, _ in pieces])
    per_part = [
        slots.ravel()[a:b].reshape(len(p.indices), p.elements.shape[1], p.elements.shape[1], 3, 3)
        for a, b, p in zip(sizes[:-1], sizes[1:], parts, strict=True)
    ]
    return _Pattern(signature, [p.indices for p in parts], per_part, indptr, (unique % N).astype(np.int64))
