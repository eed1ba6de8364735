"""Stepwise multiple linear regression over a candidate term library (spec 04 §4.3, thesis §3.3, [93]).

The thesis expresses each identified Wiebe parameter as a multiple linear regression on operating and
control variables, the functional form chosen by a step-wise method, and reports coefficients and the
correlation index R between predicted and optimal values (Table 3.2). This module provides:

* :func:`term_library` / :func:`build_terms` - candidate regressors from named variables: the variables,
  their squares, inverses, pairwise products, chosen powers, and custom terms.
* :func:`ols` - ordinary least squares with intercept: coefficients, standard errors
  s * sqrt(diag((X'X)^-1)), t statistics and two-sided p-values (Student t, dof = n - k), residual
  standard error s, R^2 = 1 - RSS/TSS, adjusted R^2 = 1 - (1 - R^2)(n - 1)/(n - k), R = corr(y, y_hat)
  (= sqrt(R^2) with an intercept), AIC = n ln(RSS/n) + 2k, BIC = n ln(RSS/n) + k ln n.
* :func:`stepwise` - forward, backward or bidirectional selection. With ``criterion="p"`` a term enters
  when the partial F-test of adding it has p < ``p_enter`` (F = (RSS_0 - RSS_1) / (RSS_1/(n - k_1)),
  F(1, n - k_1); the smallest p enters first) and leaves when its p > ``p_remove`` in the current model
  (``p_remove >= p_enter`` prevents cycling); ``correction="bonferroni"`` divides p_enter by the number
  of candidates still outside the model. With ``"aic"``/``"bic"`` the move that lowers the
  criterion most is taken until none does. Terms that would make the design numerically rank-deficient
  are skipped.
* :func:`regression_table` / :func:`to_markdown` - a report like the thesis' Table 3.2.

p-values use the regularised incomplete beta function (:func:`betainc`, continued fraction):
P(|T_nu| > t) = I_{nu/(nu + t^2)}(nu/2, 1/2) and P(F_{d1,d2} > f) = I_{d2/(d2 + d1 f)}(d2/2, d1/2).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd

from jturbo.errors import JturboError

#: reciprocal condition number below which a design counts as rank-deficient
RCOND = 1e-10


# --- distributions ---------------------------------------------------------------------------------------


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz, Numerical Recipes §6.4)."""
    tiny, eps = 1e-300, 1e-15
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 500):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        de = d * c
        h *= de
        if abs(de - 1.0) < eps:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """Regularised incomplete beta function I_x(a, b) for a, b > 0, 0 <= x <= 1."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    lbt = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(lbt) * _betacf(a, b, x) / a
    return 1.0 - math.exp(lbt) * _betacf(b, a, 1.0 - x) / b


def t_sf_two_sided(t, dof):
    """P(|T| > |t|) for Student's t with ``dof`` degrees of freedom (elementwise)."""
    t = np.asarray(t, float)
    out = [betainc(dof / 2.0, 0.5, dof / (dof + v * v)) if np.isfinite(v) else 0.0 for v in t.ravel()]
    return np.asarray(out).reshape(t.shape)


def f_sf(f, d1, d2):
    """P(F > f) for the F(d1, d2) distribution."""
    f = max(float(f), 0.0)
    if not np.isfinite(f):
        return 0.0
    return betainc(d2 / 2.0, d1 / 2.0, d2 / (d2 + d1 * f))


# --- candidate terms ---------------------------------------------------------------------------------------


