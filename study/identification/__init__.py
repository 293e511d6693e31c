"""Identification: what a set of poses can tell about the parameters.

- :mod:`~study.identification.jacobian`: per-pose identification Jacobian blocks;
- :mod:`~study.identification.identifiability`: the identifiable base set (pivoted QR);
- :mod:`~study.identification.indices`: observability indices O1..O5;
- :mod:`~study.identification.conventions`: units, spectrum and scaling behind every index;
- :mod:`~study.identification.dataset_blocks`: blocks of a data set's pool at nominal.
"""
