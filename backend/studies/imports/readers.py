"""Readers: the bytes of an upload → rows and motions. Each reader returns what it could read together with
the problems that stopped a file or a row; none of them looks at the database (that is validation's job)."""
from __future__ import annotations

import csv
import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

from django.conf import settings

from worker.motion.features import features_to_joints
from worker.motion.io import MotionFormatError, load_array, validate_features, validate_joints

from .plan import Clip, Problem

MAX_ZIP_MEMBERS = 20000

Rows = list[tuple[str, dict]]  # (where, {column: value})


class Problems(list):
    """A list of Problem with a shorthand for adding one."""

    def add(self, where: str, message: str) -> None:
        self.append(Problem(where, message))


@dataclass
class Member:
    """One usable file of a zip: where it is reported, its base name and its bytes."""

    where: str
    name: str
    data: bytes


def max_unpacked_bytes() -> int:
    """A zip may unpack to at most this many bytes in all (zip-bomb guard)."""
    return settings.MAX_UNPACKED_BYTES or 4 * settings.MAX_UPLOAD_BYTES


def read_motion(where: str, source: str, data: bytes) -> tuple[Clip | None, Problems]:
    """Validate one .npy upload with the motion core; joints (T,J,3) or features (T,D) → a Clip."""
    problems = Problems()
    limit = settings.MAX_UPLOAD_BYTES
    if len(data) > limit:
        problems.add(where, f"{len(data) / 2**20:.1f} MiB; a motion file may have at most {limit / 2**20:.1f} MiB")
        return None, problems
    try:
        arr = load_array(data, max_bytes=limit)
        if arr.ndim == 3 or (arr.ndim == 2 and arr.shape[1] in (66, 63)):
            joints, skeleton = validate_joints(arr)
            return Clip(source=source, joints=joints, skeleton=skeleton.name, fps=skeleton.fps,
                        input_format="joints"), problems
        if arr.ndim == 2:
            feats, skeleton = validate_features(arr)
            try:
                joints, _ = validate_joints(features_to_joints(feats, skeleton))
            except MotionFormatError as exc:
                problems.add(where, f"the features do not decode to a usable motion: {exc.problem}")
                return None, problems
            return Clip(source=source, joints=joints, skeleton=skeleton.name, fps=skeleton.fps,
                        input_format="features", features=feats), problems
        problems.add(where, f"array of shape {tuple(arr.shape)}: expected joints (T, 22, 3) or HumanML3D features "
                            "(T, 263)")
    except MotionFormatError as exc:
        problems.add(where, exc.problem)
    return None, problems


def _decode_text(where, data: bytes, problems: Problems) -> str | None:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        problems.add(where, f"not UTF-8 text: byte 0x{data[exc.start]:02x} on line {line}. Save the file as UTF-8 "
                            "(“CSV UTF-8” in spreadsheet programs)")
        return None
    if "\x00" in text:
        problems.add(where, "contains NUL bytes: this is not a text file")
        return None
    return text


def _header_problem(columns, wanted, kind_label) -> str | None:
    missing = [c for c in wanted if c not in columns]
    unknown = [c for c in columns if c not in wanted]
    dupes = sorted({c for c in columns if columns.count(c) > 1})
    if not (missing or unknown or dupes):
        return None
    parts = []
    if missing:
        parts.append("missing column" + ("s " if len(missing) > 1 else " ") + ", ".join(missing))
    if unknown:
        parts.append("unknown column" + ("s " if len(unknown) > 1 else " ") + ", ".join(c or "(empty)" for c in unknown))
    if dupes:
        parts.append("repeated column" + ("s " if len(dupes) > 1 else " ") + ", ".join(dupes))
    return f"{'; '.join(parts)}. A {kind_label} table has the header: {','.join(wanted)}"


def read_csv(name, data: bytes, wanted: list[str], kind_label: str) -> tuple[Rows, Problems]:
    problems = Problems()
    text = _decode_text(name, data, problems)
    if text is None:
        return [], problems
    if not text.strip():
        problems.add(name, "the file is empty")
        return [], problems
    reader = csv.reader(io.StringIO(text, newline=""))
    rows = []
    try:
        header = [h.strip().lower() for h in next(reader)]
        msg = _header_problem(header, wanted, kind_label)
        if msg:
            problems.add(f"{name} row 1", msg)
            return [], problems
        for number, row in enumerate(reader, start=2):
            where = f"{name} row {number}"
            if not any(cell.strip() for cell in row):
                continue
            if len(row) != len(header):
                extra = " (a caption that contains a comma must be in double quotes)" if len(row) > len(header) else ""
                problems.add(where, f"{len(row)} fields, but the header has {len(header)}{extra}")
                continue
            rows.append((where, {h: cell.strip() for h, cell in zip(header, row)}))
    except csv.Error as exc:
        problems.add(f"{name} row {reader.line_num}", f"malformed CSV: {exc}")
        return [], problems
    return rows, problems


