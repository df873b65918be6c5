"""`hjreach tune-delta`: the mountain-car sweep on Dask's in-process cluster and serially.

The sweep over Δ ∈ {1, 2, 3} (plus 25, outside the admissible range) runs once on Dask (fresh
synthesis into a cache) and once serially (from the cache); the tables must agree, the campaign
figures must equal `hjreach campaign`'s on the same artifact, and the recommendation must be the
well-formed, violation-free Δ with the largest AC share. Δ = 4 is left out on purpose: its P3
rollout check enumerates 3^8 input sequences (about 2 min on 2 cores).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from hjreach.errors import ConfigError
from hjreach.studies import tune as T
from synth.checks import CheckResult

pytestmark = pytest.mark.slow  # pipeline-sized: kept out of the fast subset (-m "not slow")

ROOT = Path(__file__).resolve().parents[1]
DELTAS = (1, 2, 3, 25)
EPISODES = 16


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("tune_cache")


@pytest.fixture(scope="module")
def dask_result(cache) -> T.TuneResult:
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        processes=False, n_workers=1, threads_per_worker=2, dashboard_address=":0"
    )
    client = distributed.Client(cluster)
    try:
        config = T.TuneConfig(
            "mountaincar",
            DELTAS,
            resolution="coarse",
            episodes=EPISODES,
            shard=4,
            cache=cache,
            command="pytest tune-delta",
        )
        return T.tune(config, T.DaskExecutor(client))
    finally:
        client.close()
        cluster.close()


@pytest.fixture(scope="module")
def serial_result(dask_result, cache) -> T.TuneResult:
    config = T.TuneConfig(
        "mountaincar",
        DELTAS,
        resolution="coarse",
        episodes=EPISODES,
        shard=4,
        cache=cache,
        command="pytest tune-delta",
    )
    return T.tune(config)


def _row(res: T.TuneResult, d: float) -> T.DeltaRow:
    return next(r for r in res.rows if r.delta == d)


def test_dask_sweep_recommends_a_well_formed_violation_free_delta(dask_result):
    res = dask_result
    print("\n" + res.table())
    assert [r.delta for r in res.rows] == [float(d) for d in DELTAS]
    ok = [r for r in res.rows if r.well_formed]
    assert [r.delta for r in ok] == [1.0, 2.0, 3.0]
    for r in ok:
        assert r.episodes == EPISODES and r.ac_share is not None and 0 < r.ac_share <= 1
        assert r.violation_episodes == 0 and r.falls == 0, r  # a violation would be a bug
        assert not r.cached and Path(r.artifact).is_file() and Path(r.campaign_file).is_file()
        # share gap = ¬TTF2D minus PhiSafer, both shares of φ_safe, so in [0, 1)
        assert r.p3_margin_kind == "share gap" and 0 <= r.p3_margin < 1
    # PhiSafer = {T > 3Δ} shrinks as Δ grows (nested by construction)
    shares = [r.phi_safer_share for r in ok]
    assert shares == sorted(shares, reverse=True) and shares[0] > shares[-1]
    best = max(ok, key=lambda r: r.ac_share)
    assert res.recommended == best.delta
    assert f"recommended delta: {best.delta:g} step" in res.table()
    refused = _row(res, 25.0)
    assert refused.status == "refused" and "admissible range" in refused.reasons[0]
    assert refused.ac_share is None and res.recommended != 25.0


def test_serial_path_gives_the_same_table_from_the_cache(dask_result, serial_result):
    assert all(r.cached for r in serial_result.rows if r.status != "refused")
    fresh = [dataclasses.replace(r, cached=False) for r in serial_result.rows]
    assert fresh == list(dask_result.rows)
    assert serial_result.recommended == dask_result.recommended
    strip = lambda t: t.replace("(c)", "   ")
    assert strip(serial_result.table()) == strip(dask_result.table())


def test_campaign_figures_equal_hjreach_campaign_on_the_same_artifact(dask_result, tmp_path):
    """The shards' lines are a results file `hjreach campaign` resumes without running anything,
    and a fresh `run_campaign` on the cached artifact gives the same AC share and switches."""
    from hjreach.studies.campaign import CampaignConfig, run_campaign

    r = _row(dask_result, 2.0)
    kwargs = {"artifact": r.artifact}
    resumed = run_campaign(
        CampaignConfig(
            "mountaincar",
            EPISODES,
            out=Path(r.campaign_file),
            scenario_kwargs=kwargs,
            progress=False,
        )
    )
    fresh = run_campaign(
        CampaignConfig(
            "mountaincar",
            EPISODES,
            out=tmp_path / "c.jsonl",
            scenario_kwargs=kwargs,
            progress=False,
        )
    )
    for s in (resumed, fresh):
        rta = s.rows["all"]["rta"]
        assert rta.ac_share == pytest.approx(r.ac_share, rel=1e-12)
        assert rta.mean_steps_to_goal == pytest.approx(r.mission, rel=1e-12)
        assert rta.violation_episodes == r.violation_episodes and rta.fall == r.falls


def test_ill_formed_delta_is_reported_not_recommended(dask_result, cache, monkeypatch):
    """Make the AC-share winner fail a check: it stays in the table as ill-formed (its campaign is
    still shown as evidence) and the next best well-formed Δ is recommended."""
    import synth.mountaincar as mc

    winner = dask_result.recommended
    real = mc.check

    def check(art, **kw):
        out = real(art, **kw)
        if art.delta == winner:
            out.append(CheckResult("injected P3 failure", False, "made to fail by the test"))
        return out

    monkeypatch.setattr(mc, "check", check)
    deltas = tuple(sorted({1.0, 2.0, winner}))  # Δ = 3's P3 rollouts cost 14 s: only if needed
    res = T.tune(
        T.TuneConfig(
            "mountaincar",
            deltas,
            episodes=EPISODES,
            shard=4,
            cache=cache,
            command="pytest tune-delta",
        )
    )
    bad = _row(res, winner)
    assert bad.status == "ill-formed" and any("injected P3 failure" in w for w in bad.reasons)
    assert bad.ac_share == _row(dask_result, winner).ac_share  # evidence kept
    rest = [r for r in res.rows if r.delta != winner]
    assert res.recommended == max(rest, key=lambda r: r.ac_share).delta != winner
    assert "ill-formed" in res.table() and "injected P3 failure" in res.table()


def test_a_failing_solve_is_its_rows_failure_not_the_sweeps(monkeypatch):
    import synth.mountaincar as mc

    def boom(**kw):
        if kw["delta"] == 2:
            raise RuntimeError("solver blew up")
        raise ConfigError("mountaincar parameter 'cliff'", "made to refuse by the test")

    monkeypatch.setattr(mc, "make_artifact", boom)
    res = T.tune(T.TuneConfig("mountaincar", (1, 2, 30), episodes=4))
    # a pipeline's refusal (HjreachError) is "refused", a crash "failed"; 30 is not admissible
    assert [r.status for r in res.rows] == ["refused", "failed", "refused"]
    assert "made to refuse" in res.rows[0].reasons[0]
    assert "RuntimeError: solver blew up" in res.rows[1].reasons[0]
    assert res.recommended is None and "no delta is well-formed" in res.table()


def _row_of(delta, ac_share, status="ok", violations=0, falls=0, phi_safer=0.5):
    return T.DeltaRow(
        delta,
        status,
        ac_share=ac_share,
        violation_episodes=violations,
        falls=falls,
        phi_safer_share=phi_safer,
        episodes=4,
        violating_ids=(3,) if violations or falls else (),
    )


def test_recommend_rules():
    # the best AC share loses when it is ill-formed or showed a violation (even a fall without exits)
    rows = [
        _row_of(1, 0.9, "ill-formed"),
        _row_of(2, 0.95, violations=1),
        _row_of(3, 0.97, falls=1),
        _row_of(4, 0.6),
        _row_of(5, 0.7),
    ]
    assert T.recommend(rows)[0] == 5
    # ties: larger PhiSafer share, then the smaller Δ
    assert T.recommend([_row_of(2, 0.8, phi_safer=0.4), _row_of(3, 0.8, phi_safer=0.6)])[0] == 3
    assert T.recommend([_row_of(3, 0.8), _row_of(2, 0.8)])[0] == 2
    assert T.recommend([_row_of(1, 0.9, "refused"), _row_of(2, 0.9, "failed")]) == (
        None,
        "no delta is well-formed",
    )
    none, why = T.recommend([T.DeltaRow(0.1, "ok"), T.DeltaRow(0.2, "ok")])
    assert none is None and "no campaign" in why and "0.1, 0.2" in why
    assert T.recommend([_row_of(2, 0.9, violations=2)])[0] is None


def test_a_violation_is_reported_as_a_bug_with_its_replay():
    row = dataclasses.replace(
        _row_of(2, 0.9, violations=1),
        violation_steps=5,
        artifact="/c/a.h5",
        campaign_file="/c/a.jsonl",
    )
    res = T.TuneResult(
        "mountaincar",
        "step",
        (row, _row_of(1, 0.5)),
        *T.recommend([row, _row_of(1, 0.5)]),
        "mountaincar",
        7,
    )
    assert res.recommended == 1 and res.bugs == [row]
    text = res.table()
    assert "BUG delta 2" in text and "--replay 3" in text and "--seed 7" in text


def test_cache_key_and_stale_files(tmp_path, dask_result):
    from synth.mountaincar import DEFAULT_PARAMS

    key = T.cache_key("mountaincar", 2, "coarse", dict(DEFAULT_PARAMS), 1, 1, None)
    assert key == T.cache_key(
        "mountaincar", 2.0, "coarse", {**DEFAULT_PARAMS, "k": 3}, 1.0, 1.0, None
    )
    for other in (
        T.cache_key("mountaincar", 3, "coarse", dict(DEFAULT_PARAMS), 1, 1, None),
        T.cache_key("mountaincar", 2, "default", dict(DEFAULT_PARAMS), 1, 1, None),
        T.cache_key("mountaincar", 2, "coarse", {**DEFAULT_PARAMS, "k": 4}, 1, 1, None),
        T.cache_key("mountaincar", 2, "coarse", dict(DEFAULT_PARAMS), 1, 1, b"{}"),
    ):
        assert other != key
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5")
    assert T._read_cached(junk, "mountaincar", 2.0) is None
    art2 = Path(_row(dask_result, 2.0).artifact)
    assert T._read_cached(art2, "mountaincar", 2.0) == art2.read_bytes()
    assert T._read_cached(art2, "mountaincar", 3.0) is None  # a file for another Δ is not reused
    assert T._read_cached(art2, "battery", 2.0) is None


def test_config_and_delta_parsing():
    assert T.parse_deltas("1,2 4") == (1.0, 2.0, 4.0)
    for bad in ("1,a", "", "1,nan"):
        with pytest.raises(ConfigError, match="--deltas"):
            T.parse_deltas(bad)
    with pytest.raises(ConfigError, match="repeated"):
        T.TuneConfig("mountaincar", (1, 1))
    with pytest.raises(ConfigError, match="--shard"):
        T.TuneConfig("mountaincar", (1,), shard=0)
    with pytest.raises(ConfigError, match="unknown model"):
        T.tune(T.TuneConfig("nosuchmodel", (1,)))


def test_preset_gives_every_delta_the_presets_parameters_and_set_overrides_it():
    """`--preset rotorpy` solves every delta with the model the RotorPy campaign flies, as
    `hjreach synth --preset` does; `--set` wins over it; an unknown preset names the flag."""
    from synth.quad10d.config import ROTORPY_PRESET

    ap = T.add_arguments(argparse.ArgumentParser())
    args = ap.parse_args(["quad10d", "--deltas", "0.1", "--preset", "rotorpy", "--set", "kT=0.95"])
    params = T._sets(args.model, args.set, args.preset)
    assert params == {**ROTORPY_PRESET.values, "kT": 0.95}
    assert T._sets("quad10d", [], None) == {}
    with pytest.raises(ConfigError, match="--preset.*rotorpy"):
        T._sets("quad10d", [], "nosuchpreset")


def test_cli_run_serial_writes_table_json_and_plot(dask_result, cache, tmp_path, capsys):
    ap = T.add_arguments(argparse.ArgumentParser())
    out_json, out_png = tmp_path / "t.json", tmp_path / "t.png"
    args = ap.parse_args(
        [
            "mountaincar",
            "--deltas",
            "1,2",
            "--episodes",
            str(EPISODES),
            "--shard",
            "4",
            "--cache",
            str(cache),
            "--serial",
            "--quiet",
            "--json",
            str(out_json),
            "--plot",
            str(out_png),
        ]
    )
    assert T.run(args) == 0
    doc = json.loads(out_json.read_text())
    assert doc["recommended"] in (1.0, 2.0) and [r["delta"] for r in doc["rows"]] == [1.0, 2.0]
    assert out_png.stat().st_size > 10_000
    assert "recommended delta" in capsys.readouterr().out
    bad = ap.parse_args(
        ["mountaincar", "--deltas", "1", "--serial", "--plot", str(tmp_path / "x.txt")]
    )
    with pytest.raises(ConfigError, match="--plot"):
        T.run(bad)


def test_model_without_campaign_gets_synthesis_columns_only(tmp_path):
    """battery's campaign also needs the motion artifact at the same Δ, so tune-delta runs no
    campaign for it: the table has no AC share and nothing is recommended."""
    res = T.tune(T.TuneConfig("battery", (0.2,), episodes=EPISODES))
    (row,) = res.rows
    assert res.campaign is None and row.well_formed and row.ac_share is None and row.episodes == 0
    assert res.recommended is None and "no campaign scenario" in res.table()


def test_module_is_light():
    code = (
        "import sys, hjreach.studies.tune as t, argparse; t.add_arguments(argparse.ArgumentParser()); "
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'dask', 'distributed', 'jax', "
        "'matplotlib', 'gymnasium'}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.strip() == "[]"


def test_cli_scheduler_address_runs_on_that_cluster(dask_result, cache, capsys):
    """`--scheduler ADDRESS`: the CLI connects to a running cluster (here Dask's in-process one,
    addressed like a remote one) and gives the table the serial path gives."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        processes=False, n_workers=1, threads_per_worker=2, dashboard_address=":0"
    )
    try:
        ap = T.add_arguments(argparse.ArgumentParser())
        argv = [
            "mountaincar",
            "--deltas",
            "1,2",
            "--episodes",
            str(EPISODES),
            "--shard",
            "4",
            "--cache",
            str(cache),
            "--quiet",
        ]
        assert T.run(ap.parse_args([*argv, "--scheduler", cluster.scheduler_address])) == 0
        on_cluster = capsys.readouterr().out
        assert T.run(ap.parse_args([*argv, "--serial"])) == 0
        serial = capsys.readouterr().out
        table = lambda text: text.split("wall time")[0]
        assert table(on_cluster) == table(serial) and "recommended delta" in serial
    finally:
        cluster.close()


