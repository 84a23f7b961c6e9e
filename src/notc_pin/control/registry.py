"""The controller registry: names -> factories that build a controller from a :class:`BuildContext`.

A controller module registers its factories itself (``@register_controller("name", params=...)``);
the registry imports every module of the :mod:`notc_pin.control` package the first time a name is
looked up, so adding a controller is one new module in that package and nothing else. A module
may instead register in a function ``register_entries()`` that it calls at import: the registry
calls it again on its first look-up (``notc_id``: ``notc-id``; ``nn_lewis``: ``nn-lewis``).

Each entry may declare a frozen dataclass of parameters (``params``): scenarios carry the values
as a table (``Scenario.controller_params``; TOML ``[controller]``; ``notc-pin run --set
controller.KEY=VALUE``; sweep keys ``controller.KEY``), validated here with the key named.

An *alias* names a base controller with the NOTC compensator wrapped around it (``notc`` is
``ct`` + NOTC): :func:`resolve` turns it into (base name, NOTC field changes).
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace

from notc_pin.errors import ConfigError, check_nonnegative


@dataclass(eq=False)
class BuildContext:
    """What a controller factory gets.

    Attributes:
        scenario: the scenario being built (its gains ``kp`` [V/rad], ``kd`` [V s/rad], ``Ts`` [s],
            ``electrical``, true arm and motors for logging).
        robot: the controller's robot model (:class:`notc_pin.models.RobotModel`).
        model_motors: the controller's motor estimates (:class:`notc_pin.models.MotorBank`).
        reference: the desired motion.
        params: the entry's validated parameters (an instance of its ``params`` class), or None.
    """

    scenario: object
    robot: object
    model_motors: object
    reference: object
    params: object = None


ControllerFactory = Callable[[BuildContext], object]


@dataclass(frozen=True)
class ControllerEntry:
    """One registered name.

    Attributes:
        name: the name scenarios use.
        factory: builds the controller (None for an alias).
        params: frozen dataclass of the entry's parameters (defaults = the documented rule), or None.
        description: one line for listings.
        base: for an alias, the base controller's name.
        notc: for an alias, the NOTC configuration fields it changes (empty: the set-up's default).
        continuous_joints: the controller runs on a model with continuous joints (nq != nv);
            an alias takes its base's (see :func:`runs_with_continuous_joints`).
        learning_rates: names of ``params`` fields that are learning rates [-]: a set-up's
            stability check may scale them all by one factor (halving until its sampled loop
            is stable, :mod:`notc_pin.scenarios.setups.check`).
    """

    name: str
    factory: ControllerFactory | None
    params: type | None = None
    description: str = ""
    base: str | None = None
    notc: tuple = field(default_factory=tuple)
    continuous_joints: bool = True
    learning_rates: tuple[str, ...] = ()

    @property
    def is_alias(self) -> bool:
        return self.base is not None


_ENTRIES: dict[str, ControllerEntry] = {}
_loaded = False


def register_controller(
    name: str,
    params: type | None = None,
    description: str = "",
    continuous_joints: bool = True,
    learning_rates: tuple[str, ...] = (),
) -> Callable[[ControllerFactory], ControllerFactory]:
    """Decorator: make a controller factory available as ``Scenario(controller=name)``.

    ``params`` is a frozen dataclass whose fields are the controller's parameters (with defaults);
    the factory finds the validated instance in ``ctx.params``. ``continuous_joints``: False if
    the controller cannot run on a model with continuous joints (nq != nv). ``learning_rates``:
    the fields of ``params`` a set-up's check may scale (:class:`ControllerEntry`)."""
    if params is not None and not is_dataclass(params):
        raise ConfigError(f"controller {name!r}: params must be a dataclass, got {params!r}")
    learning_rates = tuple(learning_rates)
    if learning_rates:
        names = {f.name for f in fields(params)} if params is not None else set()
        unknown = [k for k in learning_rates if k not in names]
        if unknown:
            raise ConfigError(
                f"controller {name!r}: learning_rates {unknown} are not fields of its params"
            )

    def deco(factory: ControllerFactory) -> ControllerFactory:
        text = description or ((factory.__doc__ or "").strip().splitlines() or [""])[0]
        _ENTRIES[name] = ControllerEntry(
            name,
            factory,
            params,
            text,
            continuous_joints=bool(continuous_joints),
            learning_rates=learning_rates,
        )
        return factory

    return deco


def register_alias(
    name: str, base: str, notc: Mapping | None = None, description: str = ""
) -> None:
    """Register ``name`` as the base controller ``base`` with NOTC wrapped around it; ``notc``
    changes fields of the NOTC configuration (e.g. ``{"inputs": "q,dq"}``)."""
    _ENTRIES[name] = ControllerEntry(
        name, None, None, description, base, tuple(sorted((notc or {}).items()))
    )


def _load_all() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    import notc_pin.control as package

    for info in pkgutil.iter_modules(package.__path__):
        if info.name not in ("registry", "base"):
            module = importlib.import_module(f"{package.__name__}.{info.name}")
            # a module that registers in a function (run at its import) registers again here,
            # so a registry emptied after the import is refilled by the next look-up
            getattr(module, "register_entries", lambda: None)()


def controller_names() -> tuple[str, ...]:
    """Every registered name (controllers and aliases), sorted."""
    _load_all()
    return tuple(sorted(_ENTRIES))


def get_entry(name: str) -> ControllerEntry:
    """The entry registered as ``name``; ConfigError lists the names otherwise."""
    _load_all()
    try:
        return _ENTRIES[name]
    except KeyError:
        raise ConfigError(
            f"unknown controller {name!r}; choose one of {list(controller_names())}"
        ) from None


def get_factory(name: str) -> ControllerFactory:
    """The factory of the (non-alias) controller ``name``; a context without ``params`` gets the
    entry's defaults."""
    entry = get_entry(name)
    if entry.factory is None:
        raise ConfigError(
            f"controller {name!r} is an alias of {entry.base!r} + NOTC, not a factory"
        )
    if entry.params is None:
        return entry.factory

    def build(ctx: BuildContext):
        if ctx.params is None:
            ctx = replace(ctx, params=entry.params())
        return entry.factory(ctx)

    return build


def resolve(name: str) -> tuple[str, dict | None]:
    """(base controller name, NOTC field changes or None when ``name`` is not an alias)."""
    entry = get_entry(name)
    if entry.is_alias:
        return entry.base, dict(entry.notc)
    return name, None


COMMON_PARAMETERS = ("clip_tolerance",)
"""Keys every controller accepts, used by the scenario builder, not by the factory:
``clip_tolerance`` [V] (>= 0) of the clipping test under a drive
(:func:`notc_pin.control.baselines.clipped_joints`; default: the drive's half quantum)."""


def parameter_names(name: str) -> tuple[str, ...]:
    """The parameter keys the controller ``name`` accepts (its base's, for an alias), then the
    :data:`COMMON_PARAMETERS`."""
    entry = get_entry(resolve(name)[0])
    own = () if entry.params is None else tuple(f.name for f in fields(entry.params))
    return (*own, *COMMON_PARAMETERS)


def make_params(name: str, values: Mapping | None = None):
    """The validated parameters of controller ``name`` (its base's, for an alias) from a table;
    ConfigError names an unknown key (listing the valid ones) or a bad value."""
    values = dict(values or {})
    entry = get_entry(resolve(name)[0])
    for key in COMMON_PARAMETERS:
        if key in values:
            check_nonnegative(f"controller {name!r}: {key} [V]", values.pop(key))
    if entry.params is None:
        if values:
            raise ConfigError(f"controller {name!r} takes no parameters, got {sorted(values)}")
        return None
    valid = parameter_names(name)
    unknown = sorted(set(values) - set(valid))
    if unknown:
        raise ConfigError(
            f"controller {name!r} has no parameter {unknown[0]!r}; valid keys: {list(valid)}"
        )
    try:
        return entry.params(**values)
    except ConfigError as exc:
        raise ConfigError(f"controller {name!r}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"controller {name!r}: bad parameter value ({exc})") from None


def runs_with_continuous_joints(name: str) -> bool:
    """Whether controller ``name`` (its base's, for an alias) runs on a model with continuous
    joints (nq != nv)."""
    return get_entry(resolve(name)[0]).continuous_joints


def controllers_without_continuous_joints(names) -> list[str]:
    """The names among ``names`` (in their order) whose controller cannot run on a model with
    continuous joints (nq != nv); ConfigError for an unknown name."""
    return [n for n in names if not runs_with_continuous_joints(n)]


def describe_controllers() -> list[tuple[str, str]]:
    """(name, description) of every registered name, sorted."""
    return [(n, get_entry(n).description) for n in controller_names()]
