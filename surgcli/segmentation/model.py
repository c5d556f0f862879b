"""The gesture segmenter model file and its numpy inference (``--method model``).

File format (``.npz``, read with ``allow_pickle=False``; no pickle anywhere):

``header``
    uint8 array holding UTF-8 JSON: ``format`` (``"surgcli-segmenter"``),
    ``version`` (:data:`FORMAT_VERSION`), ``arch`` (network, see
    :mod:`surgcli.segmentation.net`), ``features`` (``set``, ``arms``,
    ``names``), ``normalisation`` (``mean`` and ``std`` per feature, learned on
    the training demos only), ``classes`` (gesture labels, output order),
    ``input_rate_hz`` (rate of the training table) and ``rate_hz`` (the
    network's internal rate), ``training`` (demos, their content hash, seed,
    epochs, validation demos, corrections, …) and optionally ``card`` (the
    model card: data, terms of use, protocol, cross-validated scores).
``w/<name>``
    float32 weight arrays by PyTorch ``state_dict`` name (version 1: one network).
``w<i>/<name>``
    version 2, an ensemble: ``header["members"]`` networks of one
    architecture (``i`` = 0 … members − 1, trained from seeds ``seed + i``);
    the model's probabilities are the mean of theirs.

``decoder`` (version 3)
    in the header: ``{"method": "viterbi", "log_initial": [C], "log_transitions":
    [[C × C]]}``, the gesture transition model counted on the training labels at
    the internal rate (:mod:`surgcli.segmentation.decode`); the labels are then
    the Viterbi path of the probabilities, not their argmax. Its weights are
    named as version 2's (``members`` may be 1).

A single network without a decoder is written as version 1 (which surgcli 0.x
before ensembles reads too), an ensemble as version 2, a model with a decoder as
version 3; all three are read.

A bundled model is named without a path: ``jigsaws-suturing`` is
``surgcli/models/jigsaws-suturing.npz``.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from surgcli.errors import DataError, UsageError
from surgcli.io import atomic_output
from surgcli.segmentation import decode as dec
from surgcli.segmentation import features as feat
from surgcli.segmentation import net

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

FORMAT = "surgcli-segmenter"
FORMAT_VERSION = 1
#: Format versions this surgcli reads: 1 (one network), 2 (``members`` networks), 3 (2 with a decoder).
READ_VERSIONS = (1, 2, 3)
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"


@dataclass
class SegmenterModel:
    """A trained segmenter: its JSON header and its weights.

    Attributes
    ----------
    header : dict
        See the module docstring.
    networks : list of dict of str to ndarray (float32)
        The weights of each network (one, or the members of an ensemble).
    """

    header: dict[str, Any]
    networks: list[dict[str, np.ndarray]] = field(repr=False)

    @property
    def weights(self) -> dict[str, np.ndarray]:
        """The first (with one network, the only) network's weights."""
        return self.networks[0]

    @property
    def classes(self) -> list[str]:
        return list(self.header["classes"])

    @property
    def arms(self) -> list[str]:
        return list(self.header["features"]["arms"])

    @property
    def rate_hz(self) -> float:
        return float(self.header["rate_hz"])

    def normalise(self, x: np.ndarray) -> np.ndarray:
        """``(x − mean) / std`` with the training statistics, float32, shape as ``x``."""
        n = self.header["normalisation"]
        return ((x - np.asarray(n["mean"], np.float32)) / np.asarray(n["std"], np.float32)).astype(np.float32)

    def stride(self, table_rate_hz: float) -> int:
        """Frames of a table at ``table_rate_hz`` per step of the network."""
        return max(1, int(round(table_rate_hz / self.rate_hz)))

    @property
    def decoder(self) -> dict[str, Any] | None:
        """The header's ``decoder`` (None: labels are the argmax of the probabilities)."""
        d = self.header.get("decoder")
        return d if isinstance(d, dict) else None

    def probabilities(self, x: np.ndarray, table_rate_hz: float) -> np.ndarray:
        """Class probabilities of every frame from its (unnormalised) features.

        Parameters
        ----------
        x : ndarray, shape (n, D)
            :func:`surgcli.segmentation.features.demo_features` of one demo.
        table_rate_hz : float
            Frame rate of ``x``.

        Returns
        -------
        ndarray of float32, shape (n, C)
            With several networks, the mean of their probabilities.
        """
        s = self.stride(table_rate_hz)
        return feat.unpool(self._step_probabilities(x, s), s, len(x))

    def labels(self, x: np.ndarray, table_rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
        """Class probabilities and class codes of every frame.

        Returns
        -------
        probabilities : ndarray of float32, shape (n, C)
            As :meth:`probabilities`.
        codes : ndarray of int64, shape (n,)
            Indices into :attr:`classes`: the argmax of the probabilities, or with
            a ``decoder`` the Viterbi path of the network's steps.
        """
        s = self.stride(table_rate_hz)
        q = self._step_probabilities(x, s)
        return feat.unpool(q, s, len(x)), np.repeat(dec.decode(q, self.decoder), s)[:len(x)]

    def _step_probabilities(self, x: np.ndarray, s: int) -> np.ndarray:
        """Mean probabilities of the networks at their own rate, shape (ceil(n / s), C)."""
        h = feat.pool(self.normalise(x), s)
        p = net.softmax(net.forward(h, self.networks[0], self.header["arch"]))
        for w in self.networks[1:]:
            p += net.softmax(net.forward(h, w, self.header["arch"]))
        if len(self.networks) > 1:
            p /= np.float32(len(self.networks))
        return p

    def predict_demo(self, df_demo: pd.DataFrame, table_rate_hz: float | None = None) -> np.ndarray:
        """Class probabilities of every row of one demo, shape (n, C)."""
        return self.label_demo(df_demo, table_rate_hz)[0]

    def label_demo(self, df_demo: pd.DataFrame, table_rate_hz: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Class probabilities (n, C) and class codes (n,) of every row of one demo (see :meth:`labels`)."""
        feat.check_columns(list(df_demo.columns), self.arms)
        if table_rate_hz is None:
            table_rate_hz = feat.table_rate(df_demo["t"].to_numpy(float), float(self.header["input_rate_hz"]))
        return self.labels(feat.demo_features(df_demo, self.arms), table_rate_hz)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model atomically as ``.npz`` (header JSON + float32 weights).

        The version is :func:`file_version`'s: 1 (``w/<name>``), or 2 and 3
        (``members`` in the header, ``w<i>/<name>``).
        """
        header = dict(self.header)
        header.pop("members", None)
        header["version"] = file_version(len(self.networks), bool(header.get("decoder")))
        if header["version"] == 1:
            prefixes = ["w/"]
        else:
            header["members"] = len(self.networks)
            prefixes = [f"w{i}/" for i in range(len(self.networks))]
        check_header(header, self.networks, "model to save")
        arrays = {"header": np.frombuffer(json.dumps(header, sort_keys=True).encode(), dtype=np.uint8)}
        for pre, w in zip(prefixes, self.networks, strict=True):
            arrays.update({f"{pre}{k}": np.asarray(v, np.float32) for k, v in w.items()})
        with atomic_output(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]


def file_version(networks: int, decoder: bool) -> int:
    """The format version a model is written as: 3 with a decoder, else 2 for several networks, else 1."""
    return 3 if decoder else 2 if networks > 1 else 1


def resolve(model: str | os.PathLike[str]) -> Path:
    """The file of ``model``: a path, or the name of a bundled model (``jigsaws-suturing``)."""
    p = Path(model)
    if p.exists() or os.sep in str(model) or str(model).endswith(".npz"):
        return p
    bundled = MODELS_DIR / f"{model}.npz"
    if bundled.exists():
        return bundled
    names = ", ".join(sorted(q.stem for q in MODELS_DIR.glob("*.npz"))) or "none"
    raise UsageError(f"model: no file {str(model)!r} and no bundled model of that name (bundled: {names})",
                     param="model")


def load(model: str | os.PathLike[str]) -> SegmenterModel:
    """Read and check a model file (or bundled model name).

    Raises
    ------
    DataError
        One line: the file is not a segmenter model, is corrupt, is of another
        format version, or its weights or features do not match its header.
    """
    path = resolve(model)
    if not path.is_file():
        raise DataError(f"{path}: no such model file")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as exc:
        raise DataError(f"{path}: not a readable segmenter model (.npz): {type(exc).__name__}") from None
    if "header" not in arrays:
        raise DataError(f"{path}: not a segmenter model (no header array)")
    try:
        header = json.loads(arrays.pop("header").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise DataError(f"{path}: segmenter model header is not valid JSON") from None
    networks = _split_networks(header, arrays, str(path))
    check_header(header, networks, str(path))
    return SegmenterModel(header=header, networks=networks)


def _split_networks(header: Any, arrays: dict[str, np.ndarray], source: str) -> list[dict[str, np.ndarray]]:
    """The weight arrays of each network: ``w/`` (version 1) or ``w0/`` … (version 2)."""
    version = header.get("version") if isinstance(header, dict) else None
    if version in (2, 3):
        k = header.get("members")
        if not isinstance(k, int) or isinstance(k, bool) or not 1 <= k <= 64:
            raise DataError(f"{source}: segmenter model 'members' is {k!r}, expected a whole number 1-64")
        prefixes = [f"w{i}/" for i in range(k)]
    else:
        prefixes = ["w/"]
    networks = [{name[len(pre):]: v for name, v in arrays.items() if name.startswith(pre)} for pre in prefixes]
    stray = sorted(n for n in arrays if not any(n.startswith(pre) for pre in prefixes))
    if stray and isinstance(header, dict) and header.get("format") == FORMAT and version in READ_VERSIONS:
        raise DataError(f"{source}: unexpected array {stray[0]!r} in a version {version} segmenter model")
    return networks


def check_header(header: Any, networks: list[dict[str, np.ndarray]], source: str) -> None:
    """Raise a one-line :class:`DataError` if the header or weights are not a model this surgcli reads."""
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        found = header.get("format") if isinstance(header, dict) else None
        raise DataError(f"{source}: not a segmenter model (format {found!r}, expected {FORMAT!r})")
    if header.get("version") not in READ_VERSIONS:
        raise DataError(f"{source}: segmenter model format version {header.get('version')!r}; "
                        f"this surgcli reads versions {', '.join(map(str, READ_VERSIONS))}")
    if not networks:
        raise DataError(f"{source}: segmenter model holds no network")
    _check_decoder(header, source)
    try:
        arms = list(header["features"]["arms"])
        names = list(header["features"]["names"])
        classes = list(header["classes"])
        n_mean = len(header["normalisation"]["mean"])
        n_std = len(header["normalisation"]["std"])
        arch = header["arch"]
        float(header["rate_hz"])
        expected = net.expected_shapes(arch, len(names), len(classes))
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(f"{source}: segmenter model header lacks or mangles {exc}") from None
    if names != feat.feature_names(arms):
        raise DataError(f"{source}: the model was trained on other features ({', '.join(names[:3])} …) than "
                        f"this surgcli computes for arms {', '.join(arms)}")
    if not n_mean == n_std == len(names):
        raise DataError(f"{source}: normalisation has {n_mean}/{n_std} values for {len(names)} features")
    for i, weights in enumerate(networks):
        which = f"network {i}: " if len(networks) > 1 else ""
        for k, shape in expected.items():
            if k not in weights:
                raise DataError(f"{source}: {which}weight {k!r} missing")
            if tuple(weights[k].shape) != shape:
                raise DataError(f"{source}: {which}weight {k!r} has shape {tuple(weights[k].shape)}, "
                                f"expected {shape}")
            if not np.isfinite(weights[k]).all():
                raise DataError(f"{source}: {which}weight {k!r} holds non-finite values")
        extra = sorted(set(weights) - set(expected))
        if extra:
            raise DataError(f"{source}: {which}unexpected weight {extra[0]!r} for architecture {arch.get('name')!r}")


def _check_decoder(header: dict[str, Any], source: str) -> None:
    """A version 3 header's decoder: a method this surgcli knows, finite log probabilities of the classes."""
    d = header.get("decoder")
    if header.get("version") != 3:
        if d is not None:
            raise DataError(f"{source}: a segmenter model with a decoder must be format version 3, "
                            f"not {header.get('version')!r}")
        return
    if not isinstance(d, dict) or d.get("method") not in dec.METHODS:
        found = d.get("method") if isinstance(d, dict) else d
        raise DataError(f"{source}: segmenter model decoder {found!r}, expected one of {', '.join(dec.METHODS)}")
    if d["method"] == "argmax":
        return
    c = len(header.get("classes") or [])
    try:
        first = np.asarray(d["log_initial"], dtype=np.float64)
        trans = np.asarray(d["log_transitions"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise DataError(f"{source}: segmenter model decoder lacks or mangles its log probabilities") from None
    if first.shape != (c,) or trans.shape != (c, c):
        raise DataError(f"{source}: segmenter model decoder has shapes {first.shape} and {trans.shape} "
                        f"for {c} classes, expected ({c},) and ({c}, {c})")
    for name, v in (("log_initial", first[None, :]), ("log_transitions", trans)):
        if not np.isfinite(v).all() or not np.allclose(np.exp(v).sum(axis=1), 1.0, atol=1e-6):
            raise DataError(f"{source}: segmenter model decoder {name}: each row must be finite log "
                            "probabilities summing to 1")


def is_model(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a segmenter model: an ``.npz`` file or a bundled model's name."""
    p = str(path)
    return p.endswith(".npz") or (not Path(p).exists() and (MODELS_DIR / f"{p}.npz").exists())


def model_info(path: str | os.PathLike[str]) -> tuple[str, dict[str, Any]]:
    """The model card text and header of a model file (``surg info MODEL``)."""
    m = load(path)
    return card_text(m.header), m.header


def card_text(header: dict[str, Any]) -> str:
    """The model card of a model header, as readable text (``surg info MODEL``)."""
    out = io.StringIO()
    tr = header.get("training", {})
    card = header.get("card", {})
    arch = header["arch"]
    out.write(f"segmenter model (format {header['format']} v{header['version']})\n")
    out.write(f"  network: {arch['name']} {json.dumps({k: v for k, v in arch.items() if k != 'name'})}\n")
    members = tr.get("members") or []
    if members:
        out.write(f"  ensemble: {len(members)} networks (seeds {', '.join(str(m.get('seed')) for m in members)}; "
                  f"best epochs {', '.join(str(m.get('best_epoch')) for m in members)}), probabilities averaged\n")
    out.write(f"  features: {header['features']['set']} ({len(header['features']['names'])} per frame, arms "
              f"{', '.join(header['features']['arms'])}); rate {header['rate_hz']:g} Hz internally, "
              f"{header['input_rate_hz']:g} Hz input\n")
    out.write(f"  classes: {', '.join(header['classes'])}\n")
    if isinstance(header.get("decoder"), dict) and header["decoder"].get("method") == "viterbi":
        out.write("  labels: Viterbi path of the probabilities, gesture transitions counted on the training labels\n")
    if tr:
        out.write(f"  trained on: {len(tr.get('demos', []))} demos, data sha256 {str(tr.get('data_sha256'))[:16]}…, "
                  + (f"seed {tr.get('seed')}, best epoch {tr.get('best_epoch')} of {tr.get('epochs')}" if not members
                     else f"seeds from {tr.get('seed')}, at most {tr.get('epochs')} epochs")
                  + f"{' (then a refit on all of them)' if tr.get('refit') else ''}, "
                  f"labels {tr.get('labels')}, corrections {tr.get('corrections') or 'none'}\n")
    for key in ("data", "terms", "cite", "protocol"):
        if key in card:
            out.write(f"  {key}: {card[key]}\n")
    for name, scores in (card.get("crossval") or {}).items():
        out.write(f"  cross-validated ({name}): " + ", ".join(f"{k} {v}" for k, v in scores.items()) + "\n")
    return out.getvalue()
