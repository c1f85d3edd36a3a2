"""Flight campaigns: thousands of seeded random flights, a results table and a report.

Top layer: uses the scenarios, the simulator and the world. ``spec`` reads the campaign
TOML, ``generate`` draws flights as scenario files, ``execute`` flies them on a process
pool or Dask, ``results`` keeps the table and its summary, ``report`` writes markdown with
figures and ``fuzz`` runs the filter's property test at scale.
"""

from safefly.campaign.generate import Flight, generate_flight
from safefly.campaign.spec import CampaignSpec, load_spec, parse_spec

__all__ = ["CampaignSpec", "Flight", "generate_flight", "load_spec", "parse_spec"]
