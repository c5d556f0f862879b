"""Decoding a segmenter's class probabilities into one label per step.

Notation: ``T`` steps at the network's internal rate, ``C`` classes; ``q`` (T, C)
the model's class probabilities; ``a[i, j]`` the probability that a step of
class ``i`` is followed by one of class ``j`` and ``pi[j]`` that a trial starts
with ``j``, both counted on the training labels at the internal rate, with one
added to every count (Laplace smoothing, so no transition is impossible).

``argmax``
    every step takes its most probable class (no memory).
``viterbi``
    the label sequence ``y`` that maximises
    ``log pi[y_0] + sum_t log q[t, y_t] + sum_t log a[y_{t-1}, y_t]``: the most
    probable path of a hidden Markov model over gestures whose emission scores
    are the network's probabilities, as in hybrid network/HMM recognisers
    (Bourlard and Morgan, *Connectionist Speech Recognition*, 1994) and the
    gesture grammars of JIGSAWS recognition (Varadarajan et al. 2009; Tao et al.
    2013). Self-transitions carry the gestures' durations, the others their
    order, so a one-step flicker or a gesture out of order costs its
    probability. No parameter is tuned: both come from the training labels.

Pure numpy, no I/O; the path is found in ``O(T C^2)``.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

METHODS = ("argmax", "viterbi")


def transition_counts(sequences: Iterable[np.ndarray], n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """Log initial and transition probabilities from label sequences (Laplace smoothed).

    Parameters
    ----------
    sequences : iterable of ndarray of int, each shape (T_k,)
        Class codes per step (``-1``: unlabelled, dropped) of each training trial,
        at the network's internal rate.
    n_classes : int
        ``C``.

    Returns
    -------
    log_initial : ndarray, shape (C,)
    log_transitions : ndarray, shape (C, C)
        Row ``i``: log probabilities of the class following ``i``; each row sums to 1.
    """
    first = np.ones(n_classes)
    pairs = np.ones((n_classes, n_classes))
    for seq in sequences:
        s = np.asarray(seq, dtype=np.int64)
        s = s[(s >= 0) & (s < n_classes)]
        if len(s) == 0:
            continue
        first[s[0]] += 1
        np.add.at(pairs, (s[:-1], s[1:]), 1)
    return np.log(first / first.sum()), np.log(pairs / pairs.sum(axis=1, keepdims=True))


def viterbi(log_scores: np.ndarray, log_transitions: np.ndarray, log_initial: np.ndarray) -> np.ndarray:
    """The most probable class path (see the module docstring).

    Parameters
    ----------
    log_scores : ndarray, shape (T, C)
        Log emission scores per step (here: log class probabilities).
    log_transitions : ndarray, shape (C, C)
    log_initial : ndarray, shape (C,)

    Returns
    -------
    ndarray of int64, shape (T,)
        Ties go to the lowest class code.
    """
    n, c = log_scores.shape
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    back = np.empty((n, c), dtype=np.int64)
    score = log_initial + log_scores[0]
    for t in range(1, n):
        cand = score[:, None] + log_transitions
        back[t] = cand.argmax(axis=0)
        score = cand[back[t], np.arange(c)] + log_scores[t]
    path = np.empty(n, dtype=np.int64)
    path[-1] = int(score.argmax())
    for t in range(n - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path


def decode(q: np.ndarray, decoder: dict | None) -> np.ndarray:
    """Class codes per step from probabilities ``q`` (T, C) with a model's ``decoder`` (None: argmax)."""
    if not decoder or decoder.get("method", "argmax") == "argmax":
        return q.argmax(axis=1)
    logq = np.log(np.maximum(q.astype(np.float64), 1e-12))
    return viterbi(logq, np.asarray(decoder["log_transitions"], dtype=np.float64),
                   np.asarray(decoder["log_initial"], dtype=np.float64))
