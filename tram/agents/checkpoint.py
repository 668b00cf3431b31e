"""Loading a trained agent's checkpoint, with one-line errors for a damaged file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tram.errors import TramError


def load_checkpoint(path: str | Path, device: str = "cpu") -> dict[str, Any]:
    """torch.load of a checkpoint tram wrote (tensors only); a file that does not load (cut
    short by a full disk, damaged in a copy) is named in a TramError with the fix."""
    import torch

    path = Path(path)
    try:
        return torch.load(path, map_location=device, weights_only=True)
    except FileNotFoundError:
        raise TramError(
            f"checkpoint {path} is missing",
            "restore it, or `tram forget` the run that trained it and sweep again",
        ) from None
    except Exception as exc:  # noqa: BLE001 - torch raises many types for a bad file
        first = (str(exc).strip().splitlines() or [""])[0]
        raise TramError(
            f"checkpoint {path} does not load ({type(exc).__name__}: {first})",
            "the file is truncated or damaged: restore it, or `tram forget` the run that "
            "trained it and sweep again to retrain it",
        ) from None
