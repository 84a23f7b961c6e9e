"""Result of a run: named time series, the run's configuration and its metrics; CSV + JSON files.

CSV layout: a header line of column names, then one row per control instant. The first column is
``t`` [s]; per-joint signals are named ``<signal><joint>`` with joints counted from 1 (``em1``,
``v_pd2``); scalar signals keep their name (``nn_weight_norm``). The JSON beside it holds the
configuration, the metrics, the status ("ok" or "diverged"), the signal list, the SHA-256 of the
CSV (``csv_sha256``) and of each of its columns, and its own (``meta_sha256``), so an edited table
or JSON is refused on load, and so is a CSV beside the JSON of another write (a mismatched pair).
A save writes both files to temporary names and renames the CSV, then the JSON
(:func:`write_pair`); the next open or save completes or removes what a killed save left.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from notc_pin.errors import ConfigError

FORMAT_VERSION = 1
NEVER = "never"
"""How an infinite time (a disturbance never eliminated) is written on screen, in JSON and CSV."""

# Units of the logged signals (joint side unless "motor side").
SIGNAL_UNITS = {
    "q_des": "rad, desired joint angle",
    "q": "rad, joint angle of the true arm",
    "q_meas": "rad, joint angle as measured by the controller (encoder grid, then noise)",
    "dq_est": "rad/s, joint velocity estimate the controller gets (filtered difference of q_meas)",
    "i_meas": "A, mean motor current of the period just ended, as the current sensor measured it",
    "dq_des": "rad/s, desired joint velocity",
    "dq": "rad/s, joint velocity",
    "thm_des": "rad, desired motor position (motor side, n q_des)",
    "thm": "rad, motor position (motor side; n q with rigid gears, the rotor angle with elastic ones)",
    "q_motor": "rad, rotor angle seen from the joint, theta_m / n (elastic joints)",
    "dq_motor": "rad/s, rotor speed seen from the joint, omega_m / n (elastic joints)",
    "tau_spring": "N m, torque the elastic gear transmits to the link (joint side)",
    "z_bristle": "rad, LuGre bristle deflection per joint",
    "em": "rad, motor position error n (q_des - q) (motor side)",
    "dem": "rad/s, motor speed error (motor side)",
    "current": "A, motor current",
    "voltage": "V, total motor voltage applied (after the drive, if any)",
    "v_cmd": "V, motor voltage commanded by the controller (logged with a drive or a delay)",
    "v_pd": "V, PD output",
    "v_ffc": "V, feedforward (inverse motor model) output",
    "v_ct": "V, computed-torque output",
    "v_nn": "V, NOTC network output",
    "tau_ext": "N m, external (unstructured) joint torque on the true arm",
    "tau_load": "N m, torque the gear transmits to the true arm, M q'' + h - tau_ext",
    "dist_motor": "N m (motor side), total disturbance torque on the motor inertia, Figs. 7-8",
    "nn_weight_norm": "-, Frobenius norm of the network's weights and biases",
    "nn_output_weight_norm": "-, Frobenius norm of the output-layer weights (nn-lewis)",
    "id_error": "N m, joint side: the learning controller's torque prediction minus the torque "
    "the motors delivered",
    "tau_motor_est": "N m, joint side: the torque the motors delivered, as the controller estimates "
    "it (n K_m i)",
    "ddq_est": "rad/s^2, joint acceleration estimate of notc-id (velocity difference over Ts)",
    "tau_nn": "N m, joint side: the network's torque (notc-id: at the reference; nn-lewis: its "
    "compensation term)",
    "v_fb": "V, feedback voltage of nn-lewis (K_v r through the motor model)",
    "v_emf": "V, the motor model's back-EMF and speed term (nn-lewis)",
    "r": "rad/s, filtered tracking error r = e' + Lambda e (nn-lewis)",
}


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path`` and rename it into place; the file gets
    the usual permissions (0666 less the umask: 0644 under umask 022), not mkstemp's 0600."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class Result:
    """Named time series of one run.

    Attributes:
        time: sample times [s], shape (N,).
        signals: name -> array of shape (N, nv) (per joint) or (N,) (scalar).
        joint_names: names of the joints, in order.
        config: JSON-friendly description of the run.
        metrics: name -> number, filled by :mod:`notc_pin.analysis.metrics`.
        status: "ok", or "diverged" when the run stopped early (``message`` says why).
    """

    def __init__(
        self,
        time: np.ndarray,
        signals: Mapping[str, np.ndarray],
        joint_names: tuple[str, ...],
        config: dict | None = None,
        metrics: dict | None = None,
        status: str = "ok",
        message: str = "",
    ) -> None:
        self.time = np.asarray(time, dtype=float)
        self.signals = {k: np.asarray(v, dtype=float) for k, v in signals.items()}
        for k, v in self.signals.items():
            if v.shape[0] != self.time.shape[0]:
                raise ConfigError(
                    f"signal '{k}' has {v.shape[0]} samples, time has {self.time.size}"
                )
        self.joint_names = tuple(joint_names)
        self.config = dict(config or {})
        self.metrics = dict(metrics or {})
        self.status = status
        self.message = message

    @property
    def nv(self) -> int:
        return len(self.joint_names)

    def __getitem__(self, name: str) -> np.ndarray:
        """A signal by name (``em``: shape (N, nv)), or a column of the CSV by its header name:
        ``t`` (the sample times), ``em1`` (joint 1 of ``em``, shape (N,)), a scalar signal."""
        if name in self.signals:
            return self.signals[name]
        column = self._column(name)
        if column is None:
            raise KeyError(
                f"no signal or column '{name}'; signals are {sorted(self.signals)} (columns: "
                "t, a scalar signal, or <signal><joint> with joints from 1, e.g. em1)"
            )
        return column

    def __contains__(self, name: str) -> bool:
        return name in self.signals or self._column(name) is not None

    def _column(self, name: str) -> np.ndarray | None:
        """The CSV column ``name`` (as :meth:`columns` names it), or None."""
        if not isinstance(name, str):
            return None
        if name == "t":
            return self.time
        k = len(name)
        while (
            k > 1 and name[k - 1] in "0123456789"
        ):  # every split <signal><joint>, longest joint first
            k -= 1
            arr, digits = self.signals.get(name[:k]), name[k:]
            if arr is not None and arr.ndim == 2 and not digits.startswith("0"):
                if int(digits) <= arr.shape[1]:
                    return arr[:, int(digits) - 1]
        return None

    def every(self, k: int) -> Result:
        """The result with every ``k``-th row (rows 0, k, 2k, ...; the last row too, so the
        run's end stays in), the same configuration and metrics; ``k`` = 1: itself."""
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ConfigError(f"log_every must be an integer >= 1, got {k!r}")
        if k == 1 or self.time.size <= 1:
            return self
        rows = np.arange(0, self.time.size, k)
        if rows[-1] != self.time.size - 1:
            rows = np.append(rows, self.time.size - 1)
        return Result(
            self.time[rows],
            {name: a[rows] for name, a in self.signals.items()},
            self.joint_names,
            self.config,
            self.metrics,
            self.status,
            self.message,
        )

    def window(self, t0: float, t1: float) -> np.ndarray:
        """Boolean mask of the samples with t0 <= t < t1 [s]."""
        t_end = float(self.time[-1]) if self.time.size else 0.0
        if not (self.time.size and t0 < t1 and t0 >= float(self.time[0]) - 1e-9):
            raise ConfigError(f"window [{t0}, {t1}) s is empty or outside the run [0, {t_end}] s")
        if t1 > t_end + 1e-6 + (self.time[1] - self.time[0] if self.time.size > 1 else 0):
            raise ConfigError(f"window [{t0}, {t1}) s ends after the run's last sample {t_end} s")
        eps = 1e-9
        return (self.time >= t0 - eps) & (self.time < t1 - eps)

    # --- files ----------------------------------------------------------------------------
    def column_names(self) -> list[str]:
        """The CSV's column names: ``t``, scalar signals by name, ``<signal><joint>``."""
        names = ["t"]
        for key, arr in self.signals.items():
            if arr.ndim == 1:
                names.append(key)
            else:
                names.extend(f"{key}{j + 1}" for j in range(arr.shape[1]))
        return names

    def columns(self) -> tuple[list[str], np.ndarray]:
        """CSV column names and the (N, ncol) table."""
        return self.column_names(), self._table(0, self.time.size)

    def to_csv_text(self) -> str:
        """The CSV as :meth:`save` writes it (every float by ``repr``, so it reads back exact)."""
        return "".join(text for text, _ in self._csv_chunks())

    def _csv_chunks(self, rows: int = 2000):
        """The CSV text in pieces: the header, then (text, table) of at most ``rows`` rows."""
        yield ",".join(self.column_names()) + "\n", None
        for k in range(0, self.time.size, rows):
            table = self._table(k, k + rows)
            yield "".join(",".join(map(repr, row)) + "\n" for row in table.tolist()), table

    def _table(self, k0: int, k1: int) -> np.ndarray:
        cols = [self.time[k0:k1, None]]
        cols += [a[k0:k1, None] if a.ndim == 1 else a[k0:k1] for a in self.signals.values()]
        return np.hstack(cols)

    def meta(self, csv_text: str | None = None) -> dict:
        """The JSON table; ``csv_text`` (the CSV as written) adds its SHA-256 and its columns'."""
        extra = {} if csv_text is None else _csv_hashes(self.column_names(), csv_text)
        return extra | self._meta_body()

    def _meta_body(self) -> dict:
        return {
            "format_version": FORMAT_VERSION,
            "status": self.status,
            "message": self.message,
            "joint_names": list(self.joint_names),
            "samples": int(self.time.size),
            "signals": {
                k: ("scalar" if v.ndim == 1 else "per_joint") for k, v in self.signals.items()
            },
            "units": {k: SIGNAL_UNITS.get(k, "") for k in self.signals},
            "config": self.config,
            "metrics": _jsonable(self.metrics),
        }

    def save(self, path: str | Path, stem: str | None = None, lock: bool = True):
        """Write ``path.csv`` and ``path.json`` as one and return both paths. The stem is kept
        whole (``out/notc.lr0.01`` -> ``out/notc.lr0.01.csv``); a trailing ``.csv`` or ``.json``
        is dropped. With ``stem``, ``path`` is a folder: ``save(folder, stem)``.

        Both files go to hidden temporary names first; the CSV is renamed into place, then the
        JSON, which holds the CSV's SHA-256 and its own (:func:`write_pair`). Killed at any
        instant, the stem then opens as the old result or as the new one. ``lock``: take the
        stem's lock (:mod:`notc_pin.sim.locks`); False when the caller holds it."""
        csv_path, json_path = result_paths(Path(path) / stem if stem is not None else path)
        write_pair(self, csv_path, json_path, lock=lock)
        return csv_path, json_path

    @classmethod
    def load(cls, path: str | Path) -> Result:
        """Read a result saved by :meth:`save`: ``path`` is its stem (kept whole, dots included)
        or its ``.csv`` or ``.json`` file. Both files are required; a JSON or CSV whose SHA-256
        differs from the one the JSON records is refused, and so is a CSV and JSON of different
        writes (a mismatched pair). A save that was killed between its two renames is completed
        first (:func:`recover_pair`)."""
        csv_path, json_path = result_paths(path)
        for p in (csv_path, json_path):
            if not p.is_file():
                raise ConfigError(f"result file not found: {p}")
        meta = read_metadata(json_path)
        for key in ("joint_names", "samples", "signals"):
            if key not in meta:
                raise ConfigError(f"result metadata {json_path} has no '{key}' field")
        raw = csv_path.read_bytes()
        expected = meta.get("csv_sha256")
        digest = hashlib.sha256(raw).hexdigest()
        recovered = recover_pair(csv_path, json_path, digest)
        if recovered is not None and expected != digest:
            meta, expected = recovered, recovered.get("csv_sha256")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(f"result table {csv_path} is corrupt: not UTF-8 text") from None
        lines = text.splitlines()
        header = lines[0].strip().split(",") if lines else [""]
        table = _parse_table(csv_path, lines[1:], len(header))
        if expected is not None and digest != expected:
            raise ConfigError(_mismatch(csv_path, json_path, meta, header, table))
        if header[0] != "t":
            raise ConfigError(f"result table {csv_path}: first column must be 't', got {header[0]}")
        if table.shape[0] != meta["samples"]:
            raise ConfigError(
                f"result table {csv_path} has {table.shape[0]} rows, its metadata says "
                f"{meta['samples']}: the file is truncated or was edited"
            )
        if table.shape[1] != len(header):
            raise ConfigError(
                f"result table {csv_path} has {table.shape[1]} columns, header has {len(header)}"
            )
        index = {name: k for k, name in enumerate(header)}
        nv = len(meta["joint_names"])
        signals = {}
        for key, kind in meta["signals"].items():
            names = [key] if kind == "scalar" else [f"{key}{j + 1}" for j in range(nv)]
            missing = [n for n in names if n not in index]
            if missing:
                raise ConfigError(f"result table {csv_path} lacks columns {missing}")
            cols = table[:, [index[n] for n in names]]
            signals[key] = cols[:, 0] if kind == "scalar" else cols
        return cls(
            table[:, 0],
            signals,
            tuple(meta["joint_names"]),
            meta.get("config", {}),
            _from_json(meta.get("metrics", {})),
            meta.get("status", "ok"),
            meta.get("message", ""),
        )


def result_paths(path: str | Path) -> tuple[Path, Path]:
    """The CSV and JSON paths of a result: ``path`` is the stem (kept whole, dots included) or
    either file (a trailing ``.csv`` or ``.json`` is dropped)."""
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".csv", ".json") else path
    return stem.with_name(stem.name + ".csv"), stem.with_name(stem.name + ".json")


