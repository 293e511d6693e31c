import itertools
import json

import numpy as np
import pytest

from study.cli import main
from study.identification.indices import CRITERIA
from study.selection import (
    Problem,
    elimination,
    exchange,
    exhaustive,
    exhaustive_all,
    greedy,
    random_search,
    relaxation_bound,
    select,
)


def plain_values(blocks):
    s = np.linalg.svd(blocks.reshape(-1, blocks.shape[2]), compute_uv=False)
    if s.size < blocks.shape[2] or s[-1] <= 1e-6 * s[0]:
        return np.full(5, -np.inf)
    p = s.size
    return np.array([np.exp(np.log(s).mean()) / np.sqrt(p), s[-1] / s[0], s[-1],
                     s[-1] ** 2 / s[0], 1 / np.sum(1 / s)])


def random_blocks(seed, n=12, rows=3, p=6):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, rows, p)) * rng.uniform(0.2, 5, size=p)


@pytest.mark.parametrize("seed", range(4))
def test_exhaustive_equals_brute_force(seed):
    blocks = random_blocks(seed, n=9, rows=2, p=5)
    found = exhaustive_all(Problem(blocks), 5)
    for c, crit in enumerate(CRITERIA):
        best_value, best_subset = -np.inf, None
        for subset in itertools.combinations(range(9), 5):
            v = plain_values(blocks[list(subset)])[c]
            if v > best_value * (1 + 1e-12) or best_subset is None:
                best_value, best_subset = v, subset
        assert found[crit].value == pytest.approx(best_value, rel=1e-9)
        assert tuple(found[crit].selected) == best_subset


def direct_elimination(blocks, k, column):
    members = list(range(blocks.shape[0]))
    removed = []
    while len(members) > k:
        values = [plain_values(blocks[[m for m in members if m != r]])[column]
                  for r in members]
        j = int(np.argmax(values))        # first maximum: the lowest pose index
        removed.append(members.pop(j))
    return removed


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("criterion", CRITERIA)
def test_elimination_equals_its_definition(seed, criterion):
    blocks = random_blocks(seed, n=14, rows=3, p=6)
    result = elimination(Problem(blocks, criterion), 5)
    assert result.order == direct_elimination(blocks, 5, CRITERIA.index(criterion))
    assert len(result.trace) == 14 - 5 + 1
    assert result.removed == result.order
    assert sorted(result.selected.tolist() + result.order) == list(range(14))


def test_elimination_ties_go_to_lowest_index():
    blocks = random_blocks(7, n=6, rows=3, p=4)
    blocks = np.concatenate([blocks, blocks[:2]])   # poses 6, 7 duplicate 0, 1
    result = elimination(Problem(blocks, "O1"), 6)
    # removing 0 or 6 (or 1 or 7) gives identical subsets; the lowest index goes first
    first = result.order[0]
    assert first in (0, 1, 2, 3, 4, 5)


def direct_greedy(blocks, k, column):
    """Forward addition by its definition: criterion once reachable, else rank, pseudo-det."""
    chosen = []
    while len(chosen) < k:
        rest = [i for i in range(blocks.shape[0]) if i not in chosen]
        values = [plain_values(blocks[[*chosen, j]])[column] for j in rest]
        if np.all(np.isneginf(values)):
            keys = []
            for j in rest:
                s = np.linalg.svd(blocks[[*chosen, j]].reshape(-1, blocks.shape[2]),
                                  compute_uv=False)
                nz = s[s > 1e-6 * s[0]]
                keys.append((nz.size, 2 * np.log(nz).sum()))
            best = max(range(len(rest)), key=lambda i: (keys[i][0], keys[i][1], -i))
            chosen.append(rest[best])
        else:
            chosen.append(rest[int(np.argmax(values))])
    return chosen


@pytest.mark.parametrize("rows", [6, 2])
@pytest.mark.parametrize("criterion", CRITERIA)
def test_greedy_equals_its_definition(criterion, rows):
    blocks = random_blocks(11, n=15, rows=rows, p=6)
    result = greedy(Problem(blocks, criterion), 6)
    assert result.order == direct_greedy(blocks, 6, CRITERIA.index(criterion))
    assert len(result.trace) == 6


