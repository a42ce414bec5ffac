"""The numbers of the report's diagnostic sections (the tables of ``python -m sweeps.diagnostics``).

Pure functions, tables in, tables out; the sections' words are
the templates' (``reports/templates/diagnostics.md.j2``).
"""

from __future__ import annotations

import pandas as pd

from uavdc.algorithms import order_algorithms

from . import aggregate as agg
from .load import Inputs

__all__ = ["codebook_data", "alo_beams_data", "diagnostics_data"]


def codebook_data(diag: pd.DataFrame | None, default_m: int | None, source: str,
                  **bootstrap) -> dict | None:
    """``diag_codebook``: the variants in the order the diagnostic wrote them, the M shown
    (``default_m``, the default scenario's, if the table has it, else its first), the metrics
    per variant at that M, and with several M the SDC per M and variant (``by_m``: a
    :func:`reports.aggregate.seed_summary` table; ``sdc_scale``: the SI scale of the table's
    SDC values). None without the table."""
    if diag is None:
        return None
    order = list(dict.fromkeys(diag["variant"]))
    if default_m is None or not (diag["M"] == default_m).any():
        default_m = int(diag["M"].iloc[0])
    main = diag[diag["M"] == default_m]
    by_m = None
    if diag["M"].nunique() > 1:
        by_m = [(int(m), agg.seed_summary(grp, ["variant"], "sdc", **bootstrap))
                for m, grp in diag.groupby("M", sort=True)]
    return {"source": source, "order": order, "M": default_m,
            "summary": agg.metrics_summary(main, "variant", **bootstrap), "by_m": by_m,
            "sdc_scale": agg.si_scale(diag["sdc"], "bit")}


def alo_beams_data(diag: pd.DataFrame | None, source: str, **bootstrap) -> dict | None:
    """``diag_alo_beams``: the variants in the diagnostic's order (the first: acting as
    trained), the seeds, the chance of a beam hit, the metrics per algorithm and variant
    (``summaries``: algorithm -> :func:`reports.aggregate.metrics_summary` by variant) and the
    own-pick rows (``own``). None without the table."""
    if diag is None:
        return None
    order = list(dict.fromkeys(diag["variant"]))
    own = diag[diag["variant"] == order[0]]  # acting as trained: the policy's own beam picks
    return {"source": source, "order": order, "own": own,
            "chance": float(own["chance"].iloc[0]),
            "seeds": sorted(int(s) for s in own["seed"].unique()),
            "summaries": {alg: agg.metrics_summary(diag[diag["algorithm"] == alg], "variant",
                                                   **bootstrap)
                          for alg in order_algorithms(diag["algorithm"])}}


def diagnostics_data(inputs: Inputs, **bootstrap) -> dict[str, dict | None]:
    """Both diagnostic sections' numbers from the report's inputs."""
    training = inputs.get("fig_training")  # its M is the default scenario's
    default_m = int(training["M"].iloc[0]) if training is not None and "M" in training else None
    return {"codebook": codebook_data(inputs.get("diag_codebook"), default_m,
                                      inputs.path("diag_codebook"), **bootstrap),
            "alo_beams": alo_beams_data(inputs.get("diag_alo_beams"),
                                        inputs.path("diag_alo_beams"), **bootstrap)}