def term_library(variables, *, squares: bool = True, inverses: bool = True, products: bool = True,
                 powers=(), centers: dict | None = None, custom: dict[str, Callable] | None = None
                 ) -> dict[str, Callable]:
    """Named candidate terms: ``v``, ``v^2``, ``1/v``, ``v*w`` (pairs), ``v^q`` for q in ``powers``, plus
    ``custom`` (name -> function of the DataFrame). Each value is a function DataFrame -> array.

    ``centers`` (variable -> value, e.g. the sample means): squares and products are then formed from
    the centred variables (named ``v_c^2`` and ``v_c*w_c``), which removes most of their collinearity
    with the main effects (an uncentred v*w is nearly proportional to v when w varies little).
    """
    lib: dict[str, Callable] = {}
    cen = {} if centers is None else {v: float(centers[v]) for v in variables}

    def col(d, v):
        return np.asarray(d[v], float) - cen.get(v, 0.0)

    def tag(v):
        return f"{v}_c" if v in cen else v

    for v in variables:
        lib[v] = lambda d, v=v: np.asarray(d[v], float)
    if squares:
        for v in variables:
            lib[f"{tag(v)}^2"] = lambda d, v=v: col(d, v) ** 2
    for q in powers:
        for v in variables:
            lib[f"{v}^{q:g}"] = lambda d, v=v, q=q: np.asarray(d[v], float) ** q
    if inverses:
        for v in variables:
            lib[f"1/{v}"] = lambda d, v=v: 1.0 / np.asarray(d[v], float)
    if products:
        for v, w in itertools.combinations(variables, 2):
            lib[f"{tag(v)}*{tag(w)}"] = lambda d, v=v, w=w: col(d, v) * col(d, w)
    for name, fn in (custom or {}).items():
        lib[name] = fn
    return lib


def build_terms(data: pd.DataFrame, library: dict[str, Callable]) -> pd.DataFrame:
    """Evaluate the library on ``data``: one column per candidate term (non-finite columns are an error)."""
    cols = {}
    for name, fn in library.items():
        try:
            with np.errstate(divide="ignore", invalid="ignore"):
                col = np.asarray(fn(data), float)
        except KeyError as e:
            raise JturboError(f"candidate term '{name}' needs the variable {e} which the data lack") from None
        if col.shape != (len(data),):
            raise JturboError(f"candidate term '{name}' gives shape {col.shape}, expected ({len(data)},)")
        if not np.all(np.isfinite(col)):
            bad = int(np.flatnonzero(~np.isfinite(col))[0])
            raise JturboError(f"candidate term '{name}' is not finite at row {bad} (e.g. 1/0)")
        cols[name] = col
    return pd.DataFrame(cols, index=data.index)


# --- ordinary least squares -----------------------------------------------------------------------------


@dataclass(frozen=True)
class OLSResult:
    """A fitted linear model y = b0 + sum_j b_j X_j (see the module docstring for the statistics)."""

    terms: tuple[str, ...]               # regressors (without the intercept)
    coef: np.ndarray                     # (k,) intercept first
    stderr: np.ndarray
    tvalue: np.ndarray
    pvalue: np.ndarray
    rss: float
    tss: float
    n: int
    sigma: float
    r2: float
    r2_adj: float
    r: float
    aic: float
    bic: float
    fitted: np.ndarray
    residuals: np.ndarray

    @property
    def k(self) -> int:
        return self.coef.size

    @property
    def names(self) -> tuple[str, ...]:
        return ("(intercept)",) + tuple(self.terms)

    def coefficients(self) -> pd.DataFrame:
        return pd.DataFrame({"coef": self.coef, "std_err": self.stderr, "t": self.tvalue, "p": self.pvalue},
                            index=list(self.names))

    def predict(self, X: pd.DataFrame) -> np.ndarray:
        A = np.column_stack([np.ones(len(X))] + [np.asarray(X[t], float) for t in self.terms])
        return A @ self.coef


def _design(X: pd.DataFrame, terms) -> np.ndarray:
    return np.column_stack([np.ones(len(X))] + [np.asarray(X[t], float) for t in terms])


def _rank_ok(A: np.ndarray) -> bool:
    s = np.linalg.svd(A / np.maximum(np.linalg.norm(A, axis=0), 1e-300), compute_uv=False)
    return s[-1] > RCOND * s[0]


