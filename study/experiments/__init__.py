"""Experiments: the paper's protocol, Monte-Carlo trials, their runner and statistics.

- :mod:`~study.experiments.protocol`: the paper's study (cases A and B) on one robot;
- :mod:`~study.experiments.population`: the paper's protocol over a population of robots;
- :mod:`~study.experiments.trials`: one Monte-Carlo trial and its selection rules;
- :mod:`~study.experiments.runner`: trials in processes or on Dask;
- :mod:`~study.experiments.montecarlo`: a resumable study folder of trials;
- :mod:`~study.experiments.statistics`: paired tests, Holm, bootstrap intervals;
- :mod:`~study.experiments.zscores`: calibration of the reported standard deviations.
"""
