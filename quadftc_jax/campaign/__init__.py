"""Monte-Carlo fault campaigns: distributions (spec), seeded sampling, chunked execution on local
devices or Ray, resumable result files, summary statistics and plots."""

from .run import run
from .spec import CampaignSpec, Dist, from_dict, load

__all__ = ["CampaignSpec", "Dist", "from_dict", "load", "run"]
