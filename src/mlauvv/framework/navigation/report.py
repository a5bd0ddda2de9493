"""``mlauvv report``: one self-contained HTML page about a run (no network needed to view it).

The page holds, as inline SVG drawn by matplotlib (the reference crop as a base64 PNG inside
it), the trajectory over the reference image, the position error against the frame, the
pipeline the selector chose and the validity of the measurements over time; then the papers'
Table 3 for the run and its configuration (the run metadata). A small inline script lets the
reader switch the trajectory's layers on and off; it checks that every plot is there and
marks the page ``data-plots`` with their count.
"""

from __future__ import annotations

import html
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.framework.core.types import ReferenceMap
from mlauvv.framework.navigation.fly import navigation_table
from mlauvv.framework.navigation.gating import ungate
from mlauvv.framework.navigation.replay import flight_log, refuse_run
from mlauvv.framework.runlog.geo import time_origin_ns
from mlauvv.framework.runlog.reader import RunData

PLOTS = ("trajectory", "error", "pipeline", "validity")
LAYERS = {"truth": ("ground truth", "k"), "vo": ("VO alone", "tab:orange"),
          "fix": ("CV fixes", "tab:green"), "estimate": ("fused estimate", "tab:blue")}  # fmt: skip


def reference_of(run: RunData, flight: str | None = None) -> tuple[ReferenceMap | None, str]:
    """The reference map to draw under the run: from ``flight`` or the run's ``flight_source``."""
    from mlauvv.datasets.flightsource import parse_flight_source
    from mlauvv.errors import MlauvvError

    src = flight or run.metadata.get("flight_source")
    if not src:
        return None, "the run does not say which flight it flew (pass --flight)"
    try:
        fl = parse_flight_source(str(src)).open()
    except MlauvvError as exc:
        return None, f"reference of {src} not available: {exc}"
    if fl.reference is None:
        return None, f"flight {src} has no reference map"
    return fl.reference, f"reference of {src}"


def _svg(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight")
    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg") :]


def _figures(run: RunData, a: dict[str, np.ndarray], ref: ReferenceMap | None) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams["svg.fonttype"] = "none"  # text stays text: small and searchable
    out = {}
    fig, ax = plt.subplots(figsize=(8, 7))
    pts = np.vstack([a[k] for k in ("truth", "estimate")])
    pts = pts[np.isfinite(pts).all(axis=1)]
    if ref is not None and len(pts):
        _draw_reference(ax, ref, pts)
    for k, (label, colour) in LAYERS.items():
        style = "." if k == "fix" else "-"
        (line,) = ax.plot(*a[k].T, style, color=colour, lw=2 if k == "truth" else 1.3, ms=3,
                          label=label)  # fmt: skip
        line.set_gid(f"layer-{k}")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("easting (m)")
    ax.set_ylabel("northing (m)")
    ax.legend(loc="best", fontsize=8)
    ax.ticklabel_format(useOffset=False, style="plain")
    out["trajectory"] = _svg(fig)

    t = np.asarray(run.frames)
    fig, ax = plt.subplots(figsize=(9, 3.6))
    for k in ("vo", "fix", "estimate"):
        label, colour = LAYERS[k]
        err = np.linalg.norm(a[k] - a["truth"], axis=1)
        ax.plot(t, err, ".-" if k == "fix" else "-", color=colour, ms=2, lw=1, label=label)
    ax.plot(t, 2 * a["sigma"], ":", color="tab:blue", lw=1, label="fused 2-sigma")
    ax.set_xlabel("frame")
    ax.set_ylabel("position error (m)")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=4)
    out["error"] = _svg(fig)

    names = sorted(set(c.pipeline for c in run.choices))
    fig, ax = plt.subplots(figsize=(9, 0.9 + 0.32 * len(names)))
    idx = [names.index(c.pipeline) for c in run.choices]
    ax.plot(t, idx, "|", color="tab:purple", ms=10)
    ax.set_yticks(range(len(names)), names, fontsize=8)
    ax.set_ylim(-0.6, len(names) - 0.4)
    ax.set_xlabel("frame")
    ax.set_title("pipeline chosen per frame", fontsize=9)
    out["pipeline"] = _svg(fig)

    rows = {
        "CV fix (pipeline)": [bool(ungate(f).valid) for f in run.fixes],
        "CV fix (fused)": [bool(f.valid) for f in run.fixes],
        "VO": [bool(v is not None and v.valid) for v in run.vo],
    }
    fig, ax = plt.subplots(figsize=(9, 1.7))
    for j, flags in enumerate(rows.values()):
        ok = np.asarray(flags, bool)
        ax.plot(t[ok], np.full(ok.sum(), j), "|", color="tab:green", ms=9)
        ax.plot(t[~ok], np.full((~ok).sum(), j), "|", color="tab:red", ms=9)
    ax.set_yticks(range(len(rows)), list(rows), fontsize=8)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_xlabel("frame (green: valid, red: invalid)")
    out["validity"] = _svg(fig)
    return out


