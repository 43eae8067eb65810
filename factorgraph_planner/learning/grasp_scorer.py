"""The learned grasp scorer: a non-parametric regression (k-nearest neighbours on standardized
features, scikit-learn) from a candidate's features (`planning.grasp_features`) to the
probability that the grasp holds, fit on the outcomes of trials in simulation
(`evaluation.grasp_training`), and the candidates' ranking by it.

The model file (`.npz`) holds the trials themselves, their features and outcomes, with the
feature names and what made them (the command, the seed, the fit time, the held-out AUC):
a nearest-neighbour regression is its data, and refitting it when the file is read takes
milliseconds, so the file carries no pickled estimator (nothing tied to a scikit-learn
version, nothing executed on reading). A file whose features differ from this version's
is refused with the file named.
"""

from __future__ import annotations

import json
import time
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.extras import load
from factorgraph_planner.paths import PACKAGE_DIR
from factorgraph_planner.planning.grasp import GraspCandidate
from factorgraph_planner.planning.grasp_features import FEATURE_NAMES, candidate_features
from factorgraph_planner.scene import Scene

NEIGHBOURS = 15  # k of the regression, at most the trials
# the scorer shipped with the package, made by `fgplan grasp-train` (its .json says how)
SHIPPED_MODEL = PACKAGE_DIR / "models" / "grasp_scorer.npz"


@dataclass
class GraspScorer:
    """A fitted scorer: its trials' features (N, len(FEATURE_NAMES)) and outcomes (N,) (1
    held, 0 not), `meta` (what made them) and the scikit-learn pipeline fit on them."""

    features: np.ndarray
    held: np.ndarray
    meta: dict = field(default_factory=dict)
    model: object = field(init=False, repr=False)

    def __post_init__(self):
        load("grasp", "sklearn", "the learned grasp scorer")
        from sklearn.neighbors import KNeighborsRegressor
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        self.features = np.asarray(self.features, float)
        self.held = np.asarray(self.held, float)
        if len(self.features) < 2 or self.features.shape != (len(self.held), len(FEATURE_NAMES)):
            raise PlannerInputError(f"a scorer needs at least 2 trials of {len(FEATURE_NAMES)} features, got "
                                    f"{self.features.shape}", field="--trials")
        self.model = make_pipeline(StandardScaler(), KNeighborsRegressor(min(NEIGHBOURS, len(self.held)),
                                                                         weights="distance"))
        self.model.fit(self.features, self.held)

    def probability(self, features: np.ndarray) -> np.ndarray:
        """P(held) (N,) in [0, 1] of candidates' features (N, len(FEATURE_NAMES))."""
        features = np.atleast_2d(np.asarray(features, float))
        return np.clip(self.model.predict(features), 0.0, 1.0)

    def rank(self, scene: Scene, candidates: list[GraspCandidate]) -> list[GraspCandidate]:
        """The candidates with their `score` the learned probability, best first."""
        if not candidates:
            return []
        p = self.probability(np.stack([candidate_features(scene, g) for g in candidates]))
        scored = [replace(g, score=float(s)) for g, s in zip(candidates, p, strict=True)]
        return sorted(scored, key=lambda g: -g.score)

    def save(self, path: Path) -> Path:
        """Write the scorer's trials (`.npz`: features, held, feature names, meta as JSON)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:  # a file object: np.savez would add .npz to another suffix
            np.savez(f, features=self.features, held=self.held, names=np.array(FEATURE_NAMES),
                     meta=np.array(json.dumps(self.meta)))
        return path

    @staticmethod
    def load(path: Path | None = None) -> GraspScorer:
        """Read a scorer `save` wrote (default: the one shipped with the package) and fit it."""
        path = Path(SHIPPED_MODEL if path is None else path)
        if not path.is_file():
            raise PlannerInputError("no grasp scorer model here (`fgplan grasp-train --out` writes one)",
                                    file=str(path))
        try:
            with np.load(path, allow_pickle=False) as data:
                names = [str(n) for n in data["names"]]
                features, held, meta = data["features"], data["held"], json.loads(str(data["meta"]))
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise PlannerInputError(f"not a grasp scorer model ({type(exc).__name__}: {exc})",
                                    file=str(path)) from None
        if names != list(FEATURE_NAMES):
            raise PlannerInputError("a grasp scorer model of other features than this version's "
                                    f"{list(FEATURE_NAMES)}: fit it again (`fgplan grasp-train`)",
                                    file=str(path))
        return GraspScorer(features, held, meta)


def fit_scorer(features: np.ndarray, held: np.ndarray, meta: dict | None = None) -> GraspScorer:
    """Fit the regression on trials: features (N, len(FEATURE_NAMES)) and outcomes (N,) (1
    held, 0 not); `meta` is kept with the model, with the fit time and the trials' count."""
    t0 = time.perf_counter()
    scorer = GraspScorer(features, held, dict(meta or {}))
    scorer.meta |= {"trials": int(len(scorer.held)), "held": int(scorer.held.sum()),
                    "fit_time_s": round(time.perf_counter() - t0, 4), "neighbours": NEIGHBOURS}
    return scorer


def held_out_auc(scorer: GraspScorer, features: np.ndarray, held: np.ndarray) -> float | None:
    """The area under the ROC curve of the scorer's probabilities on trials it was not fit
    on (None when they are all of one outcome)."""
    from sklearn.metrics import roc_auc_score

    held = np.asarray(held, int)
    if len(np.unique(held)) < 2:
        return None
    return float(roc_auc_score(held, scorer.probability(features)))
