"""qsd.check / Spec against the CLI: the same diagnostics, BDs and values, bit for bit."""

import math
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

import qsd
from conftest import ROOT, qsd_binary, run_qsd

SPECS = sorted((ROOT / "bd_specs").glob("*.bd"))
DIAG_FIXTURES = sorted((ROOT / "tests" / "fixtures" / "diagnostics").glob("*.bd"))


def _range(r):
    return [(-math.inf if r[0] is None else r[0]), (math.inf if r[1] is None else r[1])]


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.name)
def test_check_lists_what_qsd_check_lists(path):
    cli = run_qsd("check", "--format", "json", str(path))
    spec = qsd.check(path)
    assert [(b["name"], b["dim"], list(b["range"])) for b in spec.bds] == [
        (b["name"], b["dim"], _range(b["range"])) for b in cli["bds"]
    ]
    assert spec.accumulators == cli["accumulators"]
    assert spec.warnings == cli["diagnostics"]
    assert set(spec.used_streams) <= set(spec.streams)


@pytest.mark.parametrize("path", DIAG_FIXTURES, ids=lambda p: p.name)
def test_spec_error_carries_the_diagnostics_of_qsd_check(path, monkeypatch):
    monkeypatch.chdir(ROOT)
    rel = str(path.relative_to(ROOT))
    out = subprocess.run(
        [str(qsd_binary()), "check", "--format", "json", rel], capture_output=True, text=True
    )
    cli = __import__("json").loads(out.stdout)
    if cli["ok"]:
        assert qsd.check(rel).warnings == cli["diagnostics"]
        return
    with pytest.raises(qsd.SpecError) as e:
        qsd.check(rel)
    assert e.value.diagnostics == cli["diagnostics"]
    assert e.value.file == rel
    human = subprocess.run([str(qsd_binary()), "check", rel], capture_output=True, text=True)
    assert str(e.value) == human.stderr.rstrip("\n")


def test_source_text_and_schema_argument():
    spec = qsd.check("env cartpole\nbd drift = mean(x)\n", schema="cartpole")
    assert spec.file == "<string>" and spec.schema == "cartpole"
    assert spec.columns == ["drift"]
    with pytest.raises(ValueError, match="not `atari`"):
        qsd.check("env cartpole\nbd drift = mean(x)\n", schema="atari")
    inline = "streams { x: number in [-4.8, 4.8] }\nbd drift = mean(x)\n"
    assert qsd.check(inline, schema="cartpole").schema == "<inline>"
    with pytest.raises(ValueError, match="declared"):
        qsd.check("streams { x: bool }\nbd f = count(x) / len\n", schema="cartpole")
    with pytest.raises(qsd.SpecError) as e:
        qsd.check("env cartpole\nbd drift = mean(xx)\n")
    assert e.value.diagnostics[0]["line"] == 2
    with pytest.raises(OSError):
        qsd.check(Path("no/such/spec.bd"))