TEMP_RE = r"\.(\d+)\.([0-9a-f]{8})\.(csv|json)\.tmp"
"""The tail of a result's temporary file names: ``.NAME.<pid>.<8 hex>.csv.tmp`` (and .json)."""


def _replace(src: Path, dst: Path) -> None:
    """Rename ``src`` over ``dst`` (one file operation of a save: tests delay or kill here)."""
    os.replace(src, dst)


def _temps(csv_path: Path) -> list[Path]:
    """The temporary files of the stem of ``csv_path`` that a save left in its folder."""
    import re

    name = csv_path.name[: -len(".csv")]
    pattern = re.compile("^" + re.escape("." + name) + TEMP_RE + "$")
    try:
        entries = os.listdir(csv_path.parent)
    except OSError:
        return []
    return sorted(csv_path.parent / e for e in entries if pattern.match(e))


def _column_hashes(names, table: np.ndarray, hashes: dict | None = None) -> dict:
    """Per CSV column, the running SHA-256 of its cells (``repr`` of each value, a newline
    after each): updated in place from ``table`` rows."""
    hashes = {n: hashlib.sha256() for n in names} if hashes is None else hashes
    for j, n in enumerate(names):
        hashes[n].update(("\n".join(map(repr, table[:, j].tolist())) + "\n").encode("ascii"))
    return hashes