def ols(X: pd.DataFrame, y, terms=None) -> OLSResult:
    """OLS of ``y`` on the columns ``terms`` of ``X`` (all columns by default) plus an intercept."""
    terms = tuple(X.columns) if terms is None else tuple(terms)
    y = np.asarray(y, float)
    A = _design(X, terms)
    n, k = A.shape
    if n <= k:
        raise JturboError(f"OLS needs more observations ({n}) than coefficients ({k})")
    if not _rank_ok(A):
        raise JturboError(f"OLS design with terms {list(terms)} is rank-deficient")
    scale = np.linalg.norm(A, axis=0)
    As = A / scale
    Q, R = np.linalg.qr(As)
    bs = np.linalg.solve(R, Q.T @ y)
    coef = bs / scale
    fitted = A @ coef
    res = y - fitted
    rss = float(res @ res)
    tss = float(np.sum((y - y.mean()) ** 2))
    dof = n - k
    s2 = rss / dof
    Rinv = np.linalg.inv(R)
    cov = s2 * (Rinv @ Rinv.T) / np.outer(scale, scale)
    se = np.sqrt(np.diag(cov))
    with np.errstate(divide="ignore", invalid="ignore"):
        tv = np.where(se > 0, coef / se, np.inf)
    pv = t_sf_two_sided(tv, dof)
    r2 = 1.0 - rss / tss if tss > 0 else 1.0
    r2a = 1.0 - (1.0 - r2) * (n - 1) / dof
    r = float(np.corrcoef(y, fitted)[0, 1]) if np.std(fitted) > 0 else 0.0
    ll = n * np.log(max(rss, 1e-300) / n)
    return OLSResult(terms, coef, se, tv, pv, rss, tss, n, float(np.sqrt(s2)), float(r2), float(r2a), r,
                     float(ll + 2 * k), float(ll + k * np.log(n)), fitted, res)


# --- stepwise selection -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StepwiseResult:
    """Selected model and the path that led to it (``history``: (action, term, statistic) per step)."""

    response: str
    model: OLSResult
    history: tuple[tuple[str, str, float], ...]
    criterion: str
    direction: str
    candidates: tuple[str, ...] = field(default_factory=tuple)

    @property
    def terms(self) -> tuple[str, ...]:
        return self.model.terms

    def coefficients(self) -> pd.DataFrame:
        return self.model.coefficients()

    def summary(self) -> dict:
        m = self.model
        return {"response": self.response, "terms": list(m.terms), "R": m.r, "R2": m.r2, "R2_adj": m.r2_adj,
                "sigma": m.sigma, "n": m.n, "aic": m.aic, "bic": m.bic}


def _score(model: OLSResult, criterion: str) -> float:
    return model.aic if criterion == "aic" else model.bic