def _npz_arrays(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def test_evaluate_equals_qsd_eval_on_the_atari_fixture():
    spec_path = ROOT / "bd_specs" / "atari.bd"
    traj = ROOT / "tests" / "data" / "atari_eval.npz"
    cli = run_qsd("eval", str(spec_path), str(traj), "--format", "json")
    spec = qsd.check(spec_path)
    arrays = _npz_arrays(traj)
    lengths = arrays.pop("episode_lengths")
    got = spec.evaluate(arrays, lengths)
    assert got.dtype == np.float64 and got.shape == (len(lengths), len(cli["bds"]))
    assert spec.columns == cli["bds"]
    assert got.tolist() == cli["episodes"]  # exact: JSON floats round-trip
    assert spec.evaluate_file(traj).tolist() == cli["episodes"]


def random_trajectory(spec, rng, episodes=5, dtypes=False, lengths=None):
    """Random streams inside the schema's bounds (and ids), episodes of 1..60 steps."""
    if lengths is None:
        lengths = rng.integers(1, 60, size=episodes)
    lengths = np.asarray(lengths)
    total = int(lengths.sum())
    arrays = {}
    for name, s in spec.streams.items():
        if "names" in s:
            ids = rng.integers(0, len(s["names"]), size=total)
            arrays[name] = ids.astype(np.int32 if dtypes else np.int64)
        elif s["type"] == "bool":
            arrays[name] = rng.random(total) < 0.3
        else:
            lo, hi = s["bounds"] if s["bounds"] else (-3.0, 3.0)
            shape = (total, s["width"]) if s["type"].startswith("vector") else (total,)
            x = rng.uniform(lo, hi, size=shape)
            arrays[name] = x.astype(np.float32) if dtypes else x
    return arrays, lengths


@pytest.mark.parametrize(
    "name", ["cartpole.bd", "tunnel.bd", "torque.bd", "hopper.bd", "random_actions.bd", "tunnel_style.bd"]
)
@pytest.mark.parametrize("dtypes", [False, True], ids=["native", "converted"])
def test_evaluate_equals_qsd_eval_on_random_trajectories(name, dtypes, tmp_path):
    spec = qsd.check(ROOT / "bd_specs" / name)
    arrays, lengths = random_trajectory(spec, np.random.default_rng(7), dtypes=dtypes)
    traj = tmp_path / "traj.npz"
    np.savez(traj, episode_lengths=lengths, **arrays)
    cli = run_qsd("eval", str(ROOT / "bd_specs" / name), str(traj), "--format", "json")
    assert spec.evaluate(arrays, lengths).tolist() == cli["episodes"]
    # Fortran order and strided views are read (copied once) just the same.
    odd = {k: np.asfortranarray(v) if v.ndim == 2 else v[::-1][::-1] for k, v in arrays.items()}
    assert spec.evaluate(odd, list(lengths)).tolist() == cli["episodes"]


@pytest.mark.parametrize("name", ["cartpole.bd", "tunnel.bd", "torque.bd", "atari.bd", "hopper.bd"])
def test_encoder_finalize_equals_evaluate(name):
    spec = qsd.check(ROOT / "bd_specs" / name)
    # Episodes long enough that atari.bd's logs see every direction.
    lengths = np.random.default_rng(3).integers(150, 300, size=6)
    arrays, lengths = random_trajectory(spec, np.random.default_rng(3), lengths=lengths)
    expected = spec.evaluate(arrays, lengths)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    enc = spec.encoder(len(lengths), horizon=300)
    for t in range(int(lengths.max())):
        live = t < lengths
        rows = np.where(live, starts + t, starts)  # ended episodes: any row, masked out
        enc.update({k: arrays[k][rows] for k in spec.used_streams}, mask=live)
        f = enc.features()
        assert f.shape == (len(lengths), enc.num_features) and f.dtype == np.float32
        assert np.isfinite(f).all()
    assert enc.steps == list(lengths)
    assert enc.finalize().tolist() == expected.tolist()  # bit for bit
    assert enc.finalize(2).tolist() == expected[2].tolist()
    enc.reset([True] + [False] * (len(lengths) - 1))
    assert enc.steps[0] == 0
    with pytest.raises(qsd.TrajError, match="env 0"):
        enc.bd_so_far()


def test_bad_input_names_stream_and_episode():
    spec = qsd.check(ROOT / "bd_specs" / "cartpole.bd")
    arrays, lengths = random_trajectory(spec, np.random.default_rng(1), lengths=[10, 12, 8])

    def expect(match, arrays=arrays, lengths=lengths, **attrs):
        with pytest.raises(qsd.TrajError, match=match) as e:
            spec.evaluate(arrays, lengths)
        for k, v in attrs.items():
            assert getattr(e.value, k) == v, (k, e.value)
        assert isinstance(e.value, ValueError)

    expect("missing stream `x`", {k: v for k, v in arrays.items() if k != "x"}, stream="x")
    expect("`action` has dtype float64", {**arrays, "action": arrays["action"].astype(float)}, stream="action")
    expect("`x` has shape", {**arrays, "x": np.stack([arrays["x"]] * 2, axis=1)}, stream="x")
    expect("sum to", lengths=list(lengths[:-1]), stream="action")
    expect("episode 1 is empty", lengths=[lengths[0], 0, lengths[1] + lengths[2]], episode=1)
    expect("at least 1", lengths=[lengths[0], -1, lengths[1] + lengths[2] + 1])
    bad = arrays["x"].copy()
    bad[lengths[0] + 3] = np.nan
    expect("episode 1, step 3: `x` is NaN", {**arrays, "x": bad}, stream="x", episode=1, step=3)
    ids = arrays["action"].copy()
    ids[lengths[0] + lengths[1]] = 7
    expect("episode 2, step 0: `action` id 7", {**arrays, "action": ids}, stream="action", episode=2)
    with pytest.raises(qsd.TrajError, match="not an array|dtype"):
        spec.evaluate({**arrays, "x": ["a"] * len(bad)}, lengths)


# `y` is in the schema but no BD reads it.
CHECKED_SPEC = """streams { x: number
 v: vector(2)
 y: number
 act: discrete { A, B, C }
 up: bool }
bd m = mean(x where up)
bd c = count(act == B) / len
bd s = sum(v[1])
"""


def _checked_trajectory(rng, lengths):
    n = sum(lengths)
    return {
        "x": rng.uniform(-1, 1, n),
        "v": rng.uniform(-1, 1, (n, 2)),
        "y": rng.uniform(-1, 1, n),
        "act": rng.integers(0, 3, n),
        "up": np.ones(n, dtype=np.int64),
    }


def _cli_error(tmp_path, arrays, lengths):
    """What `qsd eval` says of the same arrays written as an NPZ file."""
    (tmp_path / "s.bd").write_text(CHECKED_SPEC)
    np.savez(tmp_path / "t.npz", **arrays, episode_lengths=np.array(lengths))
    out = subprocess.run(
        [str(qsd_binary()), "eval", str(tmp_path / "s.bd"), str(tmp_path / "t.npz")],
        capture_output=True, text=True,
    )
    return out.returncode, out.stderr.strip().removeprefix(f"error: {tmp_path / 't.npz'}: ")


@pytest.mark.parametrize(
    "stream, row, value, where",
    [
        ("x", 13, np.nan, "episode 1, step 3: `x` is NaN"),
        ("x", 29, -np.inf, "episode 2, step 7: `x` is -inf"),
        ("v", 4, np.inf, "episode 0, step 4: `v`[1] is inf"),
        ("act", 10, 3, "episode 1, step 0: `act` id 3 is outside"),
        ("act", 0, -1, "episode 0, step 0: `act` id -1"),
        ("up", 31, 2, "episode 2, step 9: bool stream `up` has value 2"),
    ],
)
def test_a_bad_value_in_a_stream_the_spec_reads_raises_what_qsd_eval_says(
    tmp_path, stream, row, value, where
):
    spec = qsd.check(CHECKED_SPEC)
    lengths = [10, 12, 10]
    arrays = _checked_trajectory(np.random.default_rng(3), lengths)
    if stream == "v":
        arrays["v"][row, 1] = value
    else:
        arrays[stream][row] = value
    with pytest.raises(qsd.TrajError) as e:
        spec.evaluate(arrays, lengths)
    assert where in str(e.value)
    rc, cli = _cli_error(tmp_path, arrays, lengths)
    assert rc != 0 and str(e.value) == f"streams: {cli}"
    episode, step = (int(w.split()[-1]) for w in where.split(":")[0].split(","))
    assert (e.value.stream, e.value.episode, e.value.step) == (stream, episode, step)


def test_a_bad_value_in_a_stream_the_spec_does_not_read_is_ignored_as_by_qsd_eval(tmp_path):
    spec = qsd.check(CHECKED_SPEC)
    assert "y" not in spec.used_streams
    lengths = [10, 12, 10]
    arrays = _checked_trajectory(np.random.default_rng(4), lengths)
    expected = spec.evaluate(arrays, lengths)
    arrays["y"][5] = np.nan
    assert spec.evaluate(arrays, lengths).tolist() == expected.tolist()
    rc, _ = _cli_error(tmp_path, arrays, lengths)
    assert rc == 0
    assert spec.evaluate_file(tmp_path / "t.npz").tolist() == expected.tolist()


def test_the_first_bad_stream_in_read_order_wins_over_later_ones_and_bd_errors(tmp_path):
    spec = qsd.check(CHECKED_SPEC)
    lengths = [10, 12, 10]
    arrays = _checked_trajectory(np.random.default_rng(5), lengths)
    arrays["up"][:10] = 0  # episode 0 has no `up` step: `m` cannot be computed there
    with pytest.raises(qsd.EvalError):
        spec.evaluate(arrays, lengths)
    order = spec.used_streams
    first, second = order[0], order[-1]
    bad = {"x": np.nan, "act": 7, "up": 2}
    arrays[second][31] = bad.get(second, np.nan)
    arrays[first][20] = bad.get(first, np.nan)
    with pytest.raises(qsd.TrajError) as e:
        spec.evaluate(arrays, lengths)
    assert (e.value.stream, e.value.episode) == (first, 1)
    rc, cli = _cli_error(tmp_path, arrays, lengths)
    assert rc != 0 and str(e.value) == f"streams: {cli}"


def test_evaluate_takes_any_mapping_and_bools_as_0_1_ints(tmp_path):
    src = "streams { x: number\n up: bool }\nbd f = count(up) / len\nbd m = mean(x where up)\n"
    spec = qsd.check(src)
    rng = np.random.default_rng(5)
    lengths = [7, 9]
    x, up = rng.uniform(-1, 1, 16), rng.random(16) < 0.5
    up[[0, 7]] = True
    expected = spec.evaluate({"x": x, "up": up}, lengths)
    # numpy.load's NpzFile (a Mapping, not a dict), as qsd eval reads the same file
    np.savez(tmp_path / "t.npz", x=x, up=up.astype(np.int64), episode_lengths=lengths)
    with np.load(tmp_path / "t.npz") as z:
        assert spec.evaluate(z, z["episode_lengths"]).tolist() == expected.tolist()
    assert spec.evaluate_file(tmp_path / "t.npz").tolist() == expected.tolist()
    # 0/1 integers of any integer dtype for a bool stream
    for dtype in (np.int64, np.int8, np.uint8):
        assert spec.evaluate({"x": x, "up": up.astype(dtype)}, lengths).tolist() == expected.tolist()
    enc = spec.encoder(1)
    enc.update({"x": x[:1], "up": np.array([1])})
    bad = up.astype(np.int64)
    bad[9] = 2
    with pytest.raises(qsd.TrajError, match="episode 1, step 2: bool stream `up` has value 2") as e:
        spec.evaluate({"x": x, "up": bad}, lengths)
    assert (e.value.stream, e.value.episode, e.value.step) == ("up", 1, 2)
    with pytest.raises(qsd.TrajError, match="env 0: bool stream `up` has value 2"):
        enc.update({"x": x[:1], "up": np.array([2])})
    with pytest.raises(TypeError, match="streams must be a mapping"):
        spec.evaluate([("x", x)], lengths)


def test_a_bd_that_cannot_be_computed_raises_eval_error():
    spec = qsd.check("streams { x: number }\nbd m = mean(x where x > 100)\n")
    with pytest.raises(qsd.EvalError) as e:
        spec.evaluate({"x": np.array([1.0, 200.0, 2.0])}, [1, 1, 1])
    assert e.value.episode == 0 and e.value.code == "bd::no-steps"
    assert "selected no step" in str(e.value)


def test_a_rust_panic_arrives_as_internal_error():
    with pytest.raises(qsd.InternalError, match="deliberate panic"):
        qsd._qsd._panic_inside_guard()
    assert qsd.check("streams { x: number }\nbd m = mean(x)\n")  # the interpreter lives on


def test_evaluate_releases_the_gil():
    spec = qsd.check(ROOT / "bd_specs" / "cartpole.bd")
    arrays, lengths = random_trajectory(spec, np.random.default_rng(0), episodes=40)
    reps = max(1, 400_000 // int(lengths.sum()))
    arrays = {k: np.concatenate([v] * reps) for k, v in arrays.items()}
    lengths = np.tile(lengths, reps)
    counter, stop = [0], threading.Event()

    def spin():
        while not stop.is_set():
            counter[0] += 1

    th = threading.Thread(target=spin)
    th.start()
    try:
        before = counter[0]
        spec.evaluate(arrays, lengths)
        during = counter[0] - before
    finally:
        stop.set()
        th.join()
    # With the GIL held the spinning thread could not run during the call at all.
    assert during > 1000, during


def test_the_module_docstring_example_runs():
    import doctest

    assert doctest.testmod(qsd).failed == 0
