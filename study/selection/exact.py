"""Branch and bound: the best k-subset for O1, O3 or O5, with a proof of optimality.

A node fixes some poses in (``F``) and some out; the rest are free, and ``r = k - |F|`` of
them are still to choose. Its bound, cheapest first:

1. every free pose in: ``phi(M_F + sum_free M_i)`` bounds every subset of the node (each
   surrogate is monotone in the PSD order), and a rank-deficient sum closes the node;
2. the convex relaxation restricted to the node, ``max phi(M_F + sum w_i M_i)`` over
   ``0 <= w <= 1``, ``sum w = r``, certified by its linearisation
   (:func:`~study.selection.concave.certificate`). O1, and O5 on the gram spectrum (IA's)
   at nodes of up to :data:`NEWTON_NODE_POSES` free poses, are solved by a log-barrier
   Newton method (:mod:`study.selection.newton`: the ``n x n`` Newton system is cheap and
   the certificate closes to 1e-12); O3 and other O5 nodes by projected gradient ascent.
   The solver stops as soon as the certificate falls below the incumbent.

The linearisation also fixes poses whose forced inclusion (exclusion) cannot beat the
incumbent (reduced costs); nodes with at most :data:`LEAF_SUBSETS` subsets are enumerated.
The incumbent starts from exchange and improves by rounding each node's relaxed weights;
nodes go depth first, the child with the pose of largest relaxed weight first.

A node is closed when its bound is at most ``incumbent * (1 + rtol)``: at the end no subset
beats the result by more than ``rtol`` (relative), and ``exact`` is true. At a time or node
limit the result is the incumbent with the certified gap ``max open bound / value - 1``.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from sim.errors import RankDeficientError
from study.identification.indices import single_criterion_from_sorted
from study.selection.concave import (
    BOUNDED_CRITERIA,
    ascent_step,
    certificate,
    phi_and_gradient,
    project_capped_simplex,
    value_of_phi,
)
from study.selection.core import Problem, SelectionResult
from study.selection.newton import barrier_newton, newton_surrogate
from study.selection.subsets import batched_eigenvalues

#: Relative tolerance of the proof: no subset beats the result by more than this.
EXACT_RTOL = 1e-9
#: A leaf's eigenvalue problems are split over threads from this many per thread (a leaf
#: has at most :data:`LEAF_SUBSETS`; thread start-up is ~0.1 ms, a 30 x 30 problem ~25 us).
LEAF_MIN_PER_THREAD = 256
#: Subsets per batch of a leaf's enumeration (about 40 MB at 34 parameters).
LEAF_CHUNK = 4096
#: A node's relaxation that does not close is solved to this share of its surrogate, enough
#: to branch on (its certificate is valid wherever the solver stops).
BRANCH_PRECISION = 1e-7
#: O5's (gram) node relaxations are solved by Newton up to this many free poses, by
#: gradient ascent above (Newton's n x n steps cost more than they gain there: UR10 IA,
#: 20 of 100, the same gap at 30 s from 268 nodes as from 625).
NEWTON_NODE_POSES = 60
#: Nodes with at most this many subsets left are enumerated exactly instead of bounded.
LEAF_SUBSETS = 2048
_BOUND = "on the node's relaxation, certified by its linearisation (the r largest gradients)"
#: How each criterion's node bounds are proved (reported in ``info["certificate"]``).
CERTIFICATES = {"O1": f"log-barrier Newton {_BOUND}",
                "O5": f"log-barrier Newton (gram; singular: projected gradient) {_BOUND}",
                "O3": f"projected gradient {_BOUND}; O3 through softmin, slack inside rtol"}


@dataclass
class _Node:
    fixed_in: np.ndarray        # bool (n,)
    fixed_out: np.ndarray       # bool (n,)
    bound: float                # an upper bound on the criterion (the parent's)
    weights: np.ndarray | None  # the parent's relaxed weights over all poses (warm start)


@dataclass
class _Relaxation:
    bound: float                # criterion-space upper bound of the node
    weights: np.ndarray         # relaxed weights of the free poses
    base: float                 # phi - g^T w: the linearisation's constant
    gradient: np.ndarray        # g at the weights (free poses)
    beta: float
    steps: int = 0              # solver iterations


class BranchAndBound:
    """One exact search (see the module docstring); :func:`exact` runs it."""

    def __init__(self, problem: Problem, k: int, rtol: float,
                 leaf_subsets: int = LEAF_SUBSETS) -> None:
        self.problem = problem
        self.k = k
        self.rtol = rtol
        self.leaf_subsets = leaf_subsets
        self.p = problem.n_params
        self.n = problem.n_poses
        self.value = -np.inf
        self.subset = np.arange(k)
        self.nodes = 0
        self.fixed = 0

    # --- the incumbent -----------------------------------------------------------------
    def offer(self, subset: np.ndarray) -> None:
        """Evaluate a k-subset exactly; keep it if it beats the incumbent."""
        value, _ = self.problem.value_of(subset)
        if np.isfinite(value) and value > self.value:
            self.value, self.subset = float(value), np.sort(np.asarray(subset, dtype=int))

    def enumerate(self, fixed_in: np.ndarray, free: np.ndarray, r: int) -> None:
        """Evaluate every subset of a small node exactly, in batches of :data:`LEAF_CHUNK`.

        The information matrices come from one indicator-matrix product (as the exhaustive
        search builds them) and their eigenvalues are split over threads (LAPACK releases
        the GIL; a Monte-Carlo worker keeps one, :func:`~study.selection.subsets.
        threads_limited_to`).
        """
        pr = self.problem
        base = pr.info[fixed_in].sum(axis=0)
        ins = np.flatnonzero(fixed_in)
        every = np.array(list(itertools.combinations(range(free.size), r)), dtype=np.intp)
        info_free = pr.info[free].reshape(free.size, self.p * self.p)
        for start in range(0, every.shape[0], LEAF_CHUNK):     # bounded memory
            local = every[start:start + LEAF_CHUNK]
            indicator = np.zeros((local.shape[0], free.size))
            np.put_along_axis(indicator, local, 1.0, axis=1)
            batch = (indicator @ info_free).reshape(-1, self.p, self.p) + base
            lam = batched_eigenvalues(batch, min_per_thread=LEAF_MIN_PER_THREAD)
            pr.evaluations += lam.shape[0]
            values, _ = single_criterion_from_sorted(lam, pr.column, pr.spectrum, pr.rtol)
            keys = np.where(np.isnan(values), -np.inf, values)
            best = int(np.argmax(keys))
            if np.isfinite(keys[best]) and keys[best] > self.value:
                self.value = float(keys[best])
                self.subset = np.sort(np.concatenate([ins, free[local[best]]]))

    def closes(self, bound: float) -> bool:
        """Whether no subset under ``bound`` can beat the incumbent by more than rtol."""
        return bound <= self.value * (1.0 + self.rtol) if np.isfinite(self.value) else False

    # --- bounds -------------------------------------------------------------------------
    def _phi(self, matrix: np.ndarray) -> float:
        info = np.zeros((0, self.p, self.p))
        phi, _ = phi_and_gradient(self.problem.criterion, self.problem.spectrum, matrix,
                                  info, np.zeros(0), self._beta)
        return phi

    def relax(self, fixed_in: np.ndarray, free: np.ndarray, r: int,
              warm: np.ndarray | None) -> _Relaxation | None:
        """The node's certified relaxation bound (None: no full-rank subset in the node)."""
        pr = self.problem
        base = pr.info[fixed_in].sum(axis=0)
        everything = base + pr.info[free].sum(axis=0)
        phi_all = self._phi(everything)
        if not np.isfinite(phi_all):
            return None
        cheap = value_of_phi(pr.criterion, pr.spectrum, self.p, phi_all, self._beta)
        info = pr.info[free]
        if self.closes(cheap):
            return _Relaxation(cheap, np.full(free.size, r / free.size), 0.0,
                               np.zeros(free.size), self._beta)
        w = np.full(free.size, r / free.size)
        if warm is not None:                            # the parent's, back in the interior
            w = 0.5 * project_capped_simplex(warm, r) + 0.5 * w
        kind = newton_surrogate(pr.criterion, pr.spectrum)
        if kind == "log_det" or (kind is not None and free.size <= NEWTON_NODE_POSES):
            return self._newton(kind, base, info, pr.blocks[free], w, r, cheap)
        return self._gradient(base, info, w, r, cheap)

    def _finish(self, phi: float, g: np.ndarray, w: np.ndarray, r: int, cheap: float,
                steps: int) -> _Relaxation:
        cert = certificate(phi, g, w, r)
        bound = min(cheap, value_of_phi(self.problem.criterion, self.problem.spectrum, self.p,
                                        cert, self._beta))
        return _Relaxation(bound, w, float(phi - g @ w), g, self._beta, steps)

    def _newton(self, kind: str, base: np.ndarray, info: np.ndarray, blocks: np.ndarray,
                w: np.ndarray, r: int, cheap: float) -> _Relaxation:
        """O1's and O5's (gram) node relaxation (:func:`study.selection.newton.barrier_newton`)."""
        pr = self.problem

        def closes(cert: float) -> bool:
            return self.closes(value_of_phi(pr.criterion, pr.spectrum, self.p, cert))

        # O1 to the barrier's end (its steps are cheap); O5 as its gradient ascent stops
        precision = 0.0 if kind == "log_det" else BRANCH_PRECISION
        phi, g, w, steps = barrier_newton(kind, base, info, blocks, w, r, closes, precision)
        return self._finish(phi, g, w, r, cheap, steps)

    def _gradient(self, base: np.ndarray, info: np.ndarray, w: np.ndarray, r: int,
                  cheap: float, iterations: int = 200) -> _Relaxation:
        """Projected gradient ascent (O3, O5), stopped when the node closes or converges."""
        pr = self.problem
        beta = self._beta

        def evaluate(x: np.ndarray) -> tuple[float, np.ndarray]:
            return phi_and_gradient(pr.criterion, pr.spectrum, base, info, x, beta)

        phi, g = evaluate(w)
        best_phi_bound, best = np.inf, (phi, g, w)
        step = 1.0 / max(float(np.abs(g).max()), 1e-300)
        used = 0
        for used in range(1, iterations + 1):  # noqa: B007 (reported after the loop)
            cert = certificate(phi, g, w, r)
            if cert < best_phi_bound:
                best_phi_bound, best = cert, (phi, g, w)
            if self.closes(value_of_phi(pr.criterion, pr.spectrum, self.p, cert, self._beta)):
                break
            if cert - phi <= BRANCH_PRECISION * max(abs(phi), 1e-300):   # enough to branch
                break
            w_new, phi_new, g_new, step = ascent_step(evaluate, w, phi, g, step, r)
            if np.allclose(w_new, w, rtol=0, atol=1e-15):
                break
            w, phi, g = w_new, phi_new, g_new
            step *= 2.0
        return self._finish(*best, r, cheap, used)

    @property
    def _beta(self) -> float:
        """O3's softmin sharpness: its slack log(p)/beta is rtol of the incumbent's lambda."""
        if self.problem.criterion != "O3" or not np.isfinite(self.value):
            return 1.0
        lam = self.value**2 if self.problem.spectrum == "singular" else self.value
        return float(np.log(self.p) / (0.25 * self.rtol * max(lam, 1e-300)))