def _draw_reference(ax, ref: ReferenceMap, pts: np.ndarray, max_side: int = 900) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = max(30.0, 0.15 * float(np.max(hi - lo)))
    cols, rows = ref.map_to_pixel(np.array([lo[0] - pad, hi[0] + pad]),
                                    np.array([hi[1] + pad, lo[1] - pad]))  # fmt: skip
    h, w = ref.image.shape[:2]
    c0, c1 = (int(np.clip(v, 0, w)) for v in (np.floor(cols.min()), np.ceil(cols.max())))
    r0, r1 = (int(np.clip(v, 0, h)) for v in (np.floor(rows.min()), np.ceil(rows.max())))
    if c1 - c0 < 2 or r1 - r0 < 2:
        return
    crop = ref.image[r0:r1, c0:c1]
    step = max(1, math.ceil(max(crop.shape[:2]) / max_side))
    crop = crop[::step, ::step]
    if crop.ndim == 3:
        crop = crop[:, :, ::-1]  # BGR -> RGB
    x0, y0 = ref.pixel_to_map(np.array([c0 - 0.5]), np.array([r0 - 0.5]))
    x1, y1 = ref.pixel_to_map(np.array([c1 - 0.5]), np.array([r1 - 0.5]))
    img = ax.imshow(crop, extent=(x0[0], x1[0], y1[0], y0[0]), cmap="gray", alpha=0.85,
                    interpolation="nearest")  # fmt: skip
    img.set_gid("layer-reference")


def _table3(run: RunData) -> list[tuple[str, Any]]:
    log = flight_log(run)
    extra = {f"{run.fuser_name} (logged)": run.estimate}
    if (
        run.fuser_name == "nextpf"
        and float(run.fuser_params.get("q", 1.0)) != 1.0
        and run.start is not None
    ):
        extra = {"nextpf q=1 (re-fused)": refuse_run(run, params={"q": 1.0}), **extra}
    return [(r.method, r.stats) for r in navigation_table(log, extra)]


_STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1100px;color:#222}
h1{font-size:1.4em} h2{font-size:1.1em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse} td,th{padding:.2em .7em;border-bottom:1px solid #ddd;text-align:right}
td:first-child,th:first-child{text-align:left} figure{margin:.5em 0} figure svg{max-width:100%;height:auto}
pre{background:#f6f6f6;padding:.8em;overflow:auto;font-size:.8em} .layers label{margin-right:1em}
.note{color:#666;font-size:.9em}
"""

_SCRIPT = """
(function () {
  var want = %s, found = 0;
  want.forEach(function (name) {
    var svg = document.querySelector('figure[data-plot="' + name + '"] svg');
    if (!svg) { throw new Error('plot missing: ' + name); }
    var box = svg.getBoundingClientRect();
    if (!(box.width > 0 && box.height > 0)) { throw new Error('plot empty: ' + name); }
    found += 1;
  });
  document.querySelectorAll('.layers input').forEach(function (box) {
    box.addEventListener('change', function () {
      var g = document.getElementById('layer-' + box.value);
      if (g) { g.style.display = box.checked ? '' : 'none'; }
    });
  });
  document.body.dataset.plots = String(found);
})();
"""


def render_report(run: RunData, *, reference: ReferenceMap | None = None, note: str = "") -> str:
    """The HTML text of the report of ``run`` (``reference`` drawn under the trajectory)."""
    a = flight_log(run).arrays()
    figs = _figures(run, a, reference)
    e = html.escape
    fl = run.metadata.get("flight") or {}
    origin = time_origin_ns(fl)
    when = "time of flight unknown (synthetic or undated): times from 0 s"
    if origin is not None:
        from datetime import UTC, datetime

        when = datetime.fromtimestamp(origin / 1e9, UTC).strftime("flown %Y-%m-%d %H:%M:%S UTC")
    rows = "".join(
        f"<tr><td>{e(name)}</td>" + "".join(
            f"<td>{'-' if math.isnan(v) else f'{v:.2f}'}</td>" for v in (s.mean, s.median, s.max, s.rmse)
        ) + f"<td>{s.count}</td></tr>"
        for name, s in _table3(run)
    )  # fmt: skip
    reasons: dict[str, int] = {}
    for f in run.fixes:
        if not f.valid:
            key = f.reason.split(":")[0] or "invalid"
            reasons[key] = reasons.get(key, 0) + 1
    why = ", ".join(f"{k} ({v})" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))
    layers = "".join(
        f'<label><input type="checkbox" value="{k}" checked> {e(lab)}</label>'
        for k, (lab, _) in {**LAYERS, "reference": ("reference", "")}.items()
    )
    config = json.dumps(run.metadata, indent=2, sort_keys=True, allow_nan=False, default=str)
    body = f"""<h1>mlauvv run {e(run.path.name)}</h1>
<p>flight <b>{e(str(fl.get("name", "?")))}</b>, {len(run)} frames{" (truncated log)" if run.truncated else ""},
CRS {e(str(fl.get("crs")))}; {e(when)}; fuser {e(run.fuser_name)} seed {run.seed}.</p>
<h2>Trajectory</h2>
<p class="layers">{layers}</p>
<figure data-plot="trajectory">{figs["trajectory"]}</figure>
<p class="note">{e(note or ("reference image under the track" if reference is not None else "no reference image"))}</p>
<h2>Position error against frame</h2>
<figure data-plot="error">{figs["error"]}</figure>
<h2>Chosen pipeline and measurement validity</h2>
<figure data-plot="pipeline">{figs["pipeline"]}</figure>
<figure data-plot="validity">{figs["validity"]}</figure>
<p class="note">frames without a fused CV fix: {len(run) - sum(f.valid for f in run.fixes)}{": " + e(why) if why else ""}</p>
<h2>Table 3: position error (m)</h2>
<table id="table3"><tr><th>estimator</th><th>mean</th><th>median</th><th>max</th><th>RMSE</th><th>frames</th></tr>{rows}</table>
<h2>Configuration</h2>
<pre id="config">{e(config)}</pre>"""
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>mlauvv run {e(run.path.name)}</title><style>{_STYLE}</style></head>"
        f"<body>{body}<script>{_SCRIPT % json.dumps(list(PLOTS))}</script></body></html>\n"
    )


def write_report(run: RunData, out: str | Path, *, flight: str | None = None) -> tuple[Path, str]:
    """Write the report of ``run`` to ``out``; returns the path and what was drawn under it."""
    ref, note = reference_of(run, flight)
    p = Path(out)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(render_report(run, reference=ref, note=note), encoding="utf-8")
    return p, note
