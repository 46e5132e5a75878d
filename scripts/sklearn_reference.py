#!/usr/bin/env python3
"""scikit-learn on the same descriptors as an omniloc map: the reference for omniloc's classifiers
and spectral clustering.

    python3 scripts/sklearn_reference.py MAP.omap TEST_PREFIX [TEST_PREFIX ...] [--spectral SPECTRAL.omap] [--seeds N]

MAP.omap is any map built with room zones (its training descriptors, zones and cross-validation
blocks are read from it); each TEST_PREFIX is what `omniloc describe TEST.mcap --npy TEST_PREFIX`
wrote with the map's descriptor (TEST_PREFIX.npy, TEST_PREFIX.csv). For each classifier it picks
the hyperparameters omniloc searches, by the same folds (blocks of the path dealt to 5 folds), and
prints the share of test images put in their room. With --spectral SPECTRAL.omap (a map built with
`--zones spectral:K`) it also clusters that map's training descriptors with SpectralClustering on
omniloc's affinity (Gaussian, median-distance bandwidth) into K clusters and prints the adjusted
Rand index against omniloc's zones. With --seeds N the randomised classifiers (random forest, MLP)
are fitted with the map's seed and the N-1 after it and their mean accuracy printed: one forest
against another differs by a few points on a few hundred test images, whoever wrote it.
Prints one JSON object. Needs numpy, scikit-learn and safetensors (pip install ...).
"""
import csv
import warnings
import json
import sys

import numpy as np
from safetensors import safe_open
from safetensors.numpy import load_file
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.ensemble import RandomForestClassifier
from sklearn.model_selection import GridSearchCV, PredefinedSplit
from sklearn.multiclass import OneVsRestClassifier
from sklearn.naive_bayes import GaussianNB
from sklearn.neighbors import NearestCentroid
from sklearn.neural_network import MLPClassifier
from sklearn.svm import SVC

FOLDS = 5
warnings.filterwarnings("ignore")


def main(argv):
    spectral = None
    if "--spectral" in argv:
        i = argv.index("--spectral")
        spectral = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    seeds = 1
    if "--seeds" in argv:
        i = argv.index("--seeds")
        seeds = int(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    map_path, tests = argv[0], argv[1:]
    t = load_file(map_path)
    with safe_open(map_path, "np") as f:
        doc = json.loads(f.metadata()["omniloc"])
    raw = t["images.descriptors"].astype(np.float64)
    zone = t["images.zone"].astype(int)
    block = t["images.block"].astype(int)
    names = doc["zone_names"]
    mean, scale = t["standardiser.mean"], t["standardiser.scale"]
    x = (raw - mean) / scale
    test_raw, test_zone = [], []
    for prefix in tests:
        a = np.load(prefix + ".npy").astype(np.float64)
        with open(prefix + ".csv") as f:
            rooms = [row["room"] for row in csv.DictReader(f)]
        keep = [i for i, r in enumerate(rooms) if r in names]
        test_raw.append(a[keep])
        test_zone += [names.index(rooms[i]) for i in keep]
    test_raw = np.concatenate(test_raw)
    test_zone = np.array(test_zone)
    test_x = (test_raw - mean) / scale
    split = PredefinedSplit(block % FOLDS)
    d = raw.shape[1]
    seed = doc["config"]["seed"]
    grids = {
        "nb": (GaussianNB(), {"var_smoothing": [1e-9, 1e-6, 1e-3, 1e-2, 1e-1]}, True),
        "svm": (
            OneVsRestClassifier(SVC()),
            [
                {"estimator__kernel": ["linear"], "estimator__C": [0.01, 0.1, 1.0]},
                {"estimator__kernel": ["rbf"], "estimator__C": [1.0, 10.0, 100.0], "estimator__gamma": [g / d for g in (0.3, 1.0, 3.0)]},
            ],
            True,
        ),
        "rf": (
            RandomForestClassifier(random_state=seed),
            {"n_estimators": [50, 150], "max_features": [min(1.0, np.sqrt(d) / d), 0.3]},
            True,
        ),
        "lda": (LinearDiscriminantAnalysis(solver="lsqr"), {"shrinkage": [0.01, 0.03, 0.1, 0.3, 0.6, 0.9]}, True),
        "mlp": (
            MLPClassifier(max_iter=300, early_stopping=True, n_iter_no_change=25, learning_rate_init=3e-3, batch_size=512, random_state=seed),
            {"hidden_layer_sizes": [(32,), (128,)], "alpha": [1e-4, 1e-2]},
            True,
        ),
    }
    out = {"test_images": int(len(test_zone)), "accuracy": {}, "seed_accuracies": {}, "chosen": {}}
    nc = NearestCentroid().fit(raw, zone)
    out["accuracy"]["nearest"] = float((nc.predict(test_raw) == test_zone).mean())
    out["seed_accuracies"]["nearest"] = [out["accuracy"]["nearest"]]
    for name, (model, grid, standardised) in grids.items():
        accuracies = []
        for k in range(seeds if "random_state" in model.get_params() else 1):
            if "random_state" in model.get_params():
                model.set_params(random_state=seed + k)
            search = GridSearchCV(model, grid, cv=split, n_jobs=1).fit(x if standardised else raw, zone)
            pred = search.predict(test_x if standardised else test_raw)
            accuracies.append(float((pred == test_zone).mean()))
        out["accuracy"][name] = float(np.mean(accuracies))
        out["seed_accuracies"][name] = accuracies
        out["chosen"][name] = {k: (v if isinstance(v, (int, float, str)) else str(v)) for k, v in search.best_params_.items()}
    if spectral:
        from sklearn.cluster import SpectralClustering
        from sklearn.metrics import adjusted_rand_score
        st = load_file(spectral)
        raw = st["images.descriptors"].astype(np.float64)
        ours = st["images.zone"].astype(int)
        k = int(ours.max()) + 1
        d2 = np.maximum(((raw[:, None, :] - raw[None, :, :]) ** 2).sum(-1), 0)
        iu = np.triu_indices(len(raw), 1)
        sigma = np.sort(np.sqrt(d2[iu]))[len(iu[0]) // 2]
        w = np.exp(-d2 / (2 * sigma * sigma))
        np.fill_diagonal(w, 0)
        labels = SpectralClustering(n_clusters=k, affinity="precomputed", random_state=0).fit_predict(w)
        out["spectral_clusters"] = k
        out["spectral_ari"] = float(adjusted_rand_score(ours, labels))
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
