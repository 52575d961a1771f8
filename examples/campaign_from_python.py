"""A campaign from Python: the same table a campaign file holds, checked, flown into a folder and summarised
(success with its Wilson 95 % interval per controller), as `quadftc campaign` does.

    python examples/campaign_from_python.py       # 64 runs of 10 s under ANFTSMC and SE(3)
"""

import tempfile

from quadftc_jax import campaign
from quadftc_jax.campaign import spec as cspec


def main(runs: int = 64, horizon: float = 10.0, out: str | None = None, controllers=("anftsmc", "se3")) -> dict:
    """The campaign's summary.json as a dict (``out``: its folder; default a temporary one)."""
    table = {
        "campaign": {"name": "from_python", "scenario": "nofault", "runs": runs, "seed": 7,
                     "controllers": list(controllers)},
        "sim": {"horizon": horizon, "log_every": 10},
        "ppf": {"mu0": "auto"},
        "vary": {"noise": {"dist": "loguniform", "low": 0.01, "high": 0.3},
                 "fault": [{"channel": {"dist": "choice", "values": ["x", "z", "phi"]},
                            "severity": {"dist": "uniform", "low": 0.0, "high": 0.6},
                            "t0": {"dist": "uniform", "low": 0.2 * horizon, "high": 0.6 * horizon}}]},
    }
    spec = cspec.from_dict(table)  # refuses a bad table naming the field, as the command does
    folder = out or tempfile.mkdtemp(prefix="quadftc_campaign_")
    summary = campaign.run(spec, folder, progress=False)
    for name, c in summary["controllers"].items():
        s = c["success"]
        lo, hi = s["wilson95"]
        print(f"{name}: success {100 * s['rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] of {s['n']} runs")
    print(f"runs.csv, summary.json and the plots are in {folder}")
    return summary


if __name__ == "__main__":
    main()
