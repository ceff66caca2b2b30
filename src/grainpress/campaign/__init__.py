"""Parameter sweeps ("campaigns") executed on Dask distributed: see :mod:`.sweep`."""

from .sweep import Campaign, load_campaign, plan_runs, sweep  # noqa: F401
