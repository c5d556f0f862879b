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
    float32 weight arrays by PyTorch ``state_dict`` name.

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
from surgcli.segmentation import features as feat
from surgcli.segmentation import net

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

FORMAT = "surgcli-segmenter"
FORMAT_VERSION = 1
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"


@dataclass
class SegmenterModel:
    """A trained segmenter: its JSON header and its weights.

    Attributes
    ----------
    header : dict
        See the module docstring.
    weights : dict of str to ndarray (float32)
    """

    header: dict[str, Any]
    weights: dict[str, np.ndarray] = field(repr=False)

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
        """
        s = self.stride(table_rate_hz)
        z = net.forward(feat.pool(self.normalise(x), s), self.weights, self.header["arch"])
        return feat.unpool(net.softmax(z), s, len(x))

    def predict_demo(self, df_demo: pd.DataFrame, table_rate_hz: float | None = None) -> np.ndarray:
        """Class probabilities of every row of one demo, shape (n, C)."""
        feat.check_columns(list(df_demo.columns), self.arms)
        if table_rate_hz is None:
            table_rate_hz = feat.table_rate(df_demo["t"].to_numpy(float), float(self.header["input_rate_hz"]))
        return self.probabilities(feat.demo_features(df_demo, self.arms), table_rate_hz)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model atomically as ``.npz`` (header JSON + float32 weights)."""
        arrays = {"header": np.frombuffer(json.dumps(self.header, sort_keys=True).encode(), dtype=np.uint8)}
        arrays.update({f"w/{k}": np.asarray(v, np.float32) for k, v in self.weights.items()})
        with atomic_output(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]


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
    weights = {k[2:]: v for k, v in arrays.items() if k.startswith("w/")}
    check_header(header, weights, str(path))
    return SegmenterModel(header=header, weights=weights)


def check_header(header: Any, weights: dict[str, np.ndarray], source: str) -> None:
    """Raise a one-line :class:`DataError` if the header or weights are not a model of this version."""
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        found = header.get("format") if isinstance(header, dict) else None
        raise DataError(f"{source}: not a segmenter model (format {found!r}, expected {FORMAT!r})")
    if header.get("version") != FORMAT_VERSION:
        raise DataError(f"{source}: segmenter model format version {header.get('version')!r}; "
                        f"this surgcli reads version {FORMAT_VERSION}")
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
    for k, shape in expected.items():
        if k not in weights:
            raise DataError(f"{source}: weight {k!r} missing")
        if tuple(weights[k].shape) != shape:
            raise DataError(f"{source}: weight {k!r} has shape {tuple(weights[k].shape)}, expected {shape}")
        if not np.isfinite(weights[k]).all():
            raise DataError(f"{source}: weight {k!r} holds non-finite values")
    extra = sorted(set(weights) - set(expected))
    if extra:
        raise DataError(f"{source}: unexpected weight {extra[0]!r} for architecture {arch.get('name')!r}")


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
    out.write(f"  features: {header['features']['set']} ({len(header['features']['names'])} per frame, arms "
              f"{', '.join(header['features']['arms'])}); rate {header['rate_hz']:g} Hz internally, "
              f"{header['input_rate_hz']:g} Hz input\n")
    out.write(f"  classes: {', '.join(header['classes'])}\n")
    if tr:
        out.write(f"  trained on: {len(tr.get('demos', []))} demos, data sha256 {str(tr.get('data_sha256'))[:16]}…, "
                  f"seed {tr.get('seed')}, best epoch {tr.get('best_epoch')} of {tr.get('epochs')}"
                  f"{' (then a refit on all of them)' if tr.get('refit') else ''}, "
                  f"labels {tr.get('labels')}, corrections {tr.get('corrections') or 'none'}\n")
    for key in ("data", "terms", "cite", "protocol"):
        if key in card:
            out.write(f"  {key}: {card[key]}\n")
    for name, scores in (card.get("crossval") or {}).items():
        out.write(f"  cross-validated ({name}): " + ", ".join(f"{k} {v}" for k, v in scores.items()) + "\n")
    return out.getvalue()
