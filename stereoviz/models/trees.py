"""An XGBoost tree ensemble evaluated in numpy: the per-frame fast path of the regressors.

Per frame the depth and size models see a handful of rows (one per object), where
``Booster.inplace_predict`` costs ~0.1-0.4 ms a call, most of it fixed overhead (Python wrapper,
proxy DMatrix, thread set-up). :func:`compile_booster` reads a trained booster's JSON once
(``save_raw("json")``) into flat node arrays; :meth:`CompiledTrees.predict` then walks every
tree for every row at once, one level per step (a few numpy operations on (N, trees) arrays).

XGBoost's rules, reproduced exactly: features are float32, a split goes left when ``value <
threshold``, a missing (NaN) value follows the node's default direction; the output of target
``k`` is ``base_score[k]`` plus the leaves of the trees whose ``tree_info`` is ``k``, summed in
float32 in boosting order (the order of the sum is what makes the result bit-identical to
XGBoost's CPU predictor, not merely close); for the regression objectives of
:data:`IDENTITY_OBJECTIVES` the output space is the margin space.

What it does not cover, so the caller keeps ``inplace_predict`` for it (:func:`compile_booster`
says why): boosters other than ``gbtree`` (``dart`` weighs trees, ``gblinear`` has none),
categorical splits, vector-leaf trees (``multi_strategy="multi_output_tree"``), objectives with
a link function (logistic, Poisson, ...). A compiled ensemble is also checked against the
booster on probe rows built from its own thresholds (each threshold, the float32 just below it,
NaN): any disagreement beyond 1e-5 relative means no fast path.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "IDENTITY_OBJECTIVES",
    "CompiledTrees",
    "UnsupportedModel",
    "compile_booster",
    "compile_model_json",
    "probe_rows",
]

#: Objectives whose prediction is the raw sum of leaves and base score (no link function).
IDENTITY_OBJECTIVES = frozenset(
    {"reg:squarederror", "reg:absoluteerror", "reg:pseudohubererror", "reg:quantileerror"}
)
#: Deeper trees are walked one level per step: past this the fast path stops being fast.
MAX_DEPTH = 64
#: Agreement required of the probe check, relative (and absolute, for outputs near zero).
PROBE_RTOL = 1e-5
PROBE_ATOL = 1e-7
MAX_PROBE_ROWS = 4096
#: Rows walked at once by :meth:`CompiledTrees.predict` (4096 x 400 trees: 13 MB per array).
CHUNK_ROWS = 4096


class UnsupportedModel(ValueError):
    """The model holds something :class:`CompiledTrees` does not evaluate (the message says
    what); predict with XGBoost instead."""


@dataclass(frozen=True, eq=False)
class CompiledTrees:
    """Flat arrays of every node of a ``gbtree`` ensemble, ``M`` nodes in all.

    Nodes are addressed by *doubled* global index ``2m`` so that a step is one addition:
    ``child[2m + go_right]`` is the doubled index of the next node (a leaf points to itself
    both ways). ``feature``, ``threshold``, ``default_right``, ``value``: (2M,) per doubled
    index (each node's entry repeated twice): split feature (int64; 0 at leaves), threshold
    (float32), missing values go right (bool), leaf value (float32; 0 at inner nodes).
    ``roots``: (T,) doubled index of each tree's root, trees ordered by target, boosting order
    within a target. ``base_score``: (K,) float32 per target; ``group_sizes``: trees per target
    (equal: one tree per target and round).
    ``depth``: the longest root-to-leaf path (steps a walk needs). ``num_feature``: F.
    """

    feature: np.ndarray
    threshold: np.ndarray
    default_right: np.ndarray
    value: np.ndarray
    child: np.ndarray
    roots: np.ndarray
    base_score: np.ndarray
    group_sizes: tuple[int, ...]
    depth: int
    num_feature: int

    @property
    def num_targets(self) -> int:
        return len(self.base_score)

    @property
    def num_trees(self) -> int:
        return len(self.roots)

    def leaves(self, x: np.ndarray) -> np.ndarray:
        """(N, T) doubled index of the leaf each row reaches in each tree; ``x`` (N, F)
        float32 (NaN: missing)."""
        n, f = x.shape
        flat = x.reshape(-1)
        row_start = (np.arange(n, dtype=np.int64) * f)[:, None]
        node = self.roots + np.zeros((n, 1), dtype=np.int64)
        missing = bool(np.isnan(flat).any())
        for _ in range(self.depth):
            v = flat[row_start + self.feature[node]]
            right = v >= self.threshold[node]  # NaN compares False: fixed below
            if missing:
                right = np.where(np.isnan(v), self.default_right[node], right)
            node = self.child[node + right]
        return node

    def predict(self, x: np.ndarray) -> np.ndarray:
        """What ``Booster.inplace_predict(x)`` returns: (N,) float32 for one target, else
        (N, K). ``x``: (N, F) features (cast to float32, as XGBoost does)."""
        x = np.ascontiguousarray(x, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != self.num_feature:
            raise ValueError(
                f"features: expected (N, {self.num_feature}) values, got shape {x.shape}"
            )
        if len(x) > CHUNK_ROWS:  # bounded temporaries: (rows, trees) int64 per step
            parts = [self.predict(x[i : i + CHUNK_ROWS]) for i in range(0, len(x), CHUNK_ROWS)]
            return np.concatenate(parts)
        n, k, size = len(x), self.num_targets, self.group_sizes[0]
        leaf = self.value[self.leaves(x)].reshape(n, k, size)  # targets in blocks
        # Sequential float32 sums, base score first, trees in boosting order, as XGBoost adds
        # them: cumsum is sequential (a plain sum is pairwise and differs in the last bits).
        terms = np.empty((n, k, size + 1), dtype=np.float32)
        terms[:, :, 0] = self.base_score
        terms[:, :, 1:] = leaf
        out = np.cumsum(terms, axis=2, dtype=np.float32)[:, :, -1]
        return out[:, 0] if k == 1 else out


def _base_score(raw: Any, num_targets: int) -> np.ndarray:
    # XGBoost >= 3 writes "[v0,v1,...]" (one per target); older versions one number.
    values = json.loads(raw) if isinstance(raw, str) else raw
    base = np.atleast_1d(np.asarray(values, dtype=np.float64)).astype(np.float32)
    if len(base) == 1 and num_targets > 1:
        base = np.repeat(base, num_targets)
    if len(base) != num_targets:
        raise UnsupportedModel(f"base_score: expected {num_targets} values, found {len(base)}")
    return base


def compile_model_json(doc: dict[str, Any]) -> CompiledTrees:
    """Compile a model from XGBoost's JSON document (``json.loads(booster.save_raw("json"))``).
    Raises :class:`UnsupportedModel` naming the first thing it does not evaluate."""
    try:
        learner = doc["learner"]
        params = learner["learner_model_param"]
        booster = learner["gradient_booster"]
        objective = learner["objective"]["name"]
    except (KeyError, TypeError) as exc:
        raise UnsupportedModel(f"not an XGBoost model document (no {exc})") from None
    if booster.get("name") != "gbtree":
        raise UnsupportedModel(f"booster {booster.get('name')!r} (only 'gbtree' is compiled)")
    if objective not in IDENTITY_OBJECTIVES:
        raise UnsupportedModel(f"objective {objective!r} (only identity-link regression)")
    if int(params.get("num_class", 0)) > 0:
        raise UnsupportedModel(f"a multi-class model ({params['num_class']} classes)")
    num_targets = max(int(params.get("num_target", 1)), 1)
    num_feature = int(params["num_feature"])
    base = _base_score(params["base_score"], num_targets)
    model = booster["model"]
    trees, info = model["trees"], [int(t) for t in model["tree_info"]]
    if len(trees) != len(info):
        raise UnsupportedModel(f"{len(trees)} trees but {len(info)} tree_info entries")
    if any(not 0 <= t < num_targets for t in info):
        raise UnsupportedModel(f"tree_info outside 0..{num_targets - 1}")
    if not trees:
        raise UnsupportedModel("no trees")

    if any(int(t["tree_param"].get("size_leaf_vector", 1)) > 1 for t in trees):
        raise UnsupportedModel("vector-leaf trees (multi_strategy='multi_output_tree')")
    # Targets in blocks, boosting order kept within each block (stable sort).
    order = sorted(range(len(trees)), key=lambda i: info[i])
    group_sizes = tuple(info.count(t) for t in range(num_targets))
    if len(set(group_sizes)) != 1:  # XGBoost grows one tree per target and round
        raise UnsupportedModel(f"unequal tree counts per target {group_sizes}")
    feature, threshold, dright, value, child, roots = [], [], [], [], [], []
    offset = 0
    for i in order:
        tree = trees[i]
        if any(int(s) != 0 for s in tree["split_type"]) or tree.get("categories_nodes"):
            raise UnsupportedModel(f"categorical splits (tree {i})")
        left = np.asarray(tree["left_children"], dtype=np.int64)
        right = np.asarray(tree["right_children"], dtype=np.int64)
        n = len(left)
        split = np.asarray(tree["split_indices"], dtype=np.int64)
        cond = np.asarray(tree["split_conditions"], dtype=np.float64).astype(np.float32)
        dleft = np.asarray(tree["default_left"], dtype=bool)
        if n == 0 or not (len(right) == len(split) == len(cond) == len(dleft) == n):
            raise UnsupportedModel(f"tree {i}: node arrays of unequal length")
        leaf = left < 0
        inner_children = np.concatenate([left[~leaf], right[~leaf]])
        if np.any((inner_children <= 0) | (inner_children >= n)):
            raise UnsupportedModel(f"tree {i}: child index outside 1..{n - 1}")
        if np.any(split[~leaf] < 0) or np.any(split[~leaf] >= num_feature):
            raise UnsupportedModel(f"tree {i}: split feature outside 0..{num_feature - 1}")
        own = np.arange(n, dtype=np.int64)
        lc = np.where(leaf, own, left) + offset
        rc = np.where(leaf, own, right) + offset
        roots.append(2 * offset)
        child.append(2 * np.stack([lc, rc], axis=1).reshape(-1))
        feature.append(np.where(leaf, 0, split))
        threshold.append(np.where(leaf, np.float32(0), cond))
        dright.append(~dleft & ~leaf)
        value.append(np.where(leaf, cond, np.float32(0)))  # a leaf's value is its "condition"
        offset += n

    def doubled(parts: list[np.ndarray], dtype: Any) -> np.ndarray:
        return np.repeat(np.concatenate(parts).astype(dtype), 2)

    child_all = np.concatenate(child)
    root_all = np.asarray(roots, dtype=np.int64)
    return CompiledTrees(
        feature=doubled(feature, np.int64),
        threshold=doubled(threshold, np.float32),
        default_right=doubled(dright, bool),
        value=doubled(value, np.float32),
        child=child_all,
        roots=root_all,
        base_score=base,
        group_sizes=group_sizes,
        depth=_depth(child_all, root_all),
        num_feature=num_feature,
    )


def _depth(child: np.ndarray, roots: np.ndarray) -> int:
    """Longest root-to-leaf path over all trees (doubled indices as in :class:`CompiledTrees`;
    a malformed tree with a cycle: unsupported)."""
    frontier = roots
    depth = 0
    while True:
        children = child[frontier[:, None] + np.array([0, 1])]
        inner = children[:, 0] != frontier  # leaves point to themselves
        if not inner.any():
            return depth
        depth += 1
        if depth > MAX_DEPTH:
            raise UnsupportedModel(f"trees deeper than {MAX_DEPTH} levels (or a cycle)")
        frontier = np.unique(children[inner].reshape(-1))


def probe_rows(trees: CompiledTrees, seed: int = 0) -> np.ndarray:
    """(P, F) float32 rows that exercise every split: each column runs through its feature's
    thresholds, the float32 just below each, NaN, ±inf and 0, in a per-column shuffled order (so
    the columns' combinations vary). At most :data:`MAX_PROBE_ROWS` rows."""
    rng = np.random.default_rng(seed)
    is_inner = trees.child[0::2] != np.arange(0, len(trees.child), 2)  # leaves: own index
    feats, thr = trees.feature[0::2][is_inner], trees.threshold[0::2][is_inner]
    columns = []
    for f in range(trees.num_feature):
        t = np.unique(thr[feats == f])
        below = np.nextafter(t, np.float32(-np.inf))
        extra = np.array([np.nan, np.inf, -np.inf, 0.0], dtype=np.float32)
        columns.append(np.concatenate([t, below, extra]).astype(np.float32))
    rows = min(max(len(c) for c in columns), MAX_PROBE_ROWS)
    out = np.empty((rows, trees.num_feature), dtype=np.float32)
    for f, c in enumerate(columns):
        out[:, f] = rng.permutation(np.resize(c, max(rows, len(c))))[:rows]
    return out


def compile_booster(booster: Any, *, check: bool = True) -> tuple[CompiledTrees | None, str]:
    """Compile an ``xgboost.Booster``: ``(trees, "numpy")``, or ``(None, why)`` when the model
    holds something not compiled (see the module docstring) or, with ``check``, when the
    compiled trees disagree with ``booster.inplace_predict`` on :func:`probe_rows`."""
    try:
        trees = compile_model_json(json.loads(bytes(booster.save_raw("json"))))
    except UnsupportedModel as exc:
        return None, f"xgboost: {exc}"
    if check:
        x = probe_rows(trees)
        ref = np.asarray(booster.inplace_predict(x, validate_features=False), dtype=np.float32)
        mine = trees.predict(x)
        if ref.shape != mine.shape or not np.allclose(
            mine, ref, rtol=PROBE_RTOL, atol=PROBE_ATOL, equal_nan=True
        ):
            worst = float(np.nanmax(np.abs(mine - ref))) if ref.shape == mine.shape else np.nan
            return None, (
                f"xgboost: numpy evaluation disagrees with XGBoost on probe rows "
                f"(shapes {mine.shape} vs {ref.shape}, largest difference {worst:.3g})"
            )
    return trees, "numpy"
