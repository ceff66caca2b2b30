"""Bonded porous specimens with macro-voids and their oedometric compression (the bonded
study): specimen generation (:mod:`.specimen`) and the ``bonded`` scenario kind with its
engine (:mod:`.scenario`).  The bond laws are in :mod:`grainpress.dem.bonds`."""