def test_quad_rows_count_plant_steps_in_seconds_and_the_loop_from_the_waypoint_rate(
    monkeypatch, tmp_path
):
    """quad10d has a campaign scenario: its rows get campaign columns. Its plant steps are 0.01 s
    (not the artifact's unit, seconds): switches per minute and mission time are converted by the
    scenario's `step_seconds`; mission is the scenario's own `mission_time` (a loop extrapolated
    from the waypoint rate). The solve and the checks are stood in for by the shipped artifact and
    a passing check (the real ones are the pipeline's tests); the campaign is real, on 2 s."""
    pytest.importorskip("rotorpy")
    import synth.quad10d as q
    from hjreach.artifact.io import read_artifact
    from hjreach.resources import data_file
    from hjreach.studies import campaign as C
    from hjreach.studies.quad10d import campaign as QC

    shipped = data_file("quad10d_default.h5")
    monkeypatch.setattr(q, "make_artifact", lambda **kw: read_artifact(shipped))
    monkeypatch.setattr(q, "check", lambda art, **kw: [CheckResult("stand-in", True, "test")])
    short = QC.make_scenario
    monkeypatch.setattr(
        QC, "make_scenario", lambda artifact=None, **kw: short(artifact, horizon=2.0)
    )
    res = T.tune(T.TuneConfig("quad10d", (0.1,), episodes=2, shard=2, cache=tmp_path))
    (row,) = res.rows
    assert res.campaign == "quad10d" and row.well_formed and row.episodes == 2
    lines = [json.loads(s)["rta"] for s in Path(row.campaign_file).read_text().splitlines()]
    steps = sum(r["steps"] for r in lines)
    assert steps == 2 * 200  # 2 s at 0.01 s a plant step, per episode
    switches = sum(r["switches"] for r in lines)
    assert row.switches_per_min == pytest.approx(switches / (steps * 0.01 / 60.0))
    visited = sum(r["extra"]["visited"] for r in lines)
    want = 4 * steps * 0.01 / visited if visited else None
    assert row.mission == (pytest.approx(want) if want else None)
    assert "waypoint" in row.mission_how and "waypoint" in res.table()
    # the hook itself: 3 waypoints in 1500 steps -> a 4-waypoint loop of 2000 steps
    runs = [
        C.EpisodeResult("rta", "timeout", 1000, 0, None, 500, 2, 0, {"visited": 2}),
        C.EpisodeResult("rta", "timeout", 500, 0, None, 500, 0, 0, {"visited": 1}),
    ]
    assert C.mission_time("quad10d", runs).steps == pytest.approx(2000.0)
    assert (
        C.mission_time("quad10d", runs[:0] + [dataclasses.replace(runs[0], extra={})]).steps is None
    )