def _csv_hashes(names, csv_text: str) -> dict:
    """The CSV's SHA-256 and its columns' (:func:`_column_hashes`, 16 hex each) from its text."""
    lines = csv_text.splitlines()[1:]
    table = np.loadtxt(lines, delimiter=",", ndmin=2) if lines else np.empty((0, len(names)))
    cols = _column_hashes(names, table)
    return {
        "csv_sha256": _sha256(csv_text),
        "csv_columns_sha256": {n: h.hexdigest()[:16] for n, h in cols.items()},
    }


def meta_hash(meta: Mapping) -> str:
    """The SHA-256 a result's JSON records of itself (``meta_sha256``): of the JSON's fields
    but that one, as ``json.dumps(..., sort_keys=True)`` writes them."""
    body = {k: v for k, v in meta.items() if k != "meta_sha256"}
    return _sha256(json.dumps(body, sort_keys=True))


def _fsync_write(path: Path, chunks) -> None:
    """Write text ``chunks`` to a new file ``path`` (0666 less the umask) and fsync it."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
        for chunk in chunks:
            f.write(chunk)
        f.flush()
        os.fsync(f.fileno())


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_pair(result: Result, csv_path: Path, json_path: Path, lock: bool = True) -> None:
    """Write a result's CSV and JSON as one (see :meth:`Result.save`).

    Under the stem's lock: leftovers of an earlier save are recovered or removed
    (:func:`recover_pair`), both files are written to ``.NAME.<pid>.<8 hex>.csv.tmp`` / ``.json.tmp``
    and fsynced, the CSV is renamed into place, then the JSON. The JSON records the CSV's
    SHA-256 (``csv_sha256``), each column's (``csv_columns_sha256``) and its own
    (``meta_sha256``, :func:`meta_hash`)."""
    import secrets
    from contextlib import nullcontext

    from notc_pin.sim.locks import locked

    stem = csv_path.with_name(csv_path.name[: -len(".csv")])
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    guard = locked(stem, f"result {stem}.csv/.json") if lock else nullcontext()
    with guard:
        recover_pair(csv_path, json_path, lock=False)
        token = f"{os.getpid()}.{secrets.token_hex(4)}"
        tmp_csv = stem.with_name(f".{stem.name}.{token}.csv.tmp")
        tmp_json = stem.with_name(f".{stem.name}.{token}.json.tmp")
        names = result.column_names()
        digest, cols = hashlib.sha256(), {n: hashlib.sha256() for n in names}
        renamed = False
        try:

            def hashed():
                for text, table in result._csv_chunks():
                    digest.update(text.encode("utf-8"))
                    if table is not None:
                        _column_hashes(names, table, cols)
                    yield text

            _fsync_write(tmp_csv, hashed())
            meta = {
                "csv_sha256": digest.hexdigest(),
                "csv_columns_sha256": {n: h.hexdigest()[:16] for n, h in cols.items()},
            } | result._meta_body()
            meta = json.loads(json.dumps(meta))  # as it reads back, for its own hash
            meta["meta_sha256"] = meta_hash(meta)
            _fsync_write(tmp_json, [json.dumps(meta, indent=2, sort_keys=True) + "\n"])
            _replace(tmp_csv, csv_path)
            renamed = True
            _replace(tmp_json, json_path)
            _fsync_dir(csv_path.parent)
        except BaseException:
            if renamed and tmp_json.exists():  # the new CSV is in place: finish with its JSON
                try:
                    _replace(tmp_json, json_path)
                except OSError:
                    pass  # left for the next open (recover_pair)
            else:
                for tmp in (tmp_csv, tmp_json):
                    tmp.unlink(missing_ok=True)
            raise


def recover_pair(
    csv_path: Path, json_path: Path, digest: str | None = None, lock: bool = True
) -> dict | None:
    """Complete or clear what a killed save of this stem left behind.

    When the CSV in place (SHA-256 ``digest``, computed if None) is not the one the JSON
    records, a leftover ``.json.tmp`` of the stem that records it (and matches its own hash) is
    renamed over the JSON and returned, parsed: the save is completed. The stem's other
    leftovers are removed. This happens under the stem's lock (``lock``: take it, without
    waiting; False: the caller holds it); when another process holds it, nothing is renamed or
    removed, and the matching JSON is still returned."""
    from notc_pin.sim.locks import Lock, lock_path

    stem = csv_path.with_name(csv_path.name[: -len(".csv")])
    temps = _temps(csv_path)
    if not temps and not (lock and lock_path(stem).exists()):  # nothing left behind
        return None
    found = None
    if csv_path.is_file():
        if digest is None:
            digest = hashlib.sha256(csv_path.read_bytes()).hexdigest()
        current = _read_json(json_path)
        if current is None or current.get("csv_sha256") != digest:
            for tmp in temps:
                meta = _read_json(tmp) if tmp.name.endswith(".json.tmp") else None
                if meta and meta.get("csv_sha256") == digest and _self_consistent(meta):
                    found = (tmp, meta)
                    break
    held = None
    if lock:  # also takes over (and so removes) the lock file of a killed writer
        try:
            held = Lock(stem, "", 0.0)
        except (ConfigError, OSError):  # a writer is at work (or the folder is read-only)
            return None if found is None else found[1]
    try:
        if found is not None:
            _replace(found[0], json_path)
        for tmp in temps:
            tmp.unlink(missing_ok=True)
    except OSError:
        pass  # e.g. a read-only folder: the pair is still read right
    finally:
        if held is not None:
            held.release()
    return None if found is None else found[1]


def _read_json(path: Path) -> dict | None:
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return meta if isinstance(meta, dict) else None


def _self_consistent(meta: Mapping) -> bool:
    """Whether a result's JSON matches the SHA-256 it records of itself (True when it records
    none: written before the JSON was hashed)."""
    recorded = meta.get("meta_sha256")
    return recorded is None or recorded == meta_hash(meta)


def _mismatch(csv_path: Path, json_path: Path, meta: Mapping, header, table) -> str:
    """Why a CSV does not match its JSON: an edit (a few columns differ from the ones the
    JSON records) or a mismatched pair (files of different writes)."""
    recorded = meta.get("csv_columns_sha256")
    if not isinstance(recorded, dict):
        return (
            f"result table {csv_path} does not match {json_path.name} (its SHA-256 differs from "
            "the one recorded): it was changed after it was written, or the two files come "
            "from different writes"
        )
    mine = {n: h.hexdigest()[:16] for n, h in _column_hashes(header, table).items()}
    names = sorted(
        set(recorded) | set(mine),
        key=lambda n: (n not in mine, header.index(n) if n in mine else 0),
    )
    differ = [n for n in names if recorded.get(n) != mine.get(n)]
    rows, samples = table.shape[0], meta.get("samples")
    if set(header) == set(recorded) and isinstance(samples, int) and rows < samples:
        return (
            f"result table {csv_path} has {rows} rows, its metadata says {samples}: the file is "
            "truncated or was edited"
        )
    if rows == samples and 2 * len(differ) <= len(names):
        cols = ", ".join(differ[:4]) + (" ..." if len(differ) > 4 else "") or "none (text only)"
        return (
            f"result table {csv_path} was changed after it was written (its SHA-256 differs "
            f"from the one {json_path.name} records; columns that differ: {cols})"
        )
    return (
        f"result {csv_path.with_suffix('')}: {csv_path.name} and {json_path.name} do not belong "
        "together (a mismatched pair: the two files come from different writes, e.g. a save of "
        "an older version that was interrupted, or files copied by hand); write the run again"
    )


NOT_IDENTITY_KEYS = frozenset({"wall_time_s", "wall_s", "cpu_s", "timing", "urdf_resolved"})
"""Fields of a run's record that may differ between two runs of the same scenario: timings, and
where the URDF was found on this machine."""


def same_run(recorded, scenario) -> bool:
    """Whether two scenario records (``config.scenario`` of a result's JSON) describe the same
    run: equal as JSON, :data:`NOT_IDENTITY_KEYS` aside."""
    return _plain(recorded) == _plain(scenario)


def _plain(obj):
    """``obj`` as JSON reads it back, without :data:`NOT_IDENTITY_KEYS`."""
    obj = json.loads(json.dumps(_jsonable(obj), sort_keys=True, default=str))

    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k not in NOT_IDENTITY_KEYS}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return strip(obj)


def _first_difference(a, b, where: str = "") -> str:
    """The dotted key where two JSON values first differ ('' when they are equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b or a[k] != b[k]:
                sub = f"{where}.{k}" if where else str(k)
                if k in a and k in b:
                    return _first_difference(a[k], b[k], sub)
                return sub
        return ""
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            if x != y:
                return _first_difference(x, y, f"{where}[{k}]")
        return ""
    return where if a != b else ""


def check_replace(
    path: str | Path,
    scenario: Mapping | None,
    overwrite: bool = False,
    hint: str = "give another --out or --name, or pass --overwrite to replace it",
) -> None:
    """Refuse (ConfigError, one line) to write a result over files that hold another run.

    ``path`` is the result's stem (as for :meth:`Result.save`). Nothing there, files that hold
    the same run (their JSON records ``scenario`` as ``config.scenario``: :func:`same_run`) or
    ``overwrite``: returns. A CSV or JSON whose run is another one, or cannot be told (one file
    alone, an unreadable JSON, no recorded scenario), is refused; ``hint`` ends the message."""
    csv_path, json_path = result_paths(path)
    if overwrite or not (csv_path.exists() or json_path.exists()):
        return
    where = f"{csv_path.with_suffix('')}.csv/.json"
    why = None
    if not json_path.is_file():
        why = f"{csv_path.name} is there without {json_path.name}, so its run cannot be told"
    else:
        try:
            meta = json.loads(json_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            meta = None
        recorded = (meta.get("config") or {}).get("scenario") if isinstance(meta, dict) else None
        if not isinstance(recorded, dict):
            why = (
                f"{json_path.name} records no scenario (config.scenario), so its run cannot be told"
            )
        elif scenario is None or not same_run(recorded, scenario):
            diff = "" if scenario is None else _first_difference(_plain(recorded), _plain(scenario))
            name = recorded.get("name")
            why = f"they hold another run ({name!r}" + (f", differs in {diff}" if diff else "")
            why += ")"
    if why is not None:
        raise ConfigError(f"refusing to replace {where}: {why}; {hint}")


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _parse_table(csv_path: Path, rows: list[str], ncol: int) -> np.ndarray:
    """The numbers of the CSV rows; ConfigError naming the first bad line (1 = the header)."""
    if not rows:
        return np.empty((0, ncol))
    try:
        return np.loadtxt(rows, delimiter=",", ndmin=2)
    except ValueError:
        pass  # find the bad line for the message
    for k, line in enumerate(rows):
        cells = line.split(",")
        if len(cells) != ncol:
            raise ConfigError(
                f"result table {csv_path} is corrupt: line {k + 2} has {len(cells)} values, "
                f"the header has {ncol}"
            )
        try:
            [float(c) for c in cells]
        except ValueError:
            raise ConfigError(
                f"result table {csv_path} is corrupt: line {k + 2} holds a value that is not a "
                "number"
            ) from None
    raise ConfigError(f"result table {csv_path} is corrupt: it is not a table of numbers")


def read_metadata(json_path: str | Path) -> dict:
    """The JSON of a result (its configuration, metrics, signal list); ConfigError names a
    missing or unreadable file."""
    json_path = Path(json_path)
    if not json_path.is_file():
        raise ConfigError(f"result file not found: {json_path}")
    try:
        meta = json.loads(json_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"result metadata {json_path} is not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise ConfigError(f"result metadata {json_path} is not a JSON table")
    if not _self_consistent(meta):
        raise ConfigError(
            f"result metadata {json_path} was changed after it was written (its SHA-256 differs "
            "from the one it records, meta_sha256)"
        )
    return meta


def format_value(x) -> str:
    """A metric for the screen: numbers with 4 significant digits, lists element by element,
    an infinite time as :data:`NEVER`, NaN as "n/a", an undefined metric (None) as "null"."""
    if x is None:
        return "null"
    if isinstance(x, list | tuple | np.ndarray):
        return "[" + ", ".join(format_value(v) for v in x) + "]"
    if isinstance(x, bool) or not isinstance(x, int | float | np.integer | np.floating):
        return str(x)
    if isinstance(x, int | np.integer):
        return str(int(x))
    x = float(x)
    if math.isnan(x):
        return "n/a"
    return f"{x:.4g}" if math.isfinite(x) else csv_cell(x)


def csv_cell(x: float) -> str:
    """A number as a table cell: ``repr`` (every digit), :data:`NEVER` for +inf."""
    return NEVER if math.isinf(x) and x > 0 else repr(float(x))


def _from_json(obj):
    """Metrics read back from JSON: :data:`NEVER` -> inf, so they compare as numbers."""
    if isinstance(obj, dict):
        return {k: _from_json(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_from_json(v) for v in obj]
    return math.inf if obj == NEVER else obj


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, float | np.floating):
        x = float(obj)
        if math.isinf(x) and x > 0:
            return NEVER
        return x if math.isfinite(x) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