@pytest.mark.parametrize("seed", range(3))
def test_every_search_at_most_exhaustive_and_bound_at_least(seed):
    blocks = random_blocks(seed + 20, n=20, rows=6, p=18)
    problem = Problem(blocks)
    best = exhaustive_all(problem, 15)
    rng = np.random.default_rng(seed)
    for crit in CRITERIA:
        pc = problem.with_criterion(crit)
        opt = best[crit].value
        for result in (elimination(pc, 15), greedy(pc, 15), exchange(pc, 15),
                       exchange(pc, 15, rng, start="random"),
                       random_search(pc, 15, rng, 50)):
            assert result.value <= opt * (1 + 1e-12), (crit, result.search)
        if crit in ("O1", "O3", "O5"):
            bound, _, _ = relaxation_bound(pc, 15)
            assert bound >= opt * (1 - 1e-12), crit


@pytest.mark.parametrize("criterion", CRITERIA)
def test_exchange_never_worse_than_its_start(criterion):
    blocks = random_blocks(5, n=30, rows=3, p=8)
    problem = Problem(blocks, criterion)
    for seed in range(3):
        result = exchange(problem, 8, np.random.default_rng(seed), start="random")
        assert result.value >= result.info["start_value"]
        assert all(b >= a for a, b in zip(result.trace, result.trace[1:], strict=False))
        assert result.value == pytest.approx(plain_values(blocks[result.selected])[
            CRITERIA.index(criterion)], rel=1e-9)


def test_random_search_is_seeded_and_reports_best():
    blocks = random_blocks(2, n=20, rows=3, p=6)
    a = random_search(Problem(blocks, "O3"), 10, np.random.default_rng(9), 40)
    b = random_search(Problem(blocks, "O3"), 10, np.random.default_rng(9), 40)
    assert a.selected.tolist() == b.selected.tolist()
    assert a.value == max(v for v in a.info["values"] if v is not None)
    assert a.trace == sorted(a.trace)


def test_select_reports_bound_and_gap():
    blocks = random_blocks(3, n=20, rows=6, p=18)
    result = select(blocks, 15, "O1", "elimination")
    assert result.bound is not None and result.bound >= result.value
    assert 0 <= result.gap < 0.2
    assert select(blocks, 15, "O2", "elimination").bound is None


@pytest.mark.parametrize(("k", "message"), [
    (25, "larger than the pool of 20"), (2, "too small for full rank"), (0, "at least 1")])
def test_bad_k(k, message):
    with pytest.raises(ValueError, match=message):
        select(random_blocks(0, n=20, rows=6, p=18), k)


