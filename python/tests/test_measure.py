"""qsd.Measure against finite differences, qsd.score against `qsd score --format json`."""

import numpy as np
import pytest

import qsd
from conftest import ROOT, run_qsd

DATA = ROOT / "tests" / "data"
NAMES = ["speed", "torque[0]", "torque[1]"]
MEASURES = {
    "dpp": "measure: dpp\nkernel: { kind: laplacian, norm: l1, bandwidth: 2.0 }\nweights: { torque: 2.0 }\n",
    "dpp_rbf": "measure: dpp\nkernel: { kind: rbf, bandwidth: 0.7 }\n",
    "pairwise": "measure: mean_pairwise\nnorm: l2\n",
}


@pytest.mark.parametrize("name", sorted(MEASURES))
def test_value_and_grad_agree_with_finite_differences(name):
    m = qsd.Measure.from_yaml(MEASURES[name], NAMES)
    b = np.random.default_rng(5).uniform(0, 1, size=(4, 3))
    value, grad = m.value_and_grad(b)
    assert value == m.value(b) and grad.shape == b.shape
    h = 1e-6
    fd = np.zeros_like(b)
    for i in range(b.shape[0]):
        for j in range(b.shape[1]):
            up, down = b.copy(), b.copy()
            up[i, j] += h
            down[i, j] -= h
            fd[i, j] = (m.value(up) - m.value(down)) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-7)


def test_from_a_file_and_bad_input():
    m = qsd.Measure.from_yaml(DATA / "div_dpp.yaml", NAMES)  # a training config with `diversity:`
    assert m.kind == "dpp" and m.bd_names == NAMES
    with pytest.raises(ValueError, match="columns|entries|expected 3"):
        m.value(np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"B\[1, 2\] is NaN"):
        m.value(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.nan]]))
    with pytest.raises(ValueError, match="2-D"):
        m.value(np.zeros(3))
    with pytest.raises(ValueError, match="tork|torque"):
        qsd.Measure.from_yaml("measure: dpp\nweights: { tork: 1.0 }\n", NAMES)


@pytest.mark.parametrize("div", ["div_dpp.yaml", "div_pairwise.yaml"])
def test_score_returns_what_qsd_score_prints(div):
    archive, config = DATA / "hand_built.jsonl", DATA / div
    cli = run_qsd("score", str(archive), "--diversity", str(config), "--format", "json", "--samples", "20")
    assert qsd.score(archive, config, samples=20) == cli
    cli2 = run_qsd(
        "score", str(archive), str(archive), "--diversity", str(config), "--format", "json",
        "--intervals", "4", "--reduce", "max", "--rmax", "60",
    )
    assert qsd.score([archive, archive], config, intervals=4, reduce="max", rmax=60.0) == cli2
    with pytest.raises(OSError):
        qsd.score(DATA / "no-such.jsonl", config)
    with pytest.raises(ValueError, match="reduce"):
        qsd.score(archive, config, reduce="median")
