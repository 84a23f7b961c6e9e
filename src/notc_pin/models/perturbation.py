"""Perturbation: the true robot as the nominal (controller) model changed per link (mass, length,
COM, inertia) and optionally carrying a payload; a seeded random draw of it for sweeps."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError, check_positive, check_vector
from notc_pin.models.payload import Payload, attach_payload
from notc_pin.models.urdf import _frame_parent_joint, check_inertia, child_link_name


@dataclass(frozen=True)
class LinkPerturbation:
    """How one link of the true robot differs from the nominal model.

    Attributes:
        mass_scale: true mass / nominal mass [-] (> 0).
        length_scale: scale [-] (> 0) of the link's geometry: placements of the joints and frames
            it carries, its COM position, and (with the mass) its inertia, as for a body scaled
            uniformly at its new mass: I_true = mass_scale * length_scale^2 * I_nominal.
        com_offset: added to the (scaled) COM position [m], in the link's joint frame.
        inertia_scale: extra factor on the rotational inertia about the COM [-] (> 0).
    """

    mass_scale: float = 1.0
    length_scale: float = 1.0
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("mass_scale", "length_scale", "inertia_scale"):
            object.__setattr__(
                self, name, check_positive(f"LinkPerturbation.{name}", getattr(self, name))
            )
        object.__setattr__(
            self, "com_offset", check_vector("LinkPerturbation.com_offset", self.com_offset, 3)
        )


@dataclass(frozen=True)
class Perturbation:
    """Changes that turn the nominal (controller) model into the true model; any URDF accepts it.

    Attributes:
        links: link name -> LinkPerturbation, stored as a sorted tuple of pairs.
        default: applied to every moving link not named in ``links`` (None: leave them).
        payload: a rigid payload on the true arm from the start (mass, COM, inertia on a frame),
            or None. (A payload attaching mid-run is a scenario's ``PayloadEvent``.)
    """

    links: tuple[tuple[str, LinkPerturbation], ...] = field(default_factory=tuple)
    default: LinkPerturbation | None = None
    payload: Payload | None = None

    def __init__(
        self,
        links: Mapping[str, LinkPerturbation] | Sequence = (),
        default: LinkPerturbation | None = None,
        payload: Payload | None = None,
    ) -> None:
        items = dict(links).items() if isinstance(links, Mapping) else dict(links).items()
        for name, lp in items:
            if not isinstance(lp, LinkPerturbation):
                raise ConfigError(
                    f"Perturbation link '{name}' must be a LinkPerturbation, got {type(lp).__name__}"
                )
        if default is not None and not isinstance(default, LinkPerturbation):
            raise ConfigError(
                f"Perturbation.default must be a LinkPerturbation, got {type(default).__name__}"
            )
        if payload is not None and not isinstance(payload, Payload):
            raise ConfigError(f"Perturbation.payload must be a Payload, got {payload!r}")
        object.__setattr__(self, "links", tuple(sorted(items)))
        object.__setattr__(self, "default", default)
        object.__setattr__(self, "payload", payload)

    def as_dict(self) -> dict[str, LinkPerturbation]:
        return dict(self.links)

    def to_dict(self) -> dict:
        """JSON/TOML-friendly form: link name -> field -> value; plus "default" and "payload"
        tables when set (no link may be called "default" or "payload")."""
        out: dict = {
            name: asdict(lp) | {"com_offset": list(lp.com_offset)} for name, lp in self.links
        }
        if self.default is not None:
            out["default"] = asdict(self.default) | {"com_offset": list(self.default.com_offset)}
        if self.payload is not None:
            out["payload"] = self.payload.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Mapping]) -> Perturbation:
        """Inverse of :meth:`to_dict`; unknown fields raise ConfigError naming them.

        ``{"link_name": {"mass_scale": 1.2, ...}, "default": {...}, "payload": {"frame": ...,
        "mass": 1.0, "com": [...], "inertia": [...]}}``.
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"perturbation must be a table of links, got {type(data).__name__}")
        allowed = {f.name for f in fields(LinkPerturbation)}
        links = {}
        default = payload = None
        for name, spec in data.items():
            if not isinstance(spec, Mapping):
                raise ConfigError(f"perturbation of link '{name}' must be a table, got {spec!r}")
            if name == "payload":
                payload = Payload.from_dict(spec)
                continue
            unknown = set(spec) - allowed
            if unknown:
                raise ConfigError(
                    f"perturbation of link '{name}' has unknown fields {sorted(unknown)}; "
                    f"allowed: {sorted(allowed)}"
                )
            try:
                lp = LinkPerturbation(**spec)
            except ConfigError as exc:
                raise ConfigError(f"perturbation of link '{name}': {exc}") from None
            if name == "default":
                default = lp
            else:
                links[name] = lp
        return cls(links, default, payload)


def _range(name: str, value) -> tuple[float, float]:
    lo, hi = check_vector(name, value, 2)
    if lo > hi:
        raise ConfigError(f"{name} = {value!r} must be (low, high) with low <= high")
    return lo, hi


