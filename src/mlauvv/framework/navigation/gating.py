"""What the filter is allowed to believe: the innovation gate and relocalisation fixes.

Shared by the navigator and by replay (``flyrun.refuse_measurements``), so that both make the
same calls on the fuser and the same seed reproduces the same estimates.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mlauvv.framework.core.types import Measurement

GATE_PREFIX = "gated: innovation"
"""Start of the human-readable reason of an innovation-gated fix (control uses ``status``)."""
RELOCALIZE_PREFIX = "relocalisation"
CHI2_2DOF_999 = 13.8155
"""The 99.9 % point of the chi-square distribution with 2 degrees of freedom."""


def innovation_gate(
    fix: Measurement, mean: np.ndarray, covariance: np.ndarray, chi2: float | None
) -> Measurement:
    """``fix`` marked invalid when its squared Mahalanobis distance to the prediction
    (``mean``, ``covariance`` of the belief, plus the fix's own covariance) exceeds ``chi2``.

    The position is kept, so that a replay with another filter can re-gate it (:func:`ungate`).
    False matches of template matching land tens of metres away with a confident peak; this is
    the usual innovation gate of navigation filters, which the papers' NExt-PF leaves to its
    heavy-tailed likelihood alone (``chi2=None`` reproduces that).
    """
    if chi2 is None or not fix.valid or fix.covariance is None:
        return fix
    if fix.status == "relocalised":
        return fix
    r = fix.position - np.asarray(mean, float)
    try:
        d2 = float(r @ np.linalg.solve(np.asarray(covariance, float) + fix.covariance, r))
    except np.linalg.LinAlgError:
        return fix
    if d2 <= chi2:
        return fix
    return fix.with_(
        valid=False,
        status="gated",
        reason=f"{GATE_PREFIX} d2 {d2:.1f} > {chi2:g}",
        extras={**fix.extras, "gate_d2": d2},
    )


def fuse_fix(fuser: Any, fix: Measurement, rng: np.random.Generator, init_sigma_m: float) -> str:
    """``fuser.update(fix)``, except that a relocalisation fix re-seeds the fuser around itself
    (the filter was lost; its belief is worth nothing). Replay calls this too."""
    if fix.status == "relocalised":
        cov = np.eye(2) * init_sigma_m**2
        if fix.covariance is not None:
            cov = cov + fix.covariance
        fuser.initialize(fix.position, cov, rng=rng)
        return "relocalised"
    return fuser.update(fix)


def ungate(fix: Measurement) -> Measurement:
    """The fix as it was before :func:`innovation_gate` rejected it (others unchanged)."""
    if fix.status != "gated":
        return fix
    return fix.with_(valid=True, status="ok", reason="")


AMBIGUOUS_PREFIX = "ambiguous"
"""Start of the reason of a fix refused because its peak barely beats the next one."""


def relative_margin(fix: Measurement) -> float:
    """How far the fix's peak stands above the best peak outside its neighbourhood, as a share
    of the peak: ``margin / score`` (1 - second/first; NaN when the matcher reports no margin
    or its score is not a positive similarity).

    It measures repetitive texture directly: on a field of the same stripes every field
    matches, and the second peak is nearly as high as the first. Unlike the PSR it does not
    depend on the sidelobe statistics of the dataset (true whole-reference fixes on Seneca
    have PSR 3-8, on NAIP 5-7) and needs no threshold per dataset.
    """
    score, margin = fix.extras.get("score"), fix.extras.get("margin")
    try:
        score, margin = float(score), float(margin)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return float("nan")
    if not (np.isfinite(score) and np.isfinite(margin) and score > 0):
        return float("nan")
    return margin / score


def ambiguity_gate(fix: Measurement, min_relative_margin: float) -> Measurement:
    """``fix`` refused when its :func:`relative_margin` is below ``min_relative_margin``
    (a fix without a margin passes)."""
    if not fix.valid or min_relative_margin <= 0:
        return fix
    rel = relative_margin(fix)
    if not np.isfinite(rel) or rel >= min_relative_margin:
        return fix
    return fix.with_(
        valid=False,
        reason=f"{AMBIGUOUS_PREFIX}: the second peak is within {100 * rel:.1f} % of the first "
        f"(< {100 * min_relative_margin:g} %)",
    )


def accept_fix(
    fix: Measurement, lost: str | None, *, min_confidence: float, min_margin: float
) -> Measurement:
    """A pipeline's fix after the confidence and ambiguity gates; while ``lost`` (the reason
    the window gave way to a whole-reference search) a valid one is marked relocalised."""
    if fix.valid and np.isfinite(fix.confidence) and fix.confidence < min_confidence:
        return fix.with_(
            valid=False,
            reason=f"gated: confidence {fix.confidence:.3g} < {min_confidence:.3g}",
        )
    fix = ambiguity_gate(fix, min_margin)
    if lost is not None and fix.valid:
        return fix.with_(
            status="relocalised",
            reason=f"{RELOCALIZE_PREFIX}: whole-reference search ({lost})",
        )
    return fix
