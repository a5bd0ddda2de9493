"""``mlauvv report``: one self-contained page, checked in a real browser (Debian's chromium)."""

from __future__ import annotations

import os
import re
import shutil

import pytest

from mlauvv.cli import main
from mlauvv.framework.navigation.report import PLOTS, render_report
from mlauvv.framework.runlog.writer import read_run

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    run = d / "run.mcap"
    assert main(["fly", "synthetic:1:small:6", "--particles", "200", "--out", str(run)]) == 0
    out = d / "report.html"
    assert main(["report", str(run), "--out", str(out)]) == 0
    return run, out


def test_page_is_self_contained(report):
    text = report[1].read_text()
    # No network: nothing fetched from elsewhere (CI has none but the package registries).
    assert not re.search(r"""(src|href)\s*=\s*["'](https?:)?//""", text)
    assert "<script src" not in text and "<link" not in text
    assert text.count("<svg") >= len(PLOTS)
    assert 'id="layer-reference"' in text and "data:image/png;base64," in text
    assert 'id="table3"' in text and "nextpf (logged)" in text and "VO alone" in text
    assert "synthetic:1:small:6" in text  # the configuration names the flight


def test_without_the_flight_the_page_says_there_is_no_reference(report):
    run = read_run(report[0])
    text = render_report(run, reference=None, note="")
    assert "no reference image" in text and 'id="layer-reference"' not in text


@pytest.fixture(scope="module")
def browser():
    # CI sets MLAUVV_REQUIRE_BROWSER: there a missing browser fails instead of skipping.
    required = bool(os.environ.get("MLAUVV_REQUIRE_BROWSER"))
    if not shutil.which(CHROMIUM):
        if required:
            pytest.fail(f"chromium not found at {CHROMIUM} but MLAUVV_REQUIRE_BROWSER is set")
        pytest.skip("chromium is not installed (apt-get install chromium; .ci/run installs it)")
    if required:
        from playwright import sync_api
    else:
        sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def _open(browser, path):
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    errors = []
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    page.on("console", lambda m: errors.append(f"console {m.text}") if m.type == "error" else None)
    page.on(
        "request",
        lambda r: (
            errors.append(f"request {r.url}") if not r.url.startswith(("file:", "data:")) else None
        ),
    )
    page.goto(path.as_uri())
    page.wait_for_load_state("load")
    return page, errors


def test_report_renders_every_plot_without_script_errors(browser, report):
    page, errors = _open(browser, report[1])
    assert errors == []
    assert page.evaluate("document.body.dataset.plots") == str(len(PLOTS))
    for name in PLOTS:
        box = page.locator(f'figure[data-plot="{name}"] svg').bounding_box()
        assert box is not None and box["width"] > 200 and box["height"] > 50, name
    # The trajectory's layers are drawn and the check boxes hide them.
    est = page.locator("#layer-estimate")
    assert est.count() == 1 and est.is_visible()
    page.locator('.layers input[value="estimate"]').uncheck()
    assert not est.is_visible()
    assert page.locator("#table3 tr").count() >= 4
    page.close()


def test_a_missing_plot_is_a_page_error(browser, report, tmp_path):
    text = report[1].read_text()
    broken = tmp_path / "broken.html"
    broken.write_text(re.sub(r'<figure data-plot="error">.*?</figure>', "", text, flags=re.S))
    page, errors = _open(browser, broken)
    assert any("plot missing: error" in e for e in errors)
    page.close()
