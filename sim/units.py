"""Unit factors, named by what they convert (the platform works in mm, serial robots in m)."""

#: Metres per millimetre: a length in mm times this is in m.
M_PER_MM = 1e-3
#: Millimetres per metre: a length in m times this is in mm.
MM_PER_M = 1000.0