def exact(problem: Problem, k: int, time_limit: float | None = 60.0,
          node_limit: int | None = None, rtol: float = EXACT_RTOL,
          start: np.ndarray | None = None, progress: bool = False,
          leaf_subsets: int = LEAF_SUBSETS) -> SelectionResult:
    """The best k-subset for O1, O3 or O5 by branch and bound, with a certificate.

    Parameters
    ----------
    problem : Problem
        Blocks and criterion (``O1``, ``O3`` or ``O5``).
    k : int
        Subset size.
    time_limit : float, optional
        Seconds before the search stops with the incumbent and its certified gap. The root
        node (the relaxation over the whole pool) is always bounded first, so a stopped
        search reports a finite bound; the start (greedy, exchange) and the root count
        towards the limit and may overrun it.
    node_limit : int, optional
        Nodes before the search stops likewise (at least the root).
    rtol : float
        Relative tolerance of the proof (see the module docstring).
    start : array_like of int, optional
        A known good subset (default: exchange from the greedy subset).
    progress : bool
        Progress bar with the current gap.
    leaf_subsets : int
        Nodes with at most this many subsets left are enumerated (0: always bound).

    Returns
    -------
    SelectionResult
        ``bound`` is the certified upper bound; ``info`` holds ``exact`` (proved optimal),
        ``gap`` (certified, relative), ``nodes``, ``fixed`` (poses fixed by reduced costs),
        ``seconds``, ``certificate`` (how the bound was proved) and ``rtol``.
    """
    from study.selection.exchange import exchange
    from study.selection.greedy import greedy

    if problem.criterion not in BOUNDED_CRITERIA:
        raise ValueError(f"exact search needs a concave criterion: {list(BOUNDED_CRITERIA)}; "
                         f"{problem.criterion} is a ratio (use exhaustive search for it)")
    if not 0 < rtol < 1:
        raise ValueError(f"rtol must be in (0, 1), got {rtol}")
    t0 = time.perf_counter()
    k = problem.check_k(k)
    evaluations0 = problem.evaluations
    bb = BranchAndBound(problem, k, rtol, leaf_subsets)
    if start is not None:
        bb.offer(np.asarray(start, dtype=int))
    bb.offer(exchange(problem, k, start=greedy(problem, k).selected).selected)
    n = problem.n_poses
    stack = [_Node(np.zeros(n, bool), np.zeros(n, bool), np.inf, None)]
    bar = tqdm(desc=f"exact {problem.criterion}", unit="node", disable=not progress)
    stopped = False
    try:
        while stack:
            node = stack.pop()
            if bb.closes(node.bound):
                continue
            # the root is always bounded, so a stopped search still certifies a gap
            if bb.nodes and ((time_limit is not None and time.perf_counter() - t0 > time_limit)
                             or (node_limit is not None and bb.nodes >= node_limit)):
                stack.append(node)
                stopped = True
                break
            bb.nodes += 1
            _expand(bb, node, stack)
            bar.update(1)
            if bb.nodes % 20 == 0:
                bar.set_postfix(gap=f"{_gap(bb, stack):.2e}")
    finally:
        bar.close()
    if not np.isfinite(bb.value):
        raise RankDeficientError(f"no {k}-subset of the {n} poses has full rank "
                                 f"{problem.n_params}; choose a larger k or other poses")
    gap = _gap(bb, stack) if stopped else 0.0
    selected = bb.subset
    method = CERTIFICATES[problem.criterion]
    value, rank = problem.value_of(selected)
    bound = value * (1.0 + gap)
    return SelectionResult(
        "exact", problem.criterion, problem.spectrum, n, k, selected,
        sorted(set(range(n)) - set(selected.tolist())), [value], value, rank,
        time.perf_counter() - t0, problem.evaluations - evaluations0, bound,
        info={"exact": not stopped, "gap": float(gap), "nodes": bb.nodes, "fixed": bb.fixed,
              "seconds": time.perf_counter() - t0, "rtol": rtol, "certificate": method,
              "stopped_by": (None if not stopped else
                             "node limit" if node_limit is not None and bb.nodes >= node_limit
                             else "time limit")})


