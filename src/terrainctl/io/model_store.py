"""Model files: skops archives (no pickle) beside a JSON model card.

``MODEL.skops`` holds the fitted pipeline as skops' JSON schema + ``.npy`` arrays, so
loading it cannot run code; only the types in :data:`TRUSTED_TYPES` (the ones terrainctl's
models are made of, beyond skops' own safe set) are accepted — anything else is refused
before a single object is built. ``MODEL.card.json`` (schema ``model_card``) says what the
model is, what it was trained on and how well it cross-validated.

skops names archive members after ``id()`` of the objects and stamps the current time;
both are renumbered/zeroed here so the same model gives the same bytes.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path
from typing import Any

from terrainctl.errors import ModelError
from terrainctl.io.documents import read_document, validate
from terrainctl.io.tables import write_bytes_atomic

# types terrainctl's pipelines contain that skops does not trust by default
TRUSTED_TYPES = frozenset(
    {
        "sklearn.calibration._CalibratedClassifier",
        "sklearn.calibration._SigmoidCalibration",
        "sklearn.ensemble._hist_gradient_boosting.predictor.TreePredictor",
        "sklearn.tree._tree.Tree",
        "terrainctl.core.hmm_meta.HMMMetaClassifier",
        "sklearn.neural_network._stochastic_optimizers.AdamOptimizer",
        "sklearn.neural_network._stochastic_optimizers.SGDOptimizer",
    }
)

_ID = re.compile(r'("__id__": )(\d+)|("file": ")(\d+)(\.npy")')
_EPOCH = (1980, 1, 1, 0, 0, 0)


def card_path(model: Path) -> Path:
    """``models/x.skops`` → ``models/x.card.json``."""
    return model.with_name(model.name.removesuffix(".skops") + ".card.json")


def _canonical(archive: bytes) -> bytes:
    """The archive with object ids renumbered in order of appearance and fixed timestamps."""
    src = zipfile.ZipFile(io.BytesIO(archive))
    schema = src.read("schema.json").decode()
    numbers: dict[str, str] = {}

    def renumber(match: re.Match[str]) -> str:
        old = match.group(2) or match.group(4)
        new = numbers.setdefault(old, str(len(numbers)))
        if match.group(1):
            return f"{match.group(1)}{new}"
        return f"{match.group(3)}{new}{match.group(5)}"

    schema = _ID.sub(renumber, schema)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as dst:
        members = []
        for info in src.infolist():
            if info.filename == "schema.json":
                continue
            stem = info.filename.removesuffix(".npy")
            members.append((int(numbers.get(stem, stem)), info))
        for number, info in sorted(members, key=lambda m: m[0]):
            entry = zipfile.ZipInfo(f"{number}.npy", date_time=_EPOCH)
            entry.compress_type = zipfile.ZIP_DEFLATED
            dst.writestr(entry, src.read(info))
        entry = zipfile.ZipInfo("schema.json", date_time=_EPOCH)
        entry.compress_type = zipfile.ZIP_DEFLATED
        dst.writestr(entry, schema)
    return out.getvalue()


def save_model(model: Any, card: dict[str, Any], path: Path) -> Path:
    """Write ``path`` (skops) and its card; the card is validated first. Returns the card path."""
    import skops.io as sio

    validate(card, "model_card", card_path(path))
    write_bytes_atomic(_canonical(sio.dumps(model)), path)
    text = json.dumps(card, indent=2, sort_keys=True) + "\n"
    write_bytes_atomic(text.encode(), card_path(path))
    return card_path(path)


def load_model(path: Path) -> tuple[Any, dict[str, Any]]:
    """The model and its card; refuses files that are not skops or hold untrusted types."""
    import skops.io as sio

    try:
        data = path.read_bytes()
    except OSError as err:
        msg = f"{path}: cannot read the model file ({err.strerror or err})"
        raise ModelError(msg) from None
    if not zipfile.is_zipfile(io.BytesIO(data)):
        msg = (
            f"{path}: not a skops model file (pickle and other formats are refused: "
            "loading them could run code); train one with `terrainctl train`"
        )
        raise ModelError(msg)
    try:
        untrusted = sio.get_untrusted_types(data=data)
    except Exception as err:  # skops raises a variety of errors on foreign archives
        msg = f"{path}: not a readable skops model file ({type(err).__name__}: {err})"
        raise ModelError(msg) from None
    refused = sorted(set(untrusted) - TRUSTED_TYPES)
    if refused:
        msg = (
            f"{path}: refused — holds type(s) terrainctl does not trust: {', '.join(refused)}; "
            "nothing was loaded"
        )
        raise ModelError(msg)
    try:
        model = sio.loads(data, trusted=list(untrusted))
    except Exception as err:
        msg = f"{path}: not a readable skops model file ({type(err).__name__}: {err})"
        raise ModelError(msg) from None
    return model, read_card(card_path(path))


def read_card(path: Path) -> dict[str, Any]:
    """A model card, validated against its schema."""
    missing = f"{path}: model card missing (`terrainctl train` writes it beside the .skops file)"
    return read_document(path, "model_card", "JSON model card", missing=missing, error=ModelError)
