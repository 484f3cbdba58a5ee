"""Fast tests for bookrl.analysis (stats, figures, log loading) and the report CLI."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bookrl.analysis import figures, keyframes, paper, scalar_logs
from bookrl.analysis.stats import (
    mcnemar_exact,
    paired_table,
    seed_aggregate,
    wilson_interval,
)

REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ stats


def test_mcnemar_p_is_the_exact_two_sided_binomial_tail_and_symmetric():
    """The paper's discordant pairs (2 vs 13): p = 2 P(X <= 2), X ~ Bin(15, 1/2); the paper's
    p = 0.0074 for its hardware study is checked through paired_table below."""
    exact = 2 * sum(math.comb(15, k) for k in range(3)) / 2**15  # = 242 / 32768
    assert exact == pytest.approx(0.0073853, abs=1e-7)
    assert mcnemar_exact(13, 2) == pytest.approx(exact, abs=1e-12)
    assert mcnemar_exact(2, 13) == mcnemar_exact(13, 2)
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(5, 5) == 1.0


def test_wilson_interval_equals_the_score_formula():
    # Wilson score interval for 8/30 at 95 %, written out by hand.
    k, n, z = 8, 30, 1.959963984540054
    p = k / n
    denom = 1 + z**2 / n
    centre = (p + z**2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
    low, high = wilson_interval(k, n)
    assert low == pytest.approx(centre - half, abs=1e-9)
    assert high == pytest.approx(centre + half, abs=1e-9)
    assert (low, high) == pytest.approx((0.14183, 0.44448), abs=1e-5)


@pytest.mark.parametrize("n", [1, 30, 2000])
def test_wilson_interval_at_none_or_all_successes_reaches_0_or_1_and_stays_in_0_1(n):
    lo0, hi0 = wilson_interval(0, n)
    lo1, hi1 = wilson_interval(n, n)
    assert lo0 == 0.0 and 0.0 < hi0 < 1.0
    assert hi1 == 1.0 and 0.0 < lo1 < 1.0
    for v in (lo0, hi0, lo1, hi1):
        assert 0.0 <= v <= 1.0


def test_wilson_interval_rejects_zero_trials_and_more_successes_than_trials():
    with pytest.raises(ValueError):
        wilson_interval(0, 0)
    with pytest.raises(ValueError):
        wilson_interval(5, 4)


def test_seed_aggregate_gives_mean_and_sample_sd_over_seeds():
    agg = seed_aggregate([0.90, 0.95, 0.94])
    assert agg["mean"] == pytest.approx(0.93)
    # sample SD: sqrt(((-.03)^2 + .02^2 + .01^2) / 2)
    assert agg["sd"] == pytest.approx(math.sqrt((0.0009 + 0.0004 + 0.0001) / 2))
    assert agg["n_seeds"] == 3
    assert seed_aggregate([0.5]) == {"mean": 0.5, "sd": None, "n_seeds": 1}  # not measured, not zero
    with pytest.raises(ValueError):
        seed_aggregate([])


def test_paired_table_counts_each_outcome_pair_and_tests_the_discordant_ones():
    a = np.array([1, 1, 0, 0, 1, 0], dtype=bool)
    b = np.array([1, 0, 1, 0, 0, 0], dtype=bool)
    t = paired_table(a, b)
    assert (t["both_succeed"], t["both_fail"], t["a_only"], t["b_only"], t["n"]) == (1, 2, 2, 1, 6)
    assert t["p_value"] == pytest.approx(mcnemar_exact(2, 1))
    with pytest.raises(ValueError):
        paired_table(a, b[:3])


def test_paired_table_reproduces_the_papers_hardware_study():
    # The paper's table (conf/protocol/paper/paired.yaml): both, neither, A only, B only.
    pt = paper.paired_table()
    counts = [pt[k] for k in ("both_succeed", "both_fail", "a_only", "b_only")]
    a = np.repeat([1, 0, 1, 0], counts).astype(bool)
    b = np.repeat([1, 0, 0, 1], counts).astype(bool)
    t = paired_table(a, b)
    assert (t["both_succeed"], t["both_fail"], t["a_only"], t["b_only"], t["n"]) == (6, 9, 2, 13, 30) == (*counts, pt["n"])
    assert 100 * t["rate_a"] == pytest.approx(paper.percent(paper.paired_rate("overall", "nominal")), abs=0.05)
    assert 100 * t["rate_b"] == pytest.approx(paper.percent(paper.paired_rate("overall", "residual")), abs=0.05)
    assert t["p_value"] == pytest.approx(float(pt["p_value"]), abs=1e-4)


# ------------------------------------------------------------------ the paper's numbers


def _protocol_yaml(name):
    import yaml

    return yaml.safe_load((REPO / "conf" / "protocol" / f"{name}.yaml").read_text())["protocol"]


def test_paper_numbers_name_their_source_and_match_the_protocols():
    from bookrl.analysis.labels import CONTROLLERS, PROTOCOLS

    files = sorted(paper.PAPER_DIR.glob("*.yaml"))
    assert {f.stem for f in files} == set(PROTOCOLS)
    for f in files:
        nums = paper.numbers(f.stem)
        assert str(nums["source"]).startswith("paper "), f
        if f.stem == "paired":
            continue
        proto = _protocol_yaml(f.stem)
        assert nums["matched_on"] == (proto["sweep"] or "clearance_mm"), f
        xs = [float(pt["x"]) for pt in proto["points"]]
        for pt in nums["points"]:
            assert any(math.isclose(pt["x"], x) for x in xs), (f, pt)
            quotes = paper.point_quotes(f.stem, pt["x"])
            assert set(quotes) <= set(CONTROLLERS) and quotes, (f, pt)
            assert all(0.0 <= paper.percent(q) <= 100.0 for q in quotes.values()), (f, pt)


def test_paper_paired_numbers_are_consistent():
    nums = paper.numbers("paired")
    t = nums["table"]
    assert t["n"] == sum(t[k] for k in ("both_succeed", "both_fail", "a_only", "b_only"))
    assert set(nums["rates"]) == {"overall", *_protocol_yaml("paired")["levels"]}
    for c, succeed in (
        (nums["controller_a"], t["both_succeed"] + t["a_only"]),
        (nums["controller_b"], t["both_succeed"] + t["b_only"]),
    ):
        overall = paper.percent(paper.paired_rate("overall", c))
        assert overall == pytest.approx(100 * succeed / t["n"], abs=0.05)
        levels = [paper.percent(paper.paired_rate(lv, c)) for lv in nums["rates"] if lv != "overall"]
        assert overall == pytest.approx(np.mean(levels), abs=0.05)  # equal-sized levels
    assert paper.summary_quote("controller_comparison", "residual", 3.0, 1.0) == "93.28 ± 2.25"
    assert paper.percent("~98") == 98.0 and paper.summary_quote("evaluate", "nominal", 3.0, 1.0) == ""


# ------------------------------------------------------------------ names and labels


def test_protocol_and_controller_names_match_conf_and_modes():
    from bookrl.analysis.labels import CONTROLLER_LABELS, CONTROLLERS, PROTOCOLS, controller_label
    from bookrl.control.fusion import MODES

    assert set(PROTOCOLS) == {f.stem for f in (REPO / "conf" / "protocol").glob("*.yaml")}
    assert sorted(CONTROLLERS) == sorted(MODES) == sorted(CONTROLLER_LABELS)
    assert {f.stem for f in (REPO / "conf" / "controller").glob("*.yaml")} == set(CONTROLLERS)
    assert controller_label("residual") == "Residual PPO" and controller_label("other") == "other"


# ------------------------------------------------------------------ figures


def _assert_written(paths):
    png, pdf = paths
    assert png.suffix == ".png" and pdf.suffix == ".pdf"
    assert png.stat().st_size > 1000 and pdf.stat().st_size > 1000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert pdf.read_bytes()[:5] == b"%PDF-"


def test_controller_bars_are_written_as_png_and_pdf_and_refuse_percentages(tmp_path):
    paths = figures.controller_bars(
        {"nominal": [0.271], "ppo_only": [0.0, 0.0, 0.0], "residual": [0.91, 0.95, 0.94]},
        tmp_path,
        paper=paper.point_percents("controller_comparison", 3.0),
    )
    _assert_written(paths)
    assert paths[0] == tmp_path / "controller_comparison.png"
    with pytest.raises(ValueError):
        figures.controller_bars({"nominal": [27.1]}, tmp_path)  # percent instead of fraction


def test_robustness_curves_are_written_with_paper_points_and_a_point_without_runs(tmp_path):
    x = [1, 2, 3, 4, 5]
    series = {
        "nominal": [[0.01], [0.10], [0.27], [0.45], [0.55]],
        "residual": [[0.08, 0.11, 0.09], [0.5, 0.6, 0.55], [0.92, 0.95, 0.93], [0.98] * 3, []],
    }
    # The paper's values as a list aligned with x, and as an {x: value} dict of the points it gives.
    ref = [paper.point_percents("robustness_clearance", xi).get("residual") for xi in x]
    paths = figures.robustness_curves(x, series, "Clearance (mm)", tmp_path, "robustness_clearance", paper={"residual": ref})
    _assert_written(paths)
    scales = [0, 0.5, 1.0, 1.5]
    ref = {xi: v for xi in scales if (v := paper.point_percents("robustness_perturbation", xi).get("residual"))}
    assert 0.5 not in ref  # the paper gives no value there
    paths = figures.robustness_curves(
        scales,
        {"residual": [[0.96], [0.94], [0.91], [0.87]]},
        "Perturbation scale",
        tmp_path,
        "robustness_perturbation",
        paper={"residual": ref},
    )
    _assert_written(paths)


def _synthetic_scalars(seed=0, partial=False):
    rng = np.random.default_rng(seed)
    frames = np.arange(1, 31) * 1_000_000
    out = {"rollout/success_trailing": (frames, np.clip(0.6 + 0.012 * np.arange(30) + rng.normal(0, 0.01, 30), 0, 1))}
    if partial:
        return out
    for mode, base in (("dropped", 0.1), ("stalled", 0.4), ("insufficient_depth", 0.3), ("incomplete_seating", 0.2)):
        out[f"rollout/failure_frac/{mode}"] = (frames, np.full(30, base))
    for i in range(10):
        out[f"rollout/success_loc/{i}"] = (frames, np.clip(0.7 + 0.01 * i + 0.005 * np.arange(30), 0, 1))
    out["rollout/success_length"] = (frames, 300 - 2.0 * np.arange(30))
    return out


def test_training_dynamics_is_drawn_for_one_or_several_seeds_and_without_data(tmp_path):
    _assert_written(figures.training_dynamics(_synthetic_scalars(), tmp_path))
    # several seeds -> mean +- SD bands
    _assert_written(figures.training_dynamics([_synthetic_scalars(s) for s in range(3)], tmp_path, "td_seeds"))
    # missing keys -> "no data" panels, still written
    _assert_written(figures.training_dynamics(_synthetic_scalars(partial=True), tmp_path, "td_partial"))
    _assert_written(figures.training_dynamics({}, tmp_path, "td_empty"))


def test_a_trailing_window_restarted_by_a_resume_is_not_drawn_and_bands_stay_within_percent():
    frames = np.arange(1, 11) * 100_000
    episodes = np.array([50, 100, 150, 200, 200, 20, 60, 120, 200, 200.0])  # a resume after the 5th point
    success = np.array([0.9, 0.9, 0.9, 0.9, 0.9, 0.1, 0.5, 0.9, 0.9, 0.9])
    run = {"rollout/success_trailing": (frames, success), "rollout/episodes_trailing": (frames, episodes)}
    x, y = figures._full_window(run, "rollout/success_trailing")
    # the window filling up at the start is drawn; the restarted one until it holds half the episodes is not
    assert list(x) == [f for f in frames if f not in (600_000, 700_000)] and np.all(y == 0.9)
    assert figures._full_window({"rollout/success_trailing": (frames, success)}, "rollout/success_trailing")[1] is success
    fig = figures.Figure()
    ax = fig.add_subplot()
    spread = [{"rollout/success_trailing": (frames, np.full(10, v))} for v in (0.2, 1.0, 1.0)]
    assert figures._draw_curve(ax, spread, "rollout/success_trailing", scale=100.0, bounds=figures.PERCENT_BOUNDS)
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert band.max() <= 100.0 and band.min() >= 0.0


def test_qualitative_sequence_is_written_as_the_matched_sequence_figure(tmp_path):
    rng = np.random.default_rng(0)
    frames_a = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(4)]
    frames_b = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(5)]
    paths = keyframes.qualitative_sequence(
        frames_a, frames_b, [f"t={i}" for i in range(4)], [f"t={i}" for i in range(5)], tmp_path
    )
    _assert_written(paths)
    assert paths[0].name == "matched_sequence.png"


def test_load_csv_scalars_reads_back_torchrl_csv_logs_and_refuses_to_merge_two_runs(tmp_path):
    loggers = pytest.importorskip("torchrl.record.loggers")
    logger = loggers.CSVLogger(exp_name="run0", log_dir=str(tmp_path / "logs"))
    written = {
        "rollout/success_trailing": [(8192, 0.25), (16384, 0.5), (24576, 0.875)],
        "rollout/failure_frac/dropped": [(8192, 0.1), (16384, 0.2)],
        "train/loss": [(8192, -1.5)],
    }
    for name, rows in written.items():
        for step, val in rows:
            logger.log_scalar(name, val, step=step)
    for f in getattr(logger.experiment, "files", {}).values():
        f.flush()
    for root in (tmp_path, tmp_path / "logs", tmp_path / "logs" / "run0"):
        got = scalar_logs.load_csv_scalars(root)
        assert set(got) == set(written)
        for name, rows in written.items():
            steps, vals = got[name]
            np.testing.assert_array_equal(steps, [r[0] for r in rows])
            np.testing.assert_allclose(vals, [r[1] for r in rows])
    # a second run logging the same names is not silently merged
    logger2 = loggers.CSVLogger(exp_name="run1", log_dir=str(tmp_path / "logs"))
    logger2.log_scalar("train/loss", 0.0, step=1)
    with pytest.raises(ValueError):
        scalar_logs.load_csv_scalars(tmp_path)
    assert len(scalar_logs.load_csv_scalar_runs(tmp_path)) == 2
    _assert_written(figures.training_dynamics(scalar_logs.load_csv_scalars(tmp_path / "logs" / "run0"), tmp_path, "from_csv"))


# ------------------------------------------------------------------ report CLI


def _summary(controller, rate, seed=None, n=2000):
    d = {
        "protocol": "controller_comparison",
        "controller": controller,
        "robot": "panda",
        "bank": "cmp3",
        "n": n,
        "clearance_mm": 3.0,
        "perturbation_scale": 1.0,
        "success_rate": rate,
        "ci_low": max(0.0, rate - 0.02),
        "ci_high": min(1.0, rate + 0.02),
        "failures": {"stalled": int(n * (1 - rate))},
    }
    if seed is not None:
        d["seed"] = seed
    return d


def _run_report(*args):
    return subprocess.run(
        [sys.executable, "-m", "bookrl.report", *map(str, args)], cwd=REPO, capture_output=True, text=True, timeout=120
    )


def test_report_tabulates_summaries_with_seed_mean_sd_paper_values_and_figures(tmp_path):
    (tmp_path / "nominal").mkdir()
    (tmp_path / "nominal" / "summary.json").write_text(json.dumps(_summary("nominal", 0.3)))
    for seed, rate in enumerate([0.91, 0.95]):
        d = tmp_path / "residual" / f"seed{seed}"
        d.mkdir(parents=True)
        (d / "summary.json").write_text(json.dumps(_summary("residual", rate, seed=seed)))
    (tmp_path / "figs").mkdir()
    figures.controller_bars({"nominal": [0.3], "residual": [0.91, 0.95]}, tmp_path / "figs")

    res = _run_report(tmp_path)
    assert res.returncode == 0, res.stderr
    report = Path(res.stdout.strip().splitlines()[-1])
    assert report == tmp_path / "report.md"
    text = report.read_text()
    table = [ln for ln in text.splitlines() if ln.startswith("| controller_comparison")]
    quotes = paper.point_quotes("controller_comparison", 3.0)  # the paper column, as the paper prints it
    assert any("| nominal |" in ln and "30.00" in ln and f"| {quotes['nominal']} |" in ln for ln in table)
    assert any("| residual |" in ln and "93.00 ± 2.83 (2 seeds)" in ln and f"| {quotes['residual']} |" in ln for ln in table)
    assert "(figs/controller_comparison.png)" in text

    out = tmp_path / "elsewhere" / "r.md"
    res = _run_report(tmp_path / "nominal", tmp_path / "residual", "--out", out)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == str(out) and out.exists()


FLOOR_MARGIN = {"release_floor": True, "settle_s": 0.25, "hover_mm": 5.0}
RAMPED = {**FLOOR_MARGIN, "substep_ramp": True}
CAPPED = {**FLOOR_MARGIN, "gravity_compensation": True, "wrench_limit": [25.0, 25.0, 25.0, 5.0, 5.0, 5.0]}


def test_report_keeps_training_budgets_and_settings_apart_and_aggregates_seeds_within_one(tmp_path):
    rows = [
        {**_summary("residual", 0.91, seed=0), "train_frames": 10_002_432},
        {**_summary("residual", 0.95, seed=1), "train_frames": 10_002_432},
        {**_summary("residual", 0.96, seed=0), "train_frames": 30_007_296},
        {**_summary("residual", 0.8, seed=0), "train_frames": 10_002_432, "fine_tuned": True},  # another policy
        # the same policy with the forward gate: its own line; the gate is a no-op for the nominal (one line)
        {**_summary("residual", 0.86, seed=0), "train_frames": 10_002_432, "fine_tuned": True, "forward_gate": True},
        # with a settled grasp and a 5 mm hover: its own line, named so
        {**_summary("residual", 0.88, seed=0), "train_frames": 10_002_432, "fine_tuned": True, "settle_s": 0.25, "hover_mm": 5.0},
        # ... and with the release floor as well
        {**_summary("residual", 0.89, seed=0), "train_frames": 10_002_432, "fine_tuned": True, **FLOOR_MARGIN},
        # ... and with the servo target ramped over the substeps
        {**_summary("residual", 0.87, seed=0), "train_frames": 10_002_432, "fine_tuned": True, **RAMPED},
        # ... or with a force-capped servo
        {**_summary("residual", 0.85, seed=0), "train_frames": 10_002_432, "fine_tuned": True, **CAPPED},
        {**_summary("nominal", 0.4), "forward_gate": True},
        {**_summary("nominal", 0.4), "forward_gate": False, "release_floor": True},  # both no-ops for the nominal
        # the 10M seed-0 policy with its release column sampled: its own line; a no-op for the nominal
        {**_summary("residual", 0.98, seed=0), "train_frames": 10_002_432, "release_action": "sampled"},
        {**_summary("nominal", 0.4), "release_action": "sampled"},
    ]
    for neighbours, rate in (("static", 0.9), ("dynamic", 0.5)):
        rows.append({**_summary("residual", rate, seed=0, n=200), "protocol": "evaluate", "neighbours": neighbours})
    rows.append({**_summary("residual", 0.7, seed=0, n=500), "protocol": "evaluate", "bank": "books_3mm"})
    (tmp_path / "protocol_summary.json").write_text(json.dumps(rows))
    res = _run_report(tmp_path)
    assert res.returncode == 0, res.stderr
    table = [ln for ln in (tmp_path / "report.md").read_text().splitlines() if ln.startswith("| ")]
    assert any("| residual (10M) | 93.00 ± 2.83 (2 seeds) |" in ln for ln in table), table
    assert any("| residual (30M) | 96.00 [94.0, 98.0] |" in ln for ln in table), table
    assert any("| residual (fine-tuned 10M) | 80.00 [" in ln for ln in table), table
    assert any("| residual (fine-tuned 10M, forward gate) | 86.00 [" in ln for ln in table), table
    assert any("| residual (fine-tuned 10M, settled grasp, 5 mm hover) | 88.00 [" in ln for ln in table), table
    assert any("| residual (fine-tuned 10M, release floor, settled grasp, 5 mm hover) | 89.00 [" in ln for ln in table), table
    ramped = "| residual (fine-tuned 10M, release floor, settled grasp, 5 mm hover, substep ramp) | 87.00 ["
    assert any(ramped in ln for ln in table), table
    capped = "5 mm hover, gravity compensated, servo capped at 25 N, 5 N m) | 85.00 ["
    assert any(capped in ln for ln in table), table
    assert any("| residual (10M, sampled release) | 98.00 [" in ln for ln in table), table
    assert len([ln for ln in table if "| nominal |" in ln and "40.00" in ln]) == 1, table
    assert len([ln for ln in table if ln.startswith("| evaluate |")]) == 2 * 3  # results and failure tables
    assert any("movable neighbours" in ln and "50.00" in ln for ln in table)
    assert any("`books_3mm`" in ln and "70.00" in ln for ln in table), table


def test_report_puts_the_physical_quantities_beside_each_rate_as_the_mean_over_seeds(tmp_path):
    dist = lambda med, p90: {"median": med, "p90": p90, "max": 2 * p90}  # noqa: E731
    rows = [
        {**_summary("residual", 0.9, seed=0), "overlap_mm": dist(0.4, 1.0), "max_slip_mm": dist(1.0, 3.0)},
        {**_summary("residual", 0.9, seed=1), "overlap_mm": dist(0.6, 2.0), "max_slip_mm": dist(2.0, 5.0)},
        _summary("nominal", 0.4),  # a summary from before the measurements: dashes, not zeros
    ]
    (tmp_path / "protocol_summary.json").write_text(json.dumps(rows))
    res = _run_report(tmp_path)
    assert res.returncode == 0, res.stderr
    text = (tmp_path / "report.md").read_text()
    section = text.split("## Physical quantities")[1].split("\n## ")[0]
    head = next(ln for ln in section.splitlines() if ln.startswith("| protocol"))
    assert "lateral overlap (mm)" in head and "in-hand slip (mm)" in head
    row = next(ln for ln in section.splitlines() if "| residual |" in ln)
    assert "| 0.50 / 1.50 |" in row and "| 1.50 / 4.00 |" in row and "| — |" in row  # no vertical overlap, force
    assert not any("| nominal |" in ln for ln in section.splitlines())  # measured nothing: no row


def test_report_tabulates_the_paired_study_overall_and_per_level(tmp_path):
    paired = {
        "protocol": "paired",
        "controller_a": "nominal",
        "controller_b": "residual",
        "table": {"both_succeed": 6, "both_fail": 9, "a_only": 2, "b_only": 13, "p_value": mcnemar_exact(2, 13), "n": 30},
        "marginal": {"Loose": {"nominal": 0.4, "residual": 0.9}},
    }
    (tmp_path / "paired.json").write_text(json.dumps(paired))
    res = _run_report(tmp_path)
    assert res.returncode == 0, res.stderr
    text = (tmp_path / "report.md").read_text()
    assert f"| overall | residual | 63.3 [45.5, 78.1] | 30 | {paper.paired_rate('overall', 'residual')} |" in text
    assert f"| Loose | nominal | 40.0 | — | {paper.paired_rate('loose', 'nominal')} |" in text
    assert f"Paper: {paper.paired_outcomes()}." in text
    assert f"(paper: p = {paper.paired_table()['p_value']})" in text


def test_report_rejects_a_missing_empty_or_corrupt_input_in_one_line(tmp_path):
    missing = tmp_path / "does_not_exist"
    res = _run_report(missing)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1
    assert str(missing) in res.stderr and "Traceback" not in res.stderr

    empty = tmp_path / "empty"
    empty.mkdir()
    res = _run_report(empty)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and str(empty) in res.stderr

    (empty / "summary.json").write_text("{not json")
    res = _run_report(empty)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "summary.json" in res.stderr


@pytest.mark.slow
def test_compare_results_script_pairs_conditions_by_id_with_mcnemar_and_the_physical_quantities(tmp_path):
    from bookrl.episodes import RESULT_FIELDS
    from bookrl.evaluation import write_results

    def rows(successes, slip, stuck=0):
        base = {k: 0.0 for k in RESULT_FIELDS}
        return [
            {
                **base,
                "id": i,
                "slot": 0,
                "steps": 10,
                "success": s,
                "success_paper": s,
                "max_slip_mm": slip,
                "released_stuck": float(i < stuck),
                "failure_mode": "success" if s else "grasp_lost",
            }
            for i, s in enumerate(successes)
        ]

    a_ok = [True] * 18 + [False] * 2
    b_ok = [True] * 8 + [False] * 10 + [True] * 2  # A alone seats 10 (8-17), B alone 2 (18, 19)
    write_results(tmp_path / "a.csv", rows(a_ok, 1.0, stuck=3))
    write_results(tmp_path / "b.csv", rows(b_ok, 3.0)[::-1])  # another row order: paired by id
    out = subprocess.run(
        [sys.executable, str(REPO / "tools" / "compare_results.py"), tmp_path / "a.csv", tmp_path / "b.csv", "--names", "x,y"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "x: 90.0 %" in text and "y: 50.0 %" in text
    p = mcnemar_exact(10, 2)
    assert f"both succeed 8, both fail 0, only x 10, only y 2; exact McNemar p = {p:.3g}" in text
    assert "max_slip_mm median / p90: x 1.00 / 1.00 (max 1.00); y 3.00 / 3.00 (max 3.00)" in text
    assert "released by the stuck rule: x 3, y 0" in text
    bad = subprocess.run(
        [sys.executable, str(REPO / "tools" / "compare_results.py"), tmp_path / "a.csv", tmp_path / "none.csv"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert bad.returncode == 2 and "none.csv: not found" in bad.stderr and "Traceback" not in bad.stderr


def test_compare_reproduce_lists_every_rate_of_two_runs_and_a_run_against_itself_differs_nowhere(capsys):
    from tools.compare_reproduce import main

    committed = Path(__file__).resolve().parents[1] / "docs" / "results" / "reproduce"
    assert main([str(committed), str(committed), "--names", "x,y"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| ") and not line.startswith("| protocol")]
    # every (protocol, bank, setting, policy) once: the 10M and 30M seed-0 runs, the extras' settings kept apart
    assert len(rows) == len({tuple(r.split(" | ")[:4]) for r in rows}) > 50
    assert all(r.split(" | ")[7] == "+0.0" for r in rows)
    assert out.strip().endswith("0 differ by more than the half-width of x's 95 % interval")


def test_compare_reproduce_of_a_missing_dir_is_one_line_error(tmp_path):
    root = Path(__file__).resolve().parents[1]
    cmd = [sys.executable, str(root / "tools" / "compare_reproduce.py"), str(tmp_path / "no"), str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=root)
    assert out.returncode == 2
    assert out.stderr.strip() == f"error: {tmp_path / 'no'} is not a directory (a reproduce or protocol output dir)"


def test_compare_reproduce_refuses_two_runs_of_the_same_policy_in_one_dir(tmp_path):
    import shutil

    from bookrl.errors import BookRLError
    from tools.compare_reproduce import main

    src = Path(__file__).resolve().parents[1] / "docs" / "results" / "reproduce" / "books_nominal"
    shutil.copytree(src, tmp_path / "books_nominal")
    shutil.copytree(src, tmp_path / "books_nominal_again")
    with pytest.raises(BookRLError, match="two runs of evaluate, books_3mm"):
        main([str(tmp_path), str(tmp_path)])
