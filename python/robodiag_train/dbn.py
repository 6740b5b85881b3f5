"""Deep belief network: greedy layer-wise RBM pre-training (CD-k in numpy) and supervised back-propagation
fine-tuning of the whole stack (first paper, §2.2; hyper-parameters of §5.2 as defaults: 128-100-36-7,
learning rate 0.05, momentum 0.6, batch 100).

Inputs must lie in [0, 1] (Bernoulli visible units): the bundle's min-max scaler does that.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def softmax(z):
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


@dataclass
class DbnOptions:
    hidden: tuple = (100, 36)
    learning_rate: float = 0.05
    momentum: float = 0.6
    batch_size: int = 100
    pretrain_epochs: int = 100   # "network forward training is set to 100 times"
    finetune_epochs: int = 180   # "180 rounds of training"
    cd_k: int = 1
    seed: int = 0


@dataclass
class Dbn:
    """Weights ``W[l]`` of shape (n_in, n_out) used as ``h @ W + b``; sigmoid hidden layers, softmax out."""

    weights: list
    biases: list
    history: dict = field(default_factory=dict)

    def forward(self, X):
        return dbn_forward(self.weights, self.biases, X)

    def predict_proba(self, X):
        return self.forward(X)

    def to_file(self, n_classes: int) -> dict:
        layers = []
        for l, (W, b) in enumerate(zip(self.weights, self.biases)):
            last = l + 1 == len(self.weights)
            layers.append({
                "n_in": int(W.shape[0]),
                "n_out": int(W.shape[1]),
                "activation": "softmax" if last else "sigmoid",
                "weights": [float(v) for v in np.ascontiguousarray(W.T).ravel()],
                "bias": [float(v) for v in b],
            })
        return {"format": "robodiag-dbn", "version": 1, "n_features": int(self.weights[0].shape[0]),
                "n_classes": int(n_classes), "layers": layers}


def dbn_forward(weights, biases, X):
    """The numpy forward pass the Rust DBN must match."""
    h = np.asarray(X, dtype=np.float64)
    for l, (W, b) in enumerate(zip(weights, biases)):
        z = h @ W + b
        h = softmax(z) if l + 1 == len(weights) else sigmoid(z)
    return h


def _batches(n, batch, rng):
    order = rng.permutation(n)
    for s in range(0, n, batch):
        yield order[s:s + batch]


def pretrain_rbm(V, n_hidden, opts: DbnOptions, rng):
    """One Bernoulli RBM trained by CD-k with momentum; returns (W, b_hidden, reconstruction errors)."""
    n_vis = V.shape[1]
    W = rng.normal(0.0, 0.01, size=(n_vis, n_hidden))
    bv = np.zeros(n_vis)
    bh = np.zeros(n_hidden)
    vW, vbv, vbh = np.zeros_like(W), np.zeros_like(bv), np.zeros_like(bh)
    errors = []
    for _ in range(opts.pretrain_epochs):
        err = 0.0
        for idx in _batches(len(V), opts.batch_size, rng):
            v0 = V[idx]
            h0p = sigmoid(v0 @ W + bh)
            hk = (h0p > rng.random(h0p.shape)).astype(np.float64)
            for step in range(opts.cd_k):
                vkp = sigmoid(hk @ W.T + bv)
                hkp = sigmoid(vkp @ W + bh)
                if step + 1 < opts.cd_k:
                    hk = (hkp > rng.random(hkp.shape)).astype(np.float64)
            m = len(idx)
            gW = (v0.T @ h0p - vkp.T @ hkp) / m
            gbv = (v0 - vkp).mean(axis=0)
            gbh = (h0p - hkp).mean(axis=0)
            vW = opts.momentum * vW + opts.learning_rate * gW
            vbv = opts.momentum * vbv + opts.learning_rate * gbv
            vbh = opts.momentum * vbh + opts.learning_rate * gbh
            W += vW
            bv += vbv
            bh += vbh
            err += float(((v0 - vkp) ** 2).sum())
        errors.append(err / len(V))
    return W, bh, errors


def train_dbn(X, y, n_classes: int, opts: DbnOptions) -> Dbn:
    """Greedy RBM pre-training of the hidden layers, then back-propagation (softmax cross-entropy, SGD
    with momentum) through the whole stack."""
    rng = np.random.default_rng(opts.seed)
    X = np.asarray(X, dtype=np.float64)
    weights, biases, history = [], [], {"rbm_reconstruction_error": [], "finetune_loss": []}
    V = np.clip(X, 0.0, 1.0)
    for n_hidden in opts.hidden:
        W, bh, errs = pretrain_rbm(V, n_hidden, opts, rng)
        weights.append(W)
        biases.append(bh)
        history["rbm_reconstruction_error"].append(errs)
        V = sigmoid(V @ W + bh)
    n_last = opts.hidden[-1] if opts.hidden else X.shape[1]
    weights.append(rng.normal(0.0, 0.01, size=(n_last, n_classes)))
    biases.append(np.zeros(n_classes))
    Y = np.eye(n_classes)[np.asarray(y, dtype=int)]
    vel_W = [np.zeros_like(W) for W in weights]
    vel_b = [np.zeros_like(b) for b in biases]
    L = len(weights)
    for _ in range(opts.finetune_epochs):
        loss = 0.0
        for idx in _batches(len(X), opts.batch_size, rng):
            acts = [X[idx]]
            for l in range(L):
                z = acts[-1] @ weights[l] + biases[l]
                acts.append(softmax(z) if l + 1 == L else sigmoid(z))
            m = len(idx)
            P = acts[-1]
            loss += float(-np.log(np.clip(P[np.arange(m), y[idx]], 1e-300, None)).sum())
            delta = (P - Y[idx]) / m
            for l in range(L - 1, -1, -1):
                gW = acts[l].T @ delta
                gb = delta.sum(axis=0)
                if l > 0:
                    delta = (delta @ weights[l].T) * acts[l] * (1.0 - acts[l])
                vel_W[l] = opts.momentum * vel_W[l] - opts.learning_rate * gW
                vel_b[l] = opts.momentum * vel_b[l] - opts.learning_rate * gb
                weights[l] += vel_W[l]
                biases[l] += vel_b[l]
        history["finetune_loss"].append(loss / len(X))
    return Dbn(weights, biases, history)
