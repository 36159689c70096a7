"""The tuning loop knows no method: a toy random search, registered nowhere, runs through
:func:`jaxquad.tuning.loop.run` with its history rows, the choice on the validation plants,
the early stop on them and a resume, each checked against its own formula."""

import ast
import json
import math
import os
import pathlib

import numpy as np
from tiny_tuning import tiny_tune_raw

from jaxquad import portable
from jaxquad.spec.tune import parse_tune_spec
from jaxquad.spec.tune_options import Method
from jaxquad.tuning import loop
from jaxquad.tuning.objective import draw_plants, evaluate, initial_log_gains
from jaxquad.tuning.search.base import Row, Search, Told
from jaxquad.tuning.study import load_position, save_position

N = 4  # candidates per iteration


class RandomSearch(Search):
    """Random search in 10 lines: N log-uniform candidates an iteration, the row its best."""

    def __init__(self, spec, devices, progress, seed_shift=0):
        super().__init__("toy", patience=spec.options.patience)
        self.spec, self.g0, self.best, self.k = spec, initial_log_gains(spec), math.inf, 0
        self.train = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)

    def done(self, k, room):
        return k >= self.spec.options.steps

    def ask(self, room):
        rng = np.random.default_rng(100 * self.spec.sweep.seed + self.k)
        return self.g0 + rng.uniform(-1.0, 1.0, (N, len(self.g0)))

    def tell(self, k, candidates):
        values = evaluate(self.spec, portable.exp(candidates), self.train)
        i = int(np.argmin(values))
        self.best = min(self.best, float(values[i]))  # a state the rows read
        entry = dict(step=k, objective=self.best, true_objective=float(values[i]))
        entry.update(grad_norm=math.nan, eps=math.nan, step_scale=1.0, masked=None)
        entry["gains"] = portable.exp(candidates[i]).tolist()
        return Told([Row(candidates[i], entry)], N * self.spec.sweep.samples)

    def fallback(self):
        return self.g0

    def advance(self, k):
        self.k = k + 1

    def state(self):
        return {"best": self.best, "k": self.k}

    def load(self, state):
        self.best, self.k = state["best"], state["k"]


class FileStudy:
    """A study in one file: restores what it saved; raises after ``kill`` records."""

    def __init__(self, path, kill=None):
        self.path, self.kill, self.records = str(path), kill, 0

    def restore(self, templates, make_search, game):
        if not os.path.exists(self.path):
            return None
        return load_position(self.path, templates, make_search, game)

    def record(self, at, game):
        save_position(self.path, at, game)
        self.records += 1
        if self.records == self.kill:
            raise KeyboardInterrupt


def _spec(**tune):
    return parse_tune_spec(tiny_tune_raw(**tune))


def test_a_search_the_loop_never_heard_of_is_chosen_on_validation_and_resumes(tmp_path):
    spec = _spec(steps=4, patience=50)
    whole = loop.run(spec, RandomSearch, study=FileStudy(tmp_path / "whole.npz"))
    assert [e["step"] for e in whole.history] == [0, 1, 2, 3]
    # every row's val_score is its gains' true law on the validation plants
    validation = draw_plants(spec, spec.options.validation_plants, spec.validation_seed)
    gains = np.array([e["gains"] for e in whole.history])
    np.testing.assert_allclose(
        [e["val_score"] for e in whole.history], evaluate(spec, gains, validation), rtol=1e-12
    )
    # the result is the row of least val_score, not the best on the training plants
    best = int(np.argmin([e["val_score"] for e in whole.history]))
    np.testing.assert_allclose(whole.gains, gains[best], rtol=1e-12)
    # each iteration: N candidates on the training plants, its row on the validation ones
    V, P = spec.options.validation_plants, spec.sweep.samples
    assert whole.rollouts == 4 * (N * P + V)
    assert [m[0] for m in whole.marks] == [(k + 1) * (N * P + V) for k in range(4)]
    # killed after two iterations were saved; resumed to the same result
    cut = tmp_path / "cut.npz"
    try:
        loop.run(spec, RandomSearch, study=FileStudy(cut, kill=2))
    except KeyboardInterrupt:
        pass
    lines = []
    resumed = loop.run(spec, RandomSearch, progress=lines.append, study=FileStudy(cut))
    assert lines[0] == "resumed after iteration 1 of 4"
    np.testing.assert_array_equal(resumed.gains, whole.gains)
    # (as JSON: a row's NaN gradient norm is not equal to itself)
    assert json.dumps(resumed.history) == json.dumps(whole.history)
    assert resumed.rollouts == whole.rollouts


def test_the_loop_stops_the_toy_search_early_by_its_patience_on_the_validation_plants():
    m = 0.2
    spec = _spec(steps=12, patience=2, min_improvement=m)
    result = loop.run(spec, RandomSearch)
    val = [e["val_score"] for e in result.history]
    # the patience rule by hand: iterations since the best beat the reference by m
    stale, reference, counts = 0, math.inf, []
    for v in val:
        stale, reference = (0, v) if v < reference * (1 - m) else (stale + 1, reference)
        counts.append(stale)
    assert counts[-1] == 2 and max(counts[:-1]) < 2 and len(val) < 12


def test_the_loop_names_no_method():
    """No name or string of loop.py's code (docstrings aside) names a method: it finds the
    search of ``[tune] method`` in the registry only."""
    tree = ast.parse(pathlib.Path(loop.__file__).read_text())
    docs = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef))
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    words = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            words.append(node.id)
        elif isinstance(node, ast.Attribute):
            words.append(node.attr)
        elif isinstance(node, ast.alias):
            words.append(node.name)
        elif isinstance(node, ast.ImportFrom):
            words.append(node.module or "")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            if id(node) not in docs:
                words.append(node.value)
    assert "Method" not in words  # the enum itself
    text = " ".join(words).lower()
    for method in Method:
        for spelling in {method.value, method.value.replace("-", "_")}:
            assert spelling not in text, spelling
