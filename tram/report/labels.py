"""How every table, progress line and run list names a row's thresholds (one function).

Long form (CSV, Markdown, LaTeX, `--wide`): `axis=value`, so the cell parses back, and an auto
threshold (Paper C §2.3's c_v_safe set per checkpoint, `tram.agents.ensemble.calibration`) as
`c_v_safe=auto p99 (n=500) → 0.17/0.21`: its percentile and calibration episodes, then what it
resolved to per run (seed order) rather than its two internal axes. Short form (80-column
terminal cells, progress lines): `c_v<0.2` (the criterion is strict, eq. C.6), `no criterion`
for c_v_safe = inf, `auto p99→0.17/0.21`, `zeta=0.9` (the `_threshold` suffix dropped).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

CV_SAFE = "c_v_safe"


def threshold_words(
    thresholds: Mapping[str, float] | None,
    resolved: Mapping[str, Sequence[float]] | None = None,
    *,
    short: bool = False,
    ascii: bool = False,
) -> list[str]:
    """One word per threshold axis (an auto threshold's two axes make one word)."""
    from tram.agents.ensemble.calibration import AUTO_AXIS, AUTO_EPISODES

    thresholds = thresholds or {}
    arrow = "->" if ascii else "→"
    out = []
    for k, v in thresholds.items():
        if k == AUTO_EPISODES:
            continue
        if k == AUTO_AXIS:
            got = (resolved or {}).get(CV_SAFE) or ()
            values = "/".join(f"{x:.3g}" for x in got)
            if short:
                out.append(f"auto p{v:g}" + (f"{arrow}{values}" if got else ""))
            else:
                n = thresholds.get(AUTO_EPISODES)
                word = f"{CV_SAFE}=auto p{v:g}" + (f" (n={n:g})" if n is not None else "")
                out.append(word + (f" {arrow} {values}" if got else ""))
        elif short and k == CV_SAFE:
            out.append("no criterion" if math.isinf(v) else f"c_v<{v:g}")
        else:
            out.append(f"{k.removesuffix('_threshold') if short else k}={v:g}")
    return out


def threshold_label(
    thresholds: Mapping[str, float] | None,
    resolved: Mapping[str, Sequence[float]] | None = None,
    *,
    short: bool = False,
    ascii: bool = False,
    empty: str = "",
) -> str:
    """The words joined by ", ", or `empty` for a row without thresholds."""
    return ", ".join(threshold_words(thresholds, resolved, short=short, ascii=ascii)) or empty


def agent_label(agent: str, thresholds: Mapping[str, float] | None) -> str:
    """`rpf, c_v<0.2`, `rpf, no criterion`, `rpf, auto p99`, `dqn-c`: an agent and the short
    form of its thresholds, the label of a figure's curve (an auto threshold's resolved values
    have their own column)."""
    return ", ".join(x for x in (agent, threshold_label(thresholds, short=True)) if x)
