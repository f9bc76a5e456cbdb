"""Ports of a Drake System named by the caller: a name, an index or the port.

:func:`resolve_port` is the one resolver of the package: the closed loop's
plant ports (:mod:`drake_sparse.systems.plant_model`) and the ports that
:mod:`drake_sparse.systems.from_drake` linearises; its errors name the argument
and
list the ports the system has.
"""

from collections.abc import Callable
from typing import Literal, TypeAlias, overload

import numpy as np
from pydrake.systems.framework import InputPort, OutputPort, System

from drake_sparse.common.errors import InvalidArgumentError

__all__ = ["PortName", "resolve_port"]

#: A port of a system: its name, its index, or the port itself.
PortName: TypeAlias = str | int | InputPort | OutputPort


@overload
def resolve_port(
    system: System, port: PortName, kind: Literal["input"], what: str
) -> InputPort: ...
@overload
def resolve_port(
    system: System, port: PortName, kind: Literal["output"], what: str
) -> OutputPort: ...
@overload
def resolve_port(
    system: System, port: PortName, kind: str, what: str
) -> InputPort | OutputPort: ...
def resolve_port(
    system: System, port: PortName, kind: str, what: str
) -> InputPort | OutputPort:
    """Resolves a port given by name, index or object, or says which exist.

    Parameters
    ----------
    system : System
        The system that owns the port.
    port : str, int or InputPort or OutputPort
        The port's name, its index, or the port itself (of ``system``).
    kind : {"input", "output"}
        Which kind of port.
    what : str
        The argument's name in the error.

    Returns
    -------
    InputPort or OutputPort

    Raises
    ------
    ValueError
        Naming ``what`` and listing the ports ``system`` has.

    Examples
    --------
    >>> from pydrake.systems.primitives import Adder
    >>> adder = Adder(2, 1)
    >>> resolve_port(adder, 1, "input", "u").get_index()
    InputPortIndex(1)
    >>> resolve_port(adder, "sum", "output", "y").get_name()
    'sum'
    >>> resolve_port(adder, "x", "input", "u")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    drake_sparse.common.errors.InvalidArgumentError: u: the system has no...
    """
    get: Callable[[int], InputPort | OutputPort]
    cls: type[InputPort] | type[OutputPort]
    if kind == "input":
        count, get, cls = (
            system.num_input_ports(),
            system.get_input_port,
            InputPort,
        )
    else:
        count, get, cls = (
            system.num_output_ports(),
            system.get_output_port,
            OutputPort,
        )
    names = [get(i).get_name() for i in range(count)]
    if isinstance(port, cls):
        if port.get_system() is not system:
            raise InvalidArgumentError(
                f"{what} is a port of another system (export ports of "
                "subsystems from the Diagram)"
            )
        return port
    if isinstance(port, str):
        if port not in names:
            raise InvalidArgumentError(
                f"{what}: the system has no {kind} port {port!r} (it has "
                f"{names})"
            )
        return get(names.index(port))
    if (isinstance(port, int | np.integer) and not isinstance(port, bool)
            and 0 <= int(port) < count):
        return get(int(port))
    raise InvalidArgumentError(
        f"{what} must name one of the system's {kind} ports {names} (a "
        f"name, an index or the port), got {port!r}"
    )
