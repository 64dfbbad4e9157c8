#!/usr/bin/python3
"""scikit-learn as an outside oracle for gmmx's EM (tests/test_mapping_fit.cpp).

usage: sklearn_gmm.py INPUT.json OUTPUT.json

INPUT: {"fits": [{"points": [[x, y, z], ...], "n_components": K, "max_iter": int, "tol": float,
                  "reg_covar": float, "random_state": int,
                  "init": null | {"weights": [...], "means": [[...]], "precisions": [[[...]]]},
                  "heldout": [[x, y, z], ...] (optional)}]}
Each fit runs sklearn.mixture.GaussianMixture(covariance_type='full') from the given initial
parameters (or, with init null, sklearn's own k-means initialisation) and reports the final
weights, means, covariances, n_iter_, converged_, lower_bound_ and, if held-out points are given,
their mean log-likelihood (score). Exit status 3: numpy or scikit-learn is missing.
"""
import json
import sys
import warnings

try:
    import numpy as np
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture
except ImportError as e:  # pragma: no cover
    print(f"sklearn_gmm.py: {e}", file=sys.stderr)
    sys.exit(3)


def run(fit):
    X = np.asarray(fit["points"], dtype=np.float64)
    kw = dict(n_components=int(fit["n_components"]), covariance_type="full", tol=float(fit["tol"]),
              reg_covar=float(fit["reg_covar"]), max_iter=int(fit["max_iter"]), n_init=1,
              random_state=int(fit.get("random_state", 0)))
    init = fit.get("init")
    if init is not None:
        kw["weights_init"] = np.asarray(init["weights"], dtype=np.float64)
        kw["means_init"] = np.asarray(init["means"], dtype=np.float64)
        kw["precisions_init"] = np.asarray(init["precisions"], dtype=np.float64)
    gm = GaussianMixture(**kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm.fit(X)
    out = {"weights": gm.weights_.tolist(), "means": gm.means_.tolist(),
           "covariances": gm.covariances_.tolist(), "n_iter": int(gm.n_iter_),
           "converged": bool(gm.converged_), "lower_bound": float(gm.lower_bound_)}
    if fit.get("heldout"):
        out["heldout_mean_log_likelihood"] = float(gm.score(np.asarray(fit["heldout"], dtype=np.float64)))
    return out


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    with open(sys.argv[1]) as f:
        spec = json.load(f)
    results = [run(fit) for fit in spec["fits"]]
    with open(sys.argv[2], "w") as f:
        json.dump({"sklearn_version": __import__("sklearn").__version__, "fits": results}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
