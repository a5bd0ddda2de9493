"""Fixes that agree with each other but not with the filter: the filter is what lags.

On the real Seneca flight the gradient-orientation fixes carry a calibrated sigma of 20-120 m
(their PSR over a window that spans the reference is low), so the innovation gate lets them
in but the NExt-PF's heavy-tailed likelihood (q = 2.57) barely moves the particles towards
them: after a strip turn five accepted fixes in a row within 2.5-15 m of the truth, each
agreeing with the previous one through VO to 1-5 m, left the estimate 60-95 m off (frames
90-94 on main 98d85af + the steady-prior reset). A chain of fixes that agree through
*measured* VO displacements is evidence no single fix gives; when the chain stands far from
the prediction, the fixes re-seed the filter as a relocalisation would.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mlauvv.framework.core.types import Measurement
from mlauvv.framework.navigation.gating import CHI2_2DOF_999, RELOCALIZE_PREFIX

CHAIN_AGREE_M = 8.0
"""Largest disagreement (m) of two consecutive fixes with the VO displacement between them.
On Seneca true consecutive fixes agree to 0.8-5.3 m; a false one and its neighbour disagree by
19-330 m, and the one false pair that agreed (0.5 m, a repeated copy of the stripes) did not
extend to a third fix."""
CHAIN_LENGTH = 3
"""Fixes in a chain (so two measured links) before it may re-seed the filter."""
CHAIN_FAR_M = 20.0
"""The chain's last two fixes must lie at least this far from the prediction and beyond two
of its sigmas (squared Mahalanobis distance 4, the prediction's covariance alone): closer, the
filter follows them by itself."""
CHAIN_WITHIN_CHI2 = CHI2_2DOF_999
"""...and within the prediction's own 99.9 % region: a chain the filter's belief rules out is
a repeated false match of overlapping frames, not a lag. On the synthetic world (synthetic:0,
frame 554) three such fixes agreed through VO 85 m from a filter held to a few metres."""
CHAIN_RESEED_SIGMA_M = 5.0
"""Sigma (m) of the re-seeded particles around the last fix, on top of the loop's init sigma:
the chain's agreement, not the fixes' wide calibrated sigma, is what is known."""


@dataclass
class FixChain:
    """Consecutive accepted windowed fixes linked by measured VO (see the module docstring)."""

    positions: list[np.ndarray] = field(default_factory=list)
    far: list[bool] = field(default_factory=list)

    def reset(self) -> None:
        self.positions, self.far = [], []

    def check(
        self,
        fix: Measurement,
        vo: Measurement | None,
        prediction: np.ndarray,
        covariance: np.ndarray,
    ) -> Measurement:
        """``fix`` (accepted by the gate or not), as a relocalisation when it completes a far
        chain; the chain is broken by a refused fix, a relocalisation, or coasted VO."""
        if not fix.valid or fix.status == "relocalised":
            self.reset()
            return fix
        measured = vo is not None and vo.valid and not vo.source.endswith(":coast")
        pos = np.asarray(fix.position, float)
        if self.positions and not (
            measured and np.linalg.norm(pos - self.positions[-1] - vo.position) <= CHAIN_AGREE_M  # type: ignore[union-attr]
        ):
            self.reset()
        r = pos - np.asarray(prediction, float)
        dist = float(np.linalg.norm(r))
        try:
            d2 = float(r @ np.linalg.solve(np.asarray(covariance, float), r))
        except np.linalg.LinAlgError:
            d2 = float("inf")
        self.positions.append(pos)
        self.far.append(dist > CHAIN_FAR_M and 4.0 < d2 <= CHAIN_WITHIN_CHI2)
        if len(self.positions) < CHAIN_LENGTH or not all(self.far[-2:]):
            return fix
        self.reset()
        return fix.with_(
            status="relocalised",
            covariance=np.eye(2) * CHAIN_RESEED_SIGMA_M**2,
            reason=f"{RELOCALIZE_PREFIX}: {CHAIN_LENGTH} fixes agree through VO, "
            f"{dist:.0f} m from the prediction",
        )