def stepwise(X: pd.DataFrame, y, *, response: str = "y", direction: str = "both", criterion: str = "p",
             p_enter: float = 0.05, p_remove: float = 0.10, correction: str = "none", include=(),
             swaps: bool = True, max_steps: int = 100) -> StepwiseResult:
    """Stepwise selection of the columns of ``X`` (candidate terms) for ``y`` (module docstring).

    Args:
        direction: ``"forward"`` (start empty, only add), ``"backward"`` (start with all candidates,
            only remove) or ``"both"`` (start empty; after every addition, remove what became
            insignificant).
        criterion: ``"p"`` (partial F / t-test p-values), ``"aic"`` or ``"bic"``.
        correction: ``"none"`` or ``"bonferroni"``: a term enters only if its p < p_enter / m, m = the
            number of candidates outside the model (controls the chance of admitting *any* spurious term
            when the library is large; the removal threshold stays ``p_remove``).
        include: terms forced into every model.
        swaps: after the stepwise moves converge, try replacing one selected term by one candidate
            (sequential replacement, Miller 2002 §3.4); the best RSS-lowering swap is taken and the
            stepwise moves resume, until no swap helps. This repairs the classic failure where an early
            proxy (e.g. ``rpm``) holds the place of the true term (``1/rpm``) and drags in a correction
            (``rpm^2``) that the true term makes unnecessary. When no swap lowers the RSS, a 2-for-1
            replacement (two selected terms by one candidate) is taken if it lowers the BIC.
    """
    if direction not in ("forward", "backward", "both"):
        raise JturboError(f"direction must be 'forward', 'backward' or 'both', got {direction!r}")
    if criterion not in ("p", "aic", "bic"):
        raise JturboError(f"criterion must be 'p', 'aic' or 'bic', got {criterion!r}")
    if correction not in ("none", "bonferroni"):
        raise JturboError(f"correction must be 'none' or 'bonferroni', got {correction!r}")
    if criterion == "p" and p_remove < p_enter:
        raise JturboError(f"p_remove ({p_remove}) must be >= p_enter ({p_enter}) or terms can cycle")
    y = np.asarray(y, float)
    if y.shape != (len(X),):
        raise JturboError(f"response has shape {y.shape}, expected ({len(X)},)")
    if not np.all(np.isfinite(y)):
        raise JturboError(f"response '{response}' has non-finite values")
    cands = tuple(X.columns)
    for t in include:
        if t not in cands:
            raise JturboError(f"forced term '{t}' is not a candidate")
    current = list(include) if direction != "backward" else list(cands)
    if direction == "backward":
        while not _rank_ok(_design(X, current)) or len(X) <= len(current) + 1:
            # drop the most collinear free term until the full model is estimable
            free = [t for t in current if t not in include]
            if not free:
                raise JturboError("backward elimination: the full model is not estimable")
            current.remove(free[-1])
    history: list[tuple[str, str, float]] = []
    model = ols(X, y, current)

    def enter_threshold():
        outside = [t for t in cands if t not in current]
        return p_enter / max(len(outside), 1) if correction == "bonferroni" else p_enter

    def try_add():
        best = None
        threshold = enter_threshold()
        for t in cands:
            if t in current:
                continue
            trial = current + [t]
            A = _design(X, trial)
            if len(y) <= A.shape[1] + 1 or not _rank_ok(A):
                continue
            m1 = ols(X, y, trial)
            if criterion == "p":
                d2 = m1.n - m1.k
                F = (model.rss - m1.rss) / (m1.rss / d2) if m1.rss > 0 else np.inf
                stat = float(f_sf(F, 1, d2))
                if stat < threshold and (best is None or stat < best[1]):
                    best = (t, stat, m1)
            else:
                stat = _score(m1, criterion)
                if stat < _score(model, criterion) and (best is None or stat < best[1]):
                    best = (t, stat, m1)
        return best

    def try_remove():
        worst = None
        free = [t for t in current if t not in include]
        for t in free:
            if criterion == "p":
                stat = float(model.pvalue[1 + current.index(t)])
                if stat > p_remove and (worst is None or stat > worst[1]):
                    worst = (t, stat, None)
            else:
                m1 = ols(X, y, [u for u in current if u != t])
                stat = _score(m1, criterion)
                if stat < _score(model, criterion) and (worst is None or stat < worst[1]):
                    worst = (t, stat, m1)
        return worst

    def try_swap():
        best = None
        free = [t for t in current if t not in include]
        for i in free:
            for t in cands:
                if t in current:
                    continue
                trial = [t if u == i else u for u in current]
                if not _rank_ok(_design(X, trial)):
                    continue
                m1 = ols(X, y, trial)
                if criterion == "p" and m1.pvalue[1 + trial.index(t)] >= enter_threshold():
                    continue  # the incoming term must itself pass the entry test
                if m1.rss < model.rss * (1.0 - 1e-9) and (best is None or m1.rss < best[2].rss):
                    best = (i, t, m1)
        return best

    def try_merge():
        """Replace two selected terms by one candidate when that lowers the BIC (a 2-for-1 move)."""
        best = None
        free = [t for t in current if t not in include]
        for i, j in itertools.combinations(free, 2):
            base = [u for u in current if u not in (i, j)]
            for t in cands:
                if t in current:
                    continue
                trial = base + [t]
                if not _rank_ok(_design(X, trial)):
                    continue
                m1 = ols(X, y, trial)
                if m1.bic < model.bic and (best is None or m1.bic < best[3].bic):
                    best = (i, j, t, m1)
        return best

    for _ in range(max_steps):
        changed = False
        if direction in ("forward", "both"):
            add = try_add()
            if add is not None:
                current.append(add[0])
                model = add[2]
                history.append(("add", add[0], add[1]))
                changed = True
        if direction in ("backward", "both"):
            while True:
                rem = try_remove()
                if rem is None:
                    break
                current.remove(rem[0])
                model = rem[2] if rem[2] is not None else ols(X, y, current)
                history.append(("remove", rem[0], rem[1]))
                changed = True
                if direction == "both":
                    break
        if not changed and swaps and direction != "backward":
            sw = try_swap()
            if sw is not None:
                current[current.index(sw[0])] = sw[1]
                model = sw[2]
                history.append(("swap", f"{sw[0]} -> {sw[1]}", sw[2].rss))
                changed = True
            else:
                mg = try_merge()
                if mg is not None:
                    current = [u for u in current if u not in (mg[0], mg[1])] + [mg[2]]
                    model = mg[3]
                    history.append(("merge", f"{mg[0]} + {mg[1]} -> {mg[2]}", mg[3].bic))
                    changed = True
        if not changed:
            break
    return StepwiseResult(response, model, tuple(history), criterion, direction, cands)


