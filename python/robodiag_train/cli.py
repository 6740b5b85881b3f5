"""The ``robodiag-train`` console script: train and export robodiag model bundles from ``robodiag
features`` output.

    robodiag-train dbn|forest|extra-trees|bundle --features F.npy --out DIR [--trials N] [--seed S]
                   [--split auto|group|recording|time] [--healthy-class NAME]

Splits (python/robodiag_train/split.py): `group` and `recording` put whole groups / recordings into train,
validation and test (stratified by class, deterministic for --seed); `time` splits each run of one class in
one recording in time. The default, `auto`, takes `group` where the labels name at least 3 groups and every
class lands in every part, else `recording` where that holds, else `time`. Training stops when a class has
no windows in one of the parts.
"""

import argparse
import sys

from .data import FeatureFileError
from .dbn import DbnOptions
from .split import SPLIT_METHODS
from .train import HEALTHY_CLASS, TrainError, train_bundle

# The rules a bundle may name (crates/fusion/src/combine.rs, Rule::NAMES and `auto`).
FUSION_RULES = ["dempster", "yager", "murphy", "deng", "improved", "pcr5", "voting", "auto"]

MODELS = {
    "dbn": ["dbn"],
    "forest": ["random_forest"],
    "extra-trees": ["extra_trees"],
    "bundle": ["dbn", "random_forest"],
}


def build_parser():
    parser = argparse.ArgumentParser(prog="robodiag-train", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command")
    for cmd, help_ in [("dbn", "a deep belief network (RBM pre-training + back-prop fine-tuning)"),
                       ("forest", "a random forest with Bayesian optimization"),
                       ("extra-trees", "extra trees with Bayesian optimization"),
                       ("bundle", "the DBN and the forest in one bundle with fusion settings")]:
        p = sub.add_parser(cmd, help=help_)
        p.add_argument("--features", required=True, help="F.npy written by `robodiag features` (sidecar F.json beside it)")
        p.add_argument("--out", required=True, help="bundle directory to write")
        p.add_argument("--trials", type=int, default=30, help="Bayesian-optimization evaluations (default 30)")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--cv-folds", type=int, default=5)
        p.add_argument("--train-fraction", type=float, default=0.7)
        p.add_argument("--val-fraction", type=float, default=0.2,
                       help="share of the training part used for the reliabilities (validation)")
        p.add_argument("--split", choices=SPLIT_METHODS, default="auto",
                       help="how windows are split into train, validation and test (default auto: group, "
                            "else recording, else time; see `robodiag-train --help`)")
        p.add_argument("--healthy-class", default=None, metavar="NAME",
                       help=f"class the healthy baseline is fitted on (default {HEALTHY_CLASS}, when present; "
                            "a name given must be a class)")
        p.add_argument("--scaler", choices=["none", "min-max", "z-score"], default=None,
                       help="default: min-max when a DBN is trained, else none")
        p.add_argument("--pca", type=int, default=None, help="PCA components (forest / extra trees only)")
        p.add_argument("--pca-per-modality", type=int, default=None, metavar="N",
                       help="PCA per modality (the feature blocks: mpe, cloud, ...), N components each, "
                            "outputs joined (forest / extra trees only; excludes --pca)")
        p.add_argument("--with-extra-trees", action="store_true",
                       help="bundle, forest: add an extra-trees model (a heterogeneous tree ensemble)")
        p.add_argument("--fusion-rule", default=None, choices=FUSION_RULES,
                       help="the bundle's fusion rule (default improved; voting: the confidence-weighted vote)")
        p.add_argument("--temporal-window", type=int, default=None, metavar="W",
                       help="consecutive windows fused per verdict (default 3)")
        p.add_argument("--hidden", default="100,36", help="DBN hidden widths (default 100,36)")
        p.add_argument("--learning-rate", type=float, default=0.05)
        p.add_argument("--momentum", type=float, default=0.6)
        p.add_argument("--batch-size", type=int, default=100)
        p.add_argument("--pretrain-epochs", type=int, default=100)
        p.add_argument("--finetune-epochs", type=int, default=180)
    e = sub.add_parser("evaluate", help="score bundles through `robodiag replay` (same load and cross load)")
    e.add_argument("--features", required=True, help="F.npy of every recording (training windows come from it)")
    e.add_argument("--test-log", required=True, help="MCAP log of the held-out last 30 %% of every recording")
    e.add_argument("--out", default="reports", help="directory for accuracy.md and accuracy.json")
    e.add_argument("--seeds", type=int, default=10)
    e.add_argument("--trials", type=int, default=12, help="Bayesian-optimization evaluations (seed 0 only)")
    e.add_argument("--cross-load", action="store_true", help="also train on each load and test on the others")
    e.add_argument("--unseen", action="store_true",
                   help="also train without one fault type (or size) and score where its windows land")
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    if args.command == "evaluate":
        from .evaluate import run as evaluate
        return evaluate(args)
    models = list(MODELS[args.command])
    if args.command in ("bundle", "forest") and args.with_extra_trees:
        models.append("extra_trees")
    fusion = {}
    if args.fusion_rule is not None:
        fusion["rule"] = args.fusion_rule
    if args.temporal_window is not None:
        fusion["temporal_window"] = args.temporal_window
    try:
        hidden = tuple(int(h) for h in args.hidden.split(",") if h.strip())
        opts = DbnOptions(hidden=hidden, learning_rate=args.learning_rate, momentum=args.momentum,
                          batch_size=args.batch_size, pretrain_epochs=args.pretrain_epochs,
                          finetune_epochs=args.finetune_epochs, seed=args.seed)
        train_bundle(args.features, args.out, models, trials=args.trials, seed=args.seed, scaler=args.scaler,
                     pca=args.pca, cv_folds=args.cv_folds, train_fraction=args.train_fraction,
                     val_fraction=args.val_fraction, dbn_options=opts, split=args.split,
                     healthy_class=args.healthy_class, pca_per_modality=args.pca_per_modality,
                     fusion=fusion, log=lambda m: print(m, file=sys.stderr))
    except (FeatureFileError, TrainError, ValueError) as e:
        print(f"robodiag-train: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}/bundle.json", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
