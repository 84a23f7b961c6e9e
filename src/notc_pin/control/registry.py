"""The controller registry: names -> factories that build a controller from a :class:`BuildContext`.

A controller module registers its factories itself (``@register_controller("name")``); the
registry imports every module of the :mod:`notc_pin.control` package the first time a name is
looked up, so adding a controller is one new module in that package and nothing else.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass

from notc_pin.errors import ConfigError


@dataclass(eq=False)
class BuildContext:
    """What a controller factory gets: the scenario and the controller-side objects."""

    scenario: object
    robot: object
    model_motors: object
    reference: object


ControllerFactory = Callable[[BuildContext], object]
CONTROLLERS: dict[str, ControllerFactory] = {}
_loaded = False


def register_controller(name: str) -> Callable[[ControllerFactory], ControllerFactory]:
    """Decorator: make a controller factory available as ``Scenario(controller=name)``."""

    def deco(factory: ControllerFactory) -> ControllerFactory:
        CONTROLLERS[name] = factory
        return factory

    return deco


def _load_all() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    import notc_pin.control as package

    for info in pkgutil.iter_modules(package.__path__):
        if info.name not in ("registry", "base"):
            importlib.import_module(f"{package.__name__}.{info.name}")


def controller_names() -> tuple[str, ...]:
    """Every registered controller name, sorted."""
    _load_all()
    return tuple(sorted(CONTROLLERS))


def get_factory(name: str) -> ControllerFactory:
    """The factory registered as ``name``; ConfigError lists the names otherwise."""
    _load_all()
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ConfigError(
            f"unknown controller {name!r}; choose one of {list(controller_names())}"
        ) from None