def read_json(name, data: bytes, wanted: list[str], kind_label: str) -> tuple[Rows, Problems]:
    problems = Problems()
    text = _decode_text(name, data, problems)
    if text is None:
        return [], problems
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        problems.add(name, f"not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}")
        return [], problems
    if not isinstance(doc, list):
        problems.add(name, f"expected a JSON array of objects with keys {', '.join(wanted)}; "
                           f"got a {type(doc).__name__}")
        return [], problems
    rows = []
    for number, entry in enumerate(doc, start=1):
        where = f"{name} entry {number}"
        if not isinstance(entry, dict):
            problems.add(where, f"expected an object with keys {', '.join(wanted)}; got {json.dumps(entry)[:60]}")
            continue
        msg = _header_problem(list(entry), wanted, kind_label)
        if msg:
            problems.add(where, msg.replace("column", "key").replace("the header", "the keys"))
            continue
        values, bad = {}, False
        for key in wanted:
            value = entry[key]
            if key == "item_id" and isinstance(value, int) and not isinstance(value, bool):
                value = str(value)
            if not isinstance(value, str):
                problems.add(where, f"{key} must be a string; got {json.dumps(value)[:60]}")
                bad = True
                continue
            values[key] = value.strip()
        if not bad:
            rows.append((where, values))
    return rows, problems


def read_table(where: str, name: str, data: bytes, wanted: list[str], kind_label: str) -> tuple[Rows, Problems]:
    """A .csv or a .json table (chosen by `name`'s suffix) → its rows."""
    reader = read_csv if name.lower().endswith(".csv") else read_json
    return reader(where, data, wanted, kind_label)


def read_zip(name: str, data: bytes, caption: bool) -> tuple[list[Member], list[Member], Problems]:
    """A zip → its motion files and its tables (each a Member), after the archive-level guards.
    `caption` (a caption-ranking study) only shapes the hint about what a zip may hold."""
    problems = Problems()
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile:
        problems.add(name, "not a valid zip archive")
        return [], [], problems
    members = [i for i in zf.infolist() if not i.is_dir() and "__MACOSX/" not in i.filename
               and not Path(i.filename).name.startswith(".")]
    if len(members) > MAX_ZIP_MEMBERS:
        problems.add(name, f"{len(members)} files; a zip may hold at most {MAX_ZIP_MEMBERS}")
        return [], [], problems
    limit, total_limit = settings.MAX_UPLOAD_BYTES, max_unpacked_bytes()
    total = sum(i.file_size for i in members)
    if total > total_limit:
        problems.add(name, f"unpacks to {total / 2**20:.1f} MiB, more than the {total_limit / 2**20:.1f} MiB allowed "
                           "(zip-bomb guard): split it into smaller zips")
        return [], [], problems
    seen: dict[str, str] = {}
    tables, motions = [], []
    for info in members:
        base = Path(info.filename).name
        where = f"{name}: {info.filename}"
        if base in seen:
            problems.add(where, f"same file name as {seen[base]}: every member needs a unique name")
            continue
        seen[base] = info.filename
        if info.flag_bits & 0x1:
            problems.add(where, "encrypted: upload an unencrypted zip")
            continue
        if info.file_size > limit:
            problems.add(where, f"unpacks to {info.file_size / 2**20:.1f} MiB; a file may have at most "
                                f"{limit / 2**20:.1f} MiB")
            continue
        suffix = Path(base).suffix.lower()
        if suffix not in (".npy", ".csv", ".json"):
            what = "a nested zip is not supported" if suffix == ".zip" else "unexpected file"
            problems.add(where, f"{what}: a zip holds <item_id>.npy"
                                + ("" if caption else ", <item_id>__<system>.npy")
                                + " and .csv/.json tables")
            continue
        try:
            with zf.open(info) as fh:
                content = fh.read(info.file_size + 1)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, OSError, EOFError) as exc:
            problems.add(where, f"cannot be unpacked: {exc}")
            continue
        if len(content) > info.file_size:
            problems.add(where, "holds more data than its header declares: the archive is corrupt")
            continue
        (motions if suffix == ".npy" else tables).append(Member(where, base, content))
    return motions, tables, problems
