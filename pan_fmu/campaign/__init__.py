"""Monte Carlo fault campaigns over allocators, run on Dask (``pan-fmu campaign``).

A campaign draws fault cases from a distribution (:mod:`~pan_fmu.campaign.config`,
:mod:`~pan_fmu.campaign.sampling`), runs each case with every allocator on a Dask cluster
(:mod:`~pan_fmu.campaign.engine`, :mod:`~pan_fmu.campaign.task`,
:mod:`~pan_fmu.campaign.runners`), records each run as it finishes in ``summary.csv``
(:mod:`~pan_fmu.campaign.store`), and reports the distributions and the worst cases
(:mod:`~pan_fmu.campaign.report`). :func:`~pan_fmu.campaign.driver.run` does all of it.
"""

from pan_fmu.campaign.command import configure_campaign, run_campaign
from pan_fmu.campaign.config import CampaignConfig, default_config, load_config, parse_config

__all__ = ["CampaignConfig", "configure_campaign", "default_config", "load_config",
           "parse_config", "run_campaign"]
