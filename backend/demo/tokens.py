"""The token gallery: every codebook entry of the demo tokenizer decoded alone into its segment (4 frames at
20 fps), with how often the tokenizer picks it on the corpus. One gallery per checkpoint, computed once on a
model worker (`demo.token_gallery`); the segments are kept as one `.npy` and served as `.mclip` per token."""
import io

import numpy as np
from django.core.files.base import ContentFile
from django.core.files.storage import default_storage

from worker.motion import clip_format
from worker.motion.wire import decode_joints

PAGE = 12  # players per page: a browser keeps only so many WebGL contexts


def segments_name(req) -> str:
    return f"demo/tokens/{req.uid}.npy"


def store_gallery(req, value: dict) -> dict:
    n, unit = int(value["n_codes"]), int(value["unit"])
    flat = decode_joints(value["segments"], name="token segments")
    if len(flat) != n * unit:
        raise ValueError(f"{n} codes of {unit} frames but {len(flat)} frames of segments")
    segments = flat.reshape(n, unit, *flat.shape[1:])
    if segments.shape[0] != n or len(value["usage"]) != n:
        raise ValueError(f"{n} codes but {segments.shape[0]} segments and {len(value['usage'])} usage counts")
    buf = io.BytesIO()
    np.save(buf, segments.astype(np.float32), allow_pickle=False)
    name = segments_name(req)
    if default_storage.exists(name):
        default_storage.delete(name)
    default_storage.save(name, ContentFile(buf.getvalue()))
    return {k: value[k] for k in ("checkpoint", "n_codes", "unit", "fps", "skeleton", "usage", "corpus_clips")}


def segment_mclip(req, code: int) -> bytes:
    with default_storage.open(segments_name(req), "rb") as f:
        segments = np.load(f, allow_pickle=False)
    if not 0 <= code < len(segments):
        raise IndexError(f"token {code} does not exist: the codebook has {len(segments)} entries")
    return clip_format.encode(segments[code], req.result["skeleton"], req.result["fps"])


def ranked(usage: list[int]) -> list[dict]:
    total = sum(usage) or 1
    order = sorted(range(len(usage)), key=lambda c: (-usage[c], c))
    return [{"code": c, "count": usage[c], "share": 100 * usage[c] / total, "rank": r + 1} for r, c in enumerate(order)]


def usage_svg(usage: list[int], width: int = 900, height: int = 160) -> str:
    """Tokens by usage, most used first (a rank-frequency plot; the long flat tail is the unused codes)."""
    counts = sorted(usage, reverse=True)
    top = max(counts) or 1
    bw = width / max(1, len(counts))
    bars = "".join(f'<rect x="{i * bw:.2f}" y="{height - 20 - (c / top) * (height - 30):.1f}" width="{max(bw, 0.5):.2f}" '
                   f'height="{(c / top) * (height - 30):.1f}"/>' for i, c in enumerate(counts) if c)
    unused = sum(1 for c in usage if c == 0)
    return (f'<svg class="token-usage" viewBox="0 0 {width} {height}" role="img" aria-label="Token usage, '
            f'most used first; {unused} of {len(usage)} tokens unused"><g fill="#2f6fdb">{bars}</g>'
            f'<text x="0" y="{height - 4}" font-size="12">most used</text>'
            f'<text x="{width}" y="{height - 4}" font-size="12" text-anchor="end">{unused} of {len(usage)} unused'
            f'</text></svg>')
