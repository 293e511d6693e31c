"""One BLAS thread per process by default, set by the library; the variable overrides it."""

import json
import os
import subprocess
import sys

import pytest

from sim.threads import ENVIRONMENT_VARIABLE, blas_threads

PROBE = ("import json, numpy as np; from threadpoolctl import threadpool_info;"
         "from study.selection import Problem;"
         "Problem(np.random.default_rng(0).normal(size=(6, 6, 4)));"
         "print(json.dumps(sorted({i['num_threads'] for i in threadpool_info()"
         " if i['user_api'] == 'blas'})))")


def _blas_threads_after_a_search(value: str | None) -> list[int]:
    env = {k: v for k, v in os.environ.items() if k not in (ENVIRONMENT_VARIABLE,
                                                             "OPENBLAS_NUM_THREADS",
                                                             "OMP_NUM_THREADS")}
    if value is not None:
        env[ENVIRONMENT_VARIABLE] = value
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout)


def test_a_search_limits_blas_to_one_thread_without_any_environment_variable():
    assert _blas_threads_after_a_search(None) == [1]


def test_the_variable_sets_the_count_or_leaves_blas_alone():
    assert _blas_threads_after_a_search("2") == [2]
    untouched = _blas_threads_after_a_search("none")
    assert (untouched and untouched != [1]) or os.cpu_count() == 1


@pytest.mark.parametrize("bad", ["zero", "0", "-3"])
def test_a_bad_value_is_a_one_line_error(monkeypatch, bad):
    monkeypatch.setenv(ENVIRONMENT_VARIABLE, bad)
    with pytest.raises(ValueError, match=ENVIRONMENT_VARIABLE):
        blas_threads()
