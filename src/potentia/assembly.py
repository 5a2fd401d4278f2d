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
        """Indices as (m, q): the same (m, 1) view of the same (m,) array on every call, so identity caches hold."""
        return _column(self.indices) if self.indices.ndim == 1 else self.indices


#: (m, 1) views of (m,) particle index arrays, by the array's identity (the array kept alive with its view).
_COLUMNS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _column(indices: np.ndarray) -> np.ndarray:
    kept = _COLUMNS.get(id(indices))
    if kept is not None and kept[0] is indices:
        return kept[1]
    if len(_COLUMNS) > 256:  # arrays made afresh for each call are not kept long
        _COLUMNS.clear()
    view = indices.reshape(-1, 1)
    _COLUMNS[id(indices)] = (indices, view)
    return view


@dataclass
class _Pattern:
    """Where blocks land in the CSR arrays, found once per set of index arrays.

    The pattern is built per 3x3 block, not per entry (nine times smaller).
    Distinct blocks are sorted by (block row, block column); the entry (i, j)
    of distinct block b lies at data[base[b] + i·stride[b] + j] of the CSR
    arrays, where row 3r + i holds, block after block, the three columns of
    each block of block row r.
    """

    signature: tuple
    keep_alive: list  # the index arrays, so that their ids stay unique
    slots: list  # per part: (m, q, q), the distinct block each element block adds into
    base: np.ndarray  # (blocks,)
    stride: np.ndarray  # (blocks,)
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
        """Add the blocks of elements of q particles: block [e, a, b] is ∂f_{indices[e, a]}/∂p_{indices[e, b]}.

        Parameters
        ----------
        indices : (m, q) int64
            The particles of each element; pass the same array on every call (the pattern is cached
            by its identity).
        dfdx : (m, q, q, 3, 3) float64, optional
            Blocks of ∂f/∂x (N/m); None adds none.
        dfdv : (m, q, q, 3, 3) float64, optional
            Blocks of ∂f/∂v (N s/m); None adds none.
        """
        for key, blocks in (("dfdx", dfdx), ("dfdv", dfdv)):
            if blocks is not None:
                self._parts[key].append(_Part(indices, blocks, pair=False))

    def add_pair_blocks(self, pairs: np.ndarray, dfdx=None, dfdv=None) -> None:
        """Add the blocks B = ∂f_k/∂p_k of pair elements whose forces depend on p_k − p_l.

        The four blocks of pair (k, l) are B·PAIR_SIGNS: +B on (k, k) and
        (l, l), −B on (k, l) and (l, k).

        Parameters
        ----------
        pairs : (m, 2) int64
            The particles (k, l) of each pair; pass the same array on every call.
        dfdx : (m, 3, 3) float64, optional
            Blocks of ∂f/∂x (N/m); None adds none.
        dfdv : (m, 3, 3) float64, optional
            Blocks of ∂f/∂v (N s/m); None adds none.
        """
        for key, blocks in (("dfdx", dfdx), ("dfdv", dfdv)):
            if blocks is not None:
                self._parts[key].append(_Part(pairs, blocks, pair=True))

    def add_particle_blocks(self, particles: np.ndarray, dfdx=None, dfdv=None) -> None:
        """Add single-particle blocks on the diagonal.

        Parameters
        ----------
        particles : (m,) int64
            The particle of each block; pass the same array on every call.
        dfdx : (m, 3, 3) float64, optional
            Blocks of ∂f/∂x (N/m); None adds none.
        dfdv : (m, 3, 3) float64, optional
            Blocks of ∂f/∂v (N s/m); None adds none.
        """
        for key, blocks in (("dfdx", dfdx), ("dfdv", dfdv)):
            if blocks is not None:
                self._parts[key].append(_Part(particles, blocks, pair=False))

    def parts(self) -> list[tuple[str, np.ndarray, np.ndarray, bool]]:
        """The blocks added so far, as (key, elements, blocks, pair) in the order they were added.

        ``key`` is "dfdx" or "dfdv"; ``elements`` (m, q) the particles of each
        element (q = 1 for single-particle blocks); ``blocks`` as passed (see
        the ``add_*`` methods); ``pair`` True for the B of :meth:`add_pair_blocks`.

        Returns
        -------
        list of (str, ndarray, ndarray, bool)
            (key, elements, blocks, pair) of every call that added blocks.
        """
        return [(key, p.elements, p.blocks, p.pair) for key in ("dfdx", "dfdv") for p in self._parts[key]]

    # -- assembly -----------------------------------------------------------
    def assemble(self, cache: dict | None = None) -> tuple[sp.csr_array, sp.csr_array]:
        """The summed blocks as sparse matrices.

        Both matrices share one sparsity pattern, the union of all blocks
        and the diagonal, so that combinations such as M − h D − h² K are
        plain operations on their ``data`` arrays.

        Parameters
        ----------
        cache : dict, optional
            Owned by the caller (the system): the sparsity pattern is kept in it between calls, and
            rebuilt when the blocks' index arrays change. None builds it afresh.

        Returns
        -------
        dfdx : scipy.sparse.csr_array
            ∂f/∂x (N/m), shape (3n, 3n).
        dfdv : scipy.sparse.csr_array
            ∂f/∂v (N s/m), shape (3n, 3n).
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
                _scatter_pair(blocks, slots, pattern.base, pattern.stride, data[key])
            else:
                _scatter(blocks.reshape(-1, 3, 3), slots.reshape(-1), pattern.base, pattern.stride, data[key])
        return tuple(_csr(data[key], pattern, N) for key in ("dfdx", "dfdv"))


def _csr(data: np.ndarray, pattern: _Pattern, N: int) -> sp.csr_array:
    A = sp.csr_array((data, pattern.indices, pattern.indptr), shape=(N, N))
    A.has_canonical_format = True  # sorted, no duplicates: built from np.unique
    return A


@njit(cache=True)
def _scatter(blocks, slots, base, stride, data):
    """Add element blocks (k, 3, 3) into the CSR data of their distinct blocks slots (k,)."""
    for e in range(blocks.shape[0]):
        b = slots[e]
        for i in range(3):
            row = base[b] + i * stride[b]
            for j in range(3):
                data[row + j] += blocks[e, i, j]


@njit(cache=True)
def _scatter_pair(B, slots, base, stride, data):
    """The four blocks of each pair, PAIR_SIGNS[a, b] B[e], into their distinct blocks slots[e, a, b]."""
    for e in range(B.shape[0]):
        for a in range(2):
            for c in range(2):
                sign = 1.0 if a == c else -1.0
                b = slots[e, a, c]
                for i in range(3):
                    row = base[b] + i * stride[b]
                    for j in range(3):
                        data[row + j] += sign * B[e, i, j]


def _build_pattern(parts: list[_Part], N: int, signature: tuple) -> _Pattern:
    n = N // 3
    elements = [p.elements for p in parts]
    keys = [(idx[:, :, None] * n + idx[:, None, :]).ravel() for idx in elements]
    diagonal = np.arange(n, dtype=np.int64) * (n + 1)
    unique, inverse = np.unique(np.concatenate([*keys, diagonal]), return_inverse=True)
    block_row, block_col = unique // n, unique % n
    per_row = np.bincount(block_row, minlength=n)  # blocks in each block row
    first = np.concatenate([[0], np.cumsum(per_row)])  # first block of each block row
    rank = np.arange(len(unique)) - first[block_row]  # position of a block within its row
    base = 9 * first[block_row] + 3 * rank
    stride = 3 * per_row[block_row]
    # scalar CSR: row 3r + i starts at 9 first[r] + 3 i per_row[r] and holds per_row[r] blocks of 3 columns
    rows = np.arange(N)
    indptr = np.append(9 * first[rows // 3] + 3 * (rows % 3) * per_row[rows // 3], 9 * first[-1]).astype(np.int64)
    indices = np.empty(9 * len(unique), dtype=np.int64)
    for i in range(3):
        for j in range(3):
            indices[base + i * stride + j] = 3 * block_col + j
    sizes = np.cumsum([0] + [k.size for k in keys])
    slots = [
        inverse.ravel()[a:b].reshape(idx.shape[0], idx.shape[1], idx.shape[1])
        for a, b, idx in zip(sizes[:-1], sizes[1:], elements, strict=True)
    ]
    return _Pattern(signature, [p.indices for p in parts], slots, base, stride, indptr, indices)