@dataclass(frozen=True)
class PerturbationDistribution:
    """A seeded random draw of a :class:`Perturbation` (for sweeps): independently per moving
    link, factors uniform in the given (low, high) ranges and a COM offset uniform in
    +-com_offset [m] per axis.

    Attributes:
        mass_scale, inertia_scale, length_scale: (low, high) ranges [-], low > 0.
        com_offset: half-width of the uniform COM offset per axis [m] (>= 0).
        links: link names to perturb; empty: every moving link.
    """

    mass_scale: tuple[float, float] = (0.8, 1.2)
    inertia_scale: tuple[float, float] = (1.0, 1.0)
    length_scale: tuple[float, float] = (1.0, 1.0)
    com_offset: float = 0.0
    links: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("mass_scale", "inertia_scale", "length_scale"):
            lo, hi = _range(f"PerturbationDistribution.{name}", getattr(self, name))
            if lo <= 0:
                raise ConfigError(f"PerturbationDistribution.{name} low must be > 0, got {lo}")
            object.__setattr__(self, name, (lo, hi))
        c = float(self.com_offset)
        if not (math.isfinite(c) and c >= 0):
            raise ConfigError(
                f"PerturbationDistribution.com_offset must be >= 0 m, got {self.com_offset!r}"
            )
        object.__setattr__(self, "com_offset", c)
        object.__setattr__(self, "links", tuple(self.links))

    def sample(self, model: pin.Model, seed: int) -> Perturbation:
        """One draw from ``np.random.default_rng(seed)``; validated by applying it to ``model``."""
        if not isinstance(seed, int | np.integer):
            raise ConfigError(
                f"PerturbationDistribution.sample seed must be an integer, got {seed!r}"
            )
        rng = np.random.default_rng(int(seed))
        names = self.links or tuple(moving_links(model))
        out = {}
        for name in names:
            out[name] = LinkPerturbation(
                mass_scale=float(rng.uniform(*self.mass_scale)),
                length_scale=float(rng.uniform(*self.length_scale)),
                com_offset=tuple(float(x) for x in rng.uniform(-1, 1, 3) * self.com_offset),
                inertia_scale=float(rng.uniform(*self.inertia_scale)),
            )
        pert = Perturbation(out)
        apply_perturbation(model, pert)  # validates: link names, masses, inertias
        return pert


def moving_links(model: pin.Model) -> list[str]:
    """The link (body frame) moved by each joint, in joint order."""
    return [child_link_name(model, j) for j in range(1, model.njoints)]


def _link_joint(model: pin.Model, link: str) -> int:
    """Index of the joint that moves ``link`` as its body; errors name the link."""
    if not model.existFrame(link):
        known = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise ConfigError(f"perturbation names link '{link}', which is not in the model {known}")
    frame = model.frames[model.getFrameId(link)]
    j = _frame_parent_joint(frame)
    if frame.type != pin.FrameType.BODY or j == 0:
        raise ConfigError(f"perturbation link '{link}' is not a link moved by a joint")
    if not frame.placement.isIdentity():
        raise ConfigError(
            f"perturbation link '{link}' is fixed to another link (merged into joint "
            f"'{model.names[j]}'); perturb the moving link '{child_link_name(model, j)}' instead"
        )
    return j


def apply_perturbation(model: pin.Model, perturbation: Perturbation) -> pin.Model:
    """A perturbed copy of ``model``: the true robot (the paper's 'accurate' values for
    :func:`paper_perturbation`)."""
    true = pin.Model(model)
    todo = [(link, _link_joint(true, link), lp) for link, lp in perturbation.links]
    if perturbation.default is not None:
        named = {j for _, j, _ in todo}
        for j in range(1, true.njoints):
            if j not in named:
                todo.append((child_link_name(true, j), j, perturbation.default))
    for link, j, lp in todo:
        s = lp.length_scale
        inertia = true.inertias[j]
        mass = inertia.mass * lp.mass_scale
        com = np.asarray(inertia.lever) * s + np.asarray(lp.com_offset)
        rot = np.asarray(inertia.inertia) * (lp.mass_scale * s * s * lp.inertia_scale)
        true.inertias[j] = pin.Inertia(mass, com, rot)
        check_inertia(f"perturbed link '{link}'", true.inertias[j])
        if s != 1.0:
            for jj in range(1, true.njoints):
                if true.parents[jj] == j:
                    M = true.jointPlacements[jj]
                    true.jointPlacements[jj] = pin.SE3(M.rotation, M.translation * s)
            for f in true.frames:
                if _frame_parent_joint(f) == j and not f.placement.isIdentity():
                    f.placement = pin.SE3(f.placement.rotation, f.placement.translation * s)
    # frames are copies when read from the list: write them back through the vector
    for fid, f in enumerate(true.frames):
        true.frames[fid] = f
    if perturbation.payload is not None:
        true = attach_payload(true, perturbation.payload)
    return true


# Table I link values (inaccurate = URDF, accurate = true plant).
PAPER_LINKS_NOMINAL = {"link1": (0.25, 1.95), "link2": (0.15, 0.93)}  # (length m, mass kg)
PAPER_LINKS_TRUE = {"link1": (0.35, 2.3), "link2": (0.30, 1.2)}


def paper_perturbation() -> Perturbation:
    """The structured uncertainty of the paper: inaccurate -> accurate arm (Table I)."""
    links = {}
    for name, (a_nom, m_nom) in PAPER_LINKS_NOMINAL.items():
        a, m = PAPER_LINKS_TRUE[name]
        links[name] = LinkPerturbation(mass_scale=m / m_nom, length_scale=a / a_nom)
    return Perturbation(links)
