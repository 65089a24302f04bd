"""``armsim reproduce`` and the figures: every experiment's files exist, and the report's tables are the logs'."""

import json

import numpy as np
import pytest
from PIL import Image

from armsim.sim.builtin import experiments
from armsim.sim.output import load_log, load_summary
from armsim.sim.reproduce import CIRCLE_DYNAMIC_TIMES, THREE_RING_TIMES, reproduce, run_slug

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    report = reproduce(out, mode="kinematic", workers=2, videos="none", progress=False)
    return out, report


def _run_dir(out, spec):
    return out / "runs" / run_slug(spec.scenario, spec.options)


def _is_real_picture(path) -> None:
    assert path.is_file() and path.stat().st_size > 5000, path
    image = np.asarray(Image.open(path).convert("RGB"), dtype=float)
    assert image.shape[0] > 200 and image.shape[1] > 300
    assert image.std() > 5, f"{path} is uniform"


def test_every_run_has_its_log_summary_and_figures(reproduced):
    out, report = reproduced
    table = experiments("kinematic")
    specs = {run_slug(s.scenario, s.options) for runs in table.values() for s in runs}
    assert set(report["runs"]) == specs
    for slug in specs:
        folder = out / "runs" / slug
        assert (folder / "log.npz").is_file() and (folder / "summary.json").is_file()
        for name in ("tip_path", "tracking_error", "min_distance", "joints", "drift"):
            _is_real_picture(folder / f"{name}.png")


def test_experiment_figures_and_reports_exist(reproduced):
    out, report = reproduced
    assert len(report["figures"]) == 3 + 2 + 2  # avoidance x3, drift x2, network vs pinv x2
    for path in report["figures"].values():
        _is_real_picture(out / path)
    markdown = (out / "report.md").read_text()
    page = (out / "report.html").read_text()
    assert markdown.startswith("# Reproduction") and "| t [s] |" in markdown
    # Self-contained: every figure embedded, nothing fetched from elsewhere.
    assert page.count("src='data:image/png;base64,") == len(report["figures"])
    assert "src='http" not in page and "<table>" in page
    assert json.loads((out / "report.json").read_text())["runs"].keys() == report["runs"].keys()


@pytest.mark.parametrize(("key", "scenario", "times"), [("circle_dynamic", "circle-dynamic", CIRCLE_DYNAMIC_TIMES),
                                                          ("three_ring", "three-ring", THREE_RING_TIMES)])
def test_paper_table_agrees_with_the_logs(reproduced, key, scenario, times):
    out, report = reproduced
    markdown = (out / "report.md").read_text()
    specs = {s.label: s for s in experiments("kinematic")["avoidance"]}
    for label in ("with avoidance", "without avoidance"):
        log = load_log(_run_dir(out, specs[f"{scenario} {label}"]))
        rows = report[key][label]
        assert [row["t"] for row in rows] == pytest.approx(list(times))
        for row in rows:
            k = int(round(row["t"] / 1e-3))
            assert log["t"][k] == pytest.approx(row["t"])
            assert (row["x"], row["y"]) == pytest.approx(tuple(log["nearest_point"][k]), abs=1e-12)
            assert row["distance"] == pytest.approx(log["min_distance"][k], abs=1e-12)
            assert f"{row['distance']:.4f}" in markdown
        if label == "with avoidance":
            assert min(row["distance"] for row in rows) >= 0.098
    # Without avoidance the arm passes through the paper's point obstacle, well inside d.
    without = load_summary(_run_dir(out, specs[f"{scenario} without avoidance"]))
    assert without["min_distance"] < 0.08
    if scenario == "circle-dynamic":
        assert without["min_distance"] < 5e-3  # the paper's near-collision


def test_drift_table_is_the_summaries(reproduced):
    out, report = reproduced
    table = experiments("kinematic")
    for experiment in ("rmp-vs-man", "three-ring-rmp"):
        for spec in table[experiment]:
            summary = load_summary(_run_dir(out, spec))
            assert report["drift"][spec.label] == summary["drift_at_periods"]
            drifts = [p["drift"] for p in summary["drift_at_periods"]]
            assert len(drifts) == 2
            if spec.options.objective == "bicriteria":
                assert max(drifts) < 0.01
            else:
                assert min(drifts) > 0.1


def test_report_sets_the_papers_table_2_beside_ours_for_both_networks(reproduced):
    from armsim.sim.reproduce import PAPER_TABLE_2

    _, report = reproduced
    for network in ("default network", "paper's network"):
        for label, paper_rows in PAPER_TABLE_2.items():
            table = report["paper_table_2"][network][label]
            assert [r["t"] for r in table["rows"]] == [t for t, _, _ in paper_rows]
            for row, (_t, point, distance) in zip(table["rows"], paper_rows, strict=True):
                assert row["paper_point"] == list(point) and row["paper_distance"] == distance
                assert row["point_deviation"] == pytest.approx(np.hypot(*np.subtract(row["point"], point)))
            assert table["max_point_deviation"] == max(r["point_deviation"] for r in table["rows"])
            # The reproduction: within a few millimetres of the paper, row by row.
            assert table["max_point_deviation"] < 0.005 and table["max_distance_deviation"] < 0.005


def test_report_says_where_the_default_controller_differs_from_the_papers(reproduced):
    out, report = reproduced
    rows = {row["label"]: row for row in report["controllers"]}
    assert len(rows) == 8
    for label, row in rows.items():
        assert row["joint_limit_violations"] == 0 and row["min_distance"] >= 0.098, label
    markdown = (out / "report.md").read_text()
    assert "Where the default (reactive) controller differs from the paper's" in markdown
    assert "against the paper's Table 2" in markdown