def test_bad_blocks_and_names():
    blocks = random_blocks(0, n=20, rows=6, p=18)
    bad = blocks.copy()
    bad[4, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf at pose\(s\) \[4\]"):
        select(bad, 10)
    with pytest.raises(ValueError, match="3 dimensions"):
        select(blocks[0], 3)
    with pytest.raises(ValueError, match="unknown criterion"):
        select(blocks, 10, "O6")
    with pytest.raises(ValueError, match="unknown search"):
        select(blocks, 10, "O1", "annealing")
    deficient = blocks.copy()
    deficient[:, :, 17] = 0.0
    with pytest.raises(ValueError, match="rank-deficient design"):
        select(deficient, 10)


def test_exhaustive_limit_is_flagged():
    blocks = random_blocks(1, n=12, rows=3, p=6)
    part = exhaustive_all(Problem(blocks), 6, limit=100)["O1"]
    assert part.info == {"subsets": 100, "exact": False, "initial_value": part.info[
        "initial_value"]}
    full = exhaustive(Problem(blocks), 6)
    assert full.info["exact"] and full.info["subsets"] == 924


@pytest.fixture
def blocks_file(tmp_path):
    path = tmp_path / "blocks.npy"
    np.save(path, random_blocks(4, n=20, rows=6, p=18))
    return path


def test_cli_select_json(blocks_file, capsys):
    assert main(["select", "--blocks", str(blocks_file), "-k", "15", "--criterion", "O3",
                 "--search", "exhaustive", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["selected"]) == 15 and out["selected"] == sorted(out["selected"])
    assert sorted(out["selected"] + out["removed"]) == list(range(20))
    assert out["bound"] >= out["value"] > 0 and out["seconds"] >= 0
    assert main(["select", "--blocks", str(blocks_file), "-k", "15", "--json"]) == 0
    elim = json.loads(capsys.readouterr().out)
    assert elim["removed"] == elim["order"]


@pytest.mark.parametrize("args", [
    ["-k", "30"], ["-k", "2"], ["-k", "10", "--criterion", "O9"],
    ["-k", "10", "--search", "tabu"], ["-k", "10", "--spectrum", "eigen"]])
def test_cli_select_bad_input_one_line(blocks_file, capsys, args):
    assert main(["select", "--blocks", str(blocks_file), *args]) != 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ")


def test_cli_select_bad_files(tmp_path, capsys):
    nan = tmp_path / "nan.npy"
    arr = random_blocks(0, n=20, rows=6, p=18)
    arr[3, 2, 1] = np.nan
    np.save(nan, arr)
    flat = tmp_path / "flat.npy"
    np.save(flat, np.ones((4, 5)))
    text = tmp_path / "text.npy"
    text.write_text("not numpy")
    for path, message in ((nan, "NaN"), (flat, "shape"), (text, "not a readable"),
                          (tmp_path / "missing.npy", "not found")):
        assert main(["select", "--blocks", str(path), "-k", "10"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err


def test_cli_select_from_a_data_set_and_export(tmp_path, capsys):
    from sim.dataset import write_dataset
    from sim.simulate import simulate

    write_dataset(simulate("clean", 20, 0, seed=1), tmp_path / "ds")
    exported = tmp_path / "blocks.npy"
    assert main(["select", str(tmp_path / "ds"), "-k", "15", "--export-blocks", str(exported),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    blocks = np.load(exported)
    assert blocks.shape == (20, 6, 18)
    assert out["conventions"] == {"name": "paper", "length_unit": "m", "spectrum": "gram",
                                  "row_weighting": "none", "column_scaling": "none"}
    # the exported blocks, used as given, give the same selection
    assert main(["select", "--blocks", str(exported), "-k", "15", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["selected"] == out["selected"] and again["value"] == pytest.approx(out["value"])
    assert main(["select", str(tmp_path / "ds"), "--blocks", str(exported), "-k", "15"]) == 2
    assert "not both" in capsys.readouterr().err


@pytest.mark.parametrize("spectrum", ["singular", "gram"])
def test_the_cheap_o1_screen_never_drops_a_candidate_that_beats_the_threshold(spectrum):
    """Exchange skips candidates whose tangent bound is below the value to beat: check it
    against every candidate's exact value."""
    from study.selection import Problem

    rng = np.random.default_rng(7)
    for trial in range(20):
        blocks = rng.normal(size=(60, 6, 9)) * rng.uniform(0.05, 5.0, size=9)
        problem = Problem(blocks, "O1", spectrum)
        members = np.sort(rng.choice(60, size=8, replace=False))
        info = problem.subset_info(members)
        lam, vec = problem.eig(info)
        projected = problem.projections(vec)
        leaving = members[trial % 8]
        outside = np.setdiff1d(np.arange(60), members)
        base = info - problem.info[leaving]
        exact, _ = problem.evaluate(base[None] + problem.info[outside])
        threshold = float(np.quantile(exact[np.isfinite(exact)], 0.8))
        screen = problem.could_beat(lam - projected[leaving], projected[outside], threshold)
        if screen is None:
            continue
        assert np.all(exact[~screen] <= threshold * (1 + 1e-9))
        assert (~screen).any()             # it does rule some out
    assert problem.with_criterion("O3").could_beat(lam, projected, 1.0) is None