def _gap(bb: BranchAndBound, stack: list[_Node]) -> float:
    """Certified relative gap: the best open bound over the incumbent, minus one."""
    top = max((node.bound for node in stack), default=bb.value)
    return float(max(top / bb.value - 1.0, 0.0)) if np.isfinite(top) else float("inf")


def _expand(bb: BranchAndBound, node: _Node, stack: list[_Node]) -> None:
    """Bound one node; close it, fix poses by reduced costs, or branch."""
    fixed_in, fixed_out = node.fixed_in.copy(), node.fixed_out.copy()
    while True:
        free = np.flatnonzero(~fixed_in & ~fixed_out)
        r = bb.k - int(fixed_in.sum())
        if r == 0 or r == free.size:
            bb.offer(np.flatnonzero(fixed_in | (~fixed_out if r else fixed_in)))
            return
        if math.comb(free.size, r) <= bb.leaf_subsets:
            bb.enumerate(fixed_in, free, r)
            return
        warm = None if node.weights is None else node.weights[free]
        relaxed = bb.relax(fixed_in, free, r, warm)
        if relaxed is None or bb.closes(relaxed.bound):
            return
        w = relaxed.weights
        bb.offer(np.concatenate([np.flatnonzero(fixed_in), free[np.argsort(-w)[:r]]]))
        if bb.closes(relaxed.bound):
            return
        verdict = _fix_by_reduced_costs(bb, relaxed, free, r, fixed_in, fixed_out)
        if verdict == "closed":
            return
        if verdict == "unchanged":
            break
    weights = np.zeros(bb.n)
    weights[free] = w
    weights[fixed_in] = 1.0
    fractional = np.minimum(w, 1.0 - w)
    j = free[int(np.argmax(np.where(fractional > 1e-6, w, -1.0)))] if (
        fractional > 1e-6).any() else free[int(np.argmax(w))]
    out_in, out_out = fixed_in.copy(), fixed_out.copy()
    out_out[j] = True
    stack.append(_Node(out_in, out_out, relaxed.bound, weights))
    in_in = fixed_in.copy()
    in_in[j] = True
    stack.append(_Node(in_in, fixed_out.copy(), relaxed.bound, weights))


