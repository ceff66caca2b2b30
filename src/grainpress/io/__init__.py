"""Run directories and their files: HDF5 series and snapshots, exact checkpoints, VTK
for ParaView, CSV, text packings and LAMMPS dumps.

The layout of one run directory (see :mod:`grainpress.io.rundir`)::

    RUN_DIR/
      scenario.json      normalized scenario (every default filled in)
      scenario.toml      copy of the input file, when the run started from one
      metadata.json      version, seed, host, threads, numba, times, status
      series.h5          time series (closed between appends: readable while the run goes on
                         and after a kill, best with load_series)
      series.csv         the same series as CSV, written at the end
      summary.json       engine.summary() of the finished run
      snapshots/         snap_<step>.h5, one file per snapshot (engine.py layout)
      vtk/               <family>_<step>.vtu + <family>.pvd time indexes for ParaView
      checkpoints/       ckpt_<step>.h5, the last K exact checkpoints
      report.md          metadata and summary tables with the PNG figures
"""

from .rundir import Run, RunDir, load_run  # noqa: F401
from .series import load_series  # noqa: F401