# --- reports -------------------------------------------------------------------------------------------------


def regression_table(results, *, digits: int = 4) -> pd.DataFrame:
    """A table like the thesis' Table 3.2: one row per response, coefficients k1 (intercept), k2, ... with the
    term each multiplies, and R, R^2, adjusted R^2, n."""
    rows = []
    kmax = max(r.model.k for r in results)
    for r in results:
        m = r.model
        row = {"parameter": r.response}
        for j in range(kmax):
            if j < m.k:
                row[f"k{j + 1}"] = float(m.coef[j])
                row[f"k{j + 1}_term"] = m.names[j] if j else "1"
                row[f"k{j + 1}_se"] = float(m.stderr[j])
            else:
                row[f"k{j + 1}"] = np.nan
                row[f"k{j + 1}_term"] = ""
                row[f"k{j + 1}_se"] = np.nan
        row.update({"R": m.r, "R2": m.r2, "R2_adj": m.r2_adj, "n": m.n})
        rows.append(row)
    return pd.DataFrame(rows).set_index("parameter")


def _fmt(v, digits):
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return ""
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{v:.{digits}g}"


def to_markdown(table: pd.DataFrame, *, digits: int = 4) -> str:
    """Markdown rendering of :func:`regression_table` (coefficients shown as ``value ± se [term]``)."""
    kcols = sorted({c.split("_")[0] for c in table.columns if c.startswith("k")}, key=lambda s: int(s[1:]))
    head = ["parameter"] + kcols + ["R", "R²", "R²_adj", "n"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, row in table.iterrows():
        cells = [str(name)]
        for k in kcols:
            v = row[k]
            cells.append("" if not np.isfinite(v) else
                         f"{_fmt(float(v), digits)} ± {_fmt(float(row[k + '_se']), 2)} [{row[k + '_term']}]")
        cells += [_fmt(float(row["R"]), digits), _fmt(float(row["R2"]), digits), _fmt(float(row["R2_adj"]), digits),
                  _fmt(int(row["n"]), digits)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def coefficient_report(result: StepwiseResult, *, digits: int = 4) -> str:
    """Markdown table of one selected model's coefficients with standard errors, t and p."""
    df = result.coefficients()
    lines = [f"**{result.response}** (R = {result.model.r:.4f}, R² = {result.model.r2:.4f}, "
             f"adj. R² = {result.model.r2_adj:.4f}, s = {result.model.sigma:.4g}, n = {result.model.n})", "",
             "| term | coef | std err | t | p |", "|---|---|---|---|---|"]
    for name, r in df.iterrows():
        lines.append(f"| {name} | {_fmt(r.coef, digits)} | {_fmt(r.std_err, 3)} | {_fmt(r.t, 3)} | {r.p:.3g} |")
    return "\n".join(lines) + "\n"
