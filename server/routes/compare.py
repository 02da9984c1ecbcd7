"""``/api/compare``: two stored models side by side, mode by mode (issue 14)."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, Query

import observer

from ..schemas import errors
from ..schemas_compare import CompareResult
from ..services.compare import COMPARE_POINTS, compare_models
from ..services.models import MAX_RESPONSE_POINTS
from ._deps import HubDep

router = APIRouter(prefix="/api", tags=["compare"])


@router.get("/compare", summary="Compare two models", responses=errors(404, 422))
async def compare(
    hub: HubDep,
    a: str = Query(description="Id of model A."),
    b: str = Query(description="Id of model B (may be A itself)."),
    n: int = Query(
        COMPARE_POINTS,
        description=f"Frequencies of the shared log grid, 2 to {MAX_RESPONSE_POINTS}.",
        json_schema_extra={"minimum": 2, "maximum": MAX_RESPONSE_POINTS},
    ),
    max_cost: float = Query(
        observer.DEFAULT_MAX_MATCH_COST,
        description="Gate of the mode matching: a couple whose relative frequency "
        "difference + 1 - MAC is above it is left unmatched.",
        json_schema_extra={"exclusiveMinimum": 0},
    ),
) -> CompareResult:
    """Match the two models' modes one to one and answer both models' figures.

    The Hungarian assignment on relative frequency difference + (1 - MAC of the output
    shapes), gated by ``max_cost``; each model's Hankel singular values (Fig. 4), its Bode
    matrix on the channels both share (Fig. 3) and its input-to-modal-state responses on
    the shared inputs (Fig. 6), on one frequency grid. 404 for an unknown id; 422 when the
    models share no input or no output (the sentence lists both models' channels); other
    differences (channels, rates, orders) are listed in ``differences``.
    """
    ma, mb = hub.models.get(a), hub.models.get(b)
    # two modal forms and four frequency responses: off the event loop
    out = await asyncio.to_thread(compare_models, ma, mb, n=n, max_cost=max_cost)
    return CompareResult(**out)
