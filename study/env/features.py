"""What each candidate pose would add if measured next: the learnable part of the v1 envs.

With the measured poses' information ``M`` and a prior ``R = delta * mean_i(M_i)`` (a
thousandth of an average candidate, :data:`RIDGE`: every quantity is defined from the first
step, and ``R`` transforms with the units like ``M``, so nothing depends on them), candidate
``i`` with block ``J_i`` (``rows x p``), ``U_i = J_i W`` (``W W^T = (M + R)^-1``) and
``S_i = U_i U_i^T`` with eigenvalues ``mu``:

- log-det gain ``sum log(1 + mu)`` = ``log det(M + R + J_i^T J_i) - log det(M + R)``
  (>= 0, the D-optimal gain);
- leverage ``sum mu / (1 + mu) / rows`` in [0, 1]: the share of the candidate's rows the
  current design cannot yet predict;
- criterion gain ``log c(M + R + J_i^T J_i) - log c(M + R)`` for the env's
  criterion ``c`` (O1's is the log-det gain over ``2p`` or ``p``).
"""

from __future__ import annotations

import numpy as np

from study.identification.indices import CRITERIA, criterion_of_spectrum

#: The prior's weight: this fraction of the pool's mean information matrix.
RIDGE = 1e-3


class CandidateFeatures:
    """Per-candidate gains for one pool.

    Parameters
    ----------
    blocks : ndarray, shape (n, rows, p)
        The candidates' identification Jacobian blocks.
    criterion : str
        ``"O1"`` .. ``"O5"``.
    spectrum : {"singular", "gram"}
        Spectrum convention of the indices.
    ridge : ndarray, shape (p, p), optional
        The prior ``R``, if already computed (:data:`RIDGE` times the candidates' mean
        information matrix).
    """

    def __init__(self, blocks: np.ndarray, criterion: str, spectrum: str,
                 ridge: np.ndarray | None = None) -> None:
        self.blocks = np.ascontiguousarray(blocks, dtype=float)
        self.n, self.rows, self.p = blocks.shape
        self._info: np.ndarray | None = None
        self.column = CRITERIA.index(criterion)
        self.spectrum = spectrum
        self.ridge = RIDGE * self.info.mean(axis=0) if ridge is None else ridge

    @property
    def info(self) -> np.ndarray:
        """``blocksᵀ blocks`` per candidate, ``(n, p, p)`` (computed on first use)."""
        if self._info is None:
            self._info = np.einsum("nrp,nrq->npq", self.blocks, self.blocks)
        return self._info

    def info_of(self, i: int) -> np.ndarray:
        """Candidate ``i``'s ``blocksᵀ blocks`` ``(p, p)`` (without computing all)."""
        if self._info is not None:
            return self._info[i]
        return self.blocks[i].T @ self.blocks[i]

    def spectrum_of(self, matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eigenvalues (ascending) and eigenvectors of ``matrix + R``."""
        return np.linalg.eigh(matrix + self.ridge)

    def log_criterion(self, lam: np.ndarray) -> float:
        """``log c(M + R)`` from the ascending eigenvalues ``lam`` of ``M + R``."""
        return float(np.log(criterion_of_spectrum(lam, self.column, self.spectrum)))

    def compute(self, matrix: np.ndarray, lam: np.ndarray, vectors: np.ndarray,
                candidates: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Log-det gains, leverages and criterion gains of the candidates.

        Parameters
        ----------
        matrix : ndarray, shape (p, p)
            Information of the poses measured so far.
        lam, vectors : ndarray, shapes (p,) and (p, p)
            Eigenvalues (ascending) and eigenvectors of ``matrix + R``.
        candidates : ndarray of int
            Which candidates; the others get zeros.

        Returns
        -------
        logdet_gain, leverage, criterion_gain : ndarray, shape (n,)
        """
        idx = np.asarray(candidates, dtype=int)
        logdet = np.zeros(self.n)
        leverage = np.zeros(self.n)
        crit = np.zeros(self.n)
        if idx.size == 0:
            return logdet, leverage, crit
        whiten = vectors / np.sqrt(np.maximum(lam, 1e-300))              # (M + R)^-1/2
        U = self.blocks[idx] @ whiten                                  # (m, rows, p)
        mu = np.maximum(np.linalg.eigvalsh(U @ U.transpose(0, 2, 1)), 0.0)
        logdet[idx] = np.log1p(mu).sum(axis=1)
        leverage[idx] = (mu / (1.0 + mu)).sum(axis=1) / self.rows
        if self.column == 0:
            crit[idx] = logdet[idx] / (2 * self.p if self.spectrum == "singular" else self.p)
        else:
            base = self.log_criterion(lam)
            both = np.linalg.eigvalsh(matrix[None] + self.ridge + self.info[idx])
            values = np.array([criterion_of_spectrum(row, self.column, self.spectrum)
                               for row in both])
            crit[idx] = np.log(values) - base
        return logdet, leverage, crit

    def observe(self, matrix: np.ndarray, open_: np.ndarray,
                ) -> tuple[np.ndarray, np.ndarray, float]:
        """The open candidates' observed gains and ``log c(M + R)``: the step's path.

        O1 takes one compiled call without eigendecompositions
        (:func:`study.env.kernels.o1_observation`, equal to :meth:`compute` to rounding);
        the other criteria take :meth:`compute`.

        Parameters
        ----------
        matrix : ndarray, shape (p, p)
            Information of the poses measured so far.
        open_ : ndarray of bool, shape (n,)
            Candidates to evaluate (the others read 0).

        Returns
        -------
        rows : ndarray of float32, shape (4, n)
            ``tanh(logdet_gain / p)``, ``clip(leverage, 0, 1)``, ``tanh(criterion_gain)``
            and the criterion gain over the best open one's, clipped to [0, 1].
        criterion_gain : ndarray, shape (n,)
        log_value : float
            ``log c(M + R)``.
        """
        from study.env.kernels import o1_observation, squashed_features

        rows = np.empty((4, self.n), dtype=np.float32)
        crit = np.empty(self.n)
        if self.column == 0:
            scale = 2 * self.p if self.spectrum == "singular" else self.p
            total = o1_observation(matrix, self.ridge, self.blocks, open_, scale, crit, rows)
            if total == total:                          # NaN: not positive definite
                return rows, crit, float(total / scale - 0.5 * np.log(self.p))
        lam, vectors = self.spectrum_of(matrix)
        logdet, leverage, crit = self.compute(matrix, lam, vectors, np.flatnonzero(open_))
        squashed_features(logdet, leverage, crit, open_, self.p, rows)
        return rows, crit, self.log_criterion(lam)