def _fix_by_reduced_costs(bb: BranchAndBound, relaxed: _Relaxation, free: np.ndarray, r: int,
                          fixed_in: np.ndarray, fixed_out: np.ndarray) -> str:
    """Fix free poses whose forced inclusion or exclusion cannot beat the incumbent.

    Returns ``"changed"``, ``"unchanged"`` or ``"closed"`` (no subset of the node can beat
    the incumbent: more poses must be in than there is room for, or too few may be).
    """
    g = relaxed.gradient
    if not g.any() or not np.isfinite(bb.value):
        return "unchanged"
    pr = bb.problem
    order = np.sort(g)[::-1]
    top_r, top_r1 = order[:r].sum(), order[:r - 1].sum() if r > 1 else 0.0
    kth, next_ = order[r - 1], order[r] if r < g.size else -np.inf
    in_top = g >= kth
    # forced in: the pose plus the r-1 best others; forced out: the r best others
    with_j = relaxed.base + g + np.where(in_top, top_r - g, top_r1)
    without_j = relaxed.base + np.where(in_top, top_r - g + next_, top_r)

    def value(phi: np.ndarray) -> np.ndarray:
        return np.array([value_of_phi(pr.criterion, pr.spectrum, bb.p, float(x), relaxed.beta)
                         for x in phi])

    out = value(with_j) <= bb.value * (1.0 + bb.rtol)
    into = value(without_j) <= bb.value * (1.0 + bb.rtol)
    if (into & out).any() or into.sum() > r or free.size - out.sum() < r:
        return "closed"
    fixed_out[free[out]] = True
    fixed_in[free[into]] = True
    count = int(out.sum() + into.sum())
    bb.fixed += count
    return "changed" if count else "unchanged"
