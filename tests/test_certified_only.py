"""A reach table whose convergence order cannot be observed ships certified-only (FORMAT.md).

The three-resolution order estimate (`synth.margins.observed_order`) refuses a table whose gaps do
not shrink. The pipeline then does not trust its HJ values: only the nodes the reach-box proof
certifies may be positive, so every state the DM grants lies in a proven cell. `hjreach check`
verifies exactly that for a table marked `certified_only`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hjreach.errors import ConfigError

pytestmark = pytest.mark.slow  # two planar reach solves with their certification (about 30 s)


@pytest.fixture(scope="module")
def planar_pair():
    """The coarse planar reach solved twice at Δ = 0.1 s: as is, and with the order estimate of
    V_kΔ made to refuse (the fine-half gaps of a non-converging solve)."""
    import synth.margins as M
    from synth.quad10d import artifact as A
    from synth.quad10d import reach as R
    from synth.quad10d.config import make_config
    from synth.workspace import load_map

    cfg = make_config(delta=0.1, resolution="coarse", params=None, ac_period=0.01, sc_period=0.01)
    wmap = load_map(None)
    spec = R.safe_set_spec(cfg.p, 1.5, 0.4)
    plain = R.solve_planar(cfg, wmap, spec)
    real = M.observed_order

    def refuse_vk(*a, table="", **kw):
        if table == "v_kdelta_planar":
            raise ConfigError(table, "refused: made not to converge by the test")
        return real(*a, table=table, **kw)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(M, "observed_order", refuse_vk)
        odd = R.solve_planar(cfg, wmap, spec)
    return (
        cfg,
        wmap,
        spec,
        A.certify_reach(cfg, wmap, spec, plain, "planar"),
        A.certify_reach(cfg, wmap, spec, odd, "planar"),
    )


def test_only_certified_nodes_are_positive_and_the_set_shrinks(planar_pair):
    _, _, _, (plain, masks_p), (odd, masks_o) = planar_pair
    assert "vk" in odd.uncertain and "v2" not in odd.uncertain and not plain.uncertain
    mask = masks_o["vk"]
    assert mask.any() and np.array_equal(mask, masks_p["vk"])  # the proof does not depend on V
    assert not np.any((odd.vk > 0) & ~mask)  # nothing but proven nodes is granted
    assert np.all(odd.vk[~mask] <= -1e-3)
    # granted where proven, and only a subset of what the HJ table grants
    assert np.all(odd.vk[mask] > 0)
    assert np.all(plain.vk[odd.vk > 0] > 0)
    np.testing.assert_array_equal(odd.v2, plain.v2)  # the other table is untouched
    assert (
        "CERTIFIED-ONLY" in odd.margins["vk"][1] and "made not to converge" in odd.margins["vk"][1]
    )


def test_the_interpolant_is_negative_in_every_uncertified_cell(planar_pair):
    """Sampled states: wherever the shipped V_kΔ interpolates > 0, the cell is certified."""
    from synth.quad10d import rollouts as ro

    cfg, wmap, spec, _, (odd, _) = planar_pair
    g = odd.grid
    from synth.quad10d.artifact import _cell_bound_fn_cfg

    cells = ro.certify_cells(g, _cell_bound_fn_cfg(cfg.p, "planar", wmap, spec, cfg.k * cfg.delta))
    rng = np.random.default_rng(0)
    X = rng.uniform(g.lo, g.hi, size=(20000, 4))
    val = g.interpolate(odd.vk, X)
    idx = np.minimum(((X - g.lo) / np.asarray(g.spacing)).astype(int), np.asarray(g.shape) - 2)
    in_cert = cells[tuple(idx.T)]
    assert (val > 0).any()
    assert not np.any((val > 0) & ~in_cert)


def test_check_holds_a_certified_only_table_to_its_certificate():
    """On the shipped artifact, V_kΔ marked certified-only: one positive node off its certificate
    fails the margins check; the uncertified nodes clamped to <= -1e-3 pass it."""
    from hjreach.artifact.io import read_artifact
    from hjreach.resources import data_file
    from synth.quad10d.checks import _margin_checks, spec_from_artifact

    art = read_artifact(data_file("quad10d_default.h5"))
    wmap, spec = spec_from_artifact(art)
    # the node table: the DM's cell table derives from it (`<name>_nodes`, FORMAT.md "Cell tables")
    name = "v_kdelta_planar_nodes" if "v_kdelta_planar_nodes" in art.tables else "v_kdelta_planar"
    t = art.tables[name]
    mask = np.asarray(art.tables["v_kdelta_planar_certified"].values) > 0.5

    def with_table(values):
        tt = dataclasses.replace(
            t, values=values.astype(np.float32), attrs={**t.attrs, "certified_only": "test"}
        )
        return dataclasses.replace(art, tables={**art.tables, name: tt})

    def planar_ok(a):
        (res,) = _margin_checks(a, wmap, spec, period=0.01, parts=("planar",))
        return res

    v = np.asarray(t.values, float)
    forged = v.copy()
    forged[np.unravel_index(np.flatnonzero(~mask)[len(v) // 2], v.shape)] = 0.5
    bad = planar_ok(with_table(forged))
    assert not bad.passed and "1 positive nodes without a certificate" in bad.detail
    good = planar_ok(with_table(np.where(mask, v, np.minimum(v, -1e-3))))
    assert good.passed, good.detail
    assert "0 positive nodes without a certificate" in good.detail
