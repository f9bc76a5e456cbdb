"""Tests of ClosedLoopConfig: the config path of build_closed_loop builds the
same closed loop as the keyword path (same Diagram, same dynamics, same
run), loads from YAML, and refuses bad values and conflicting shorthands
with one-line errors."""

import math

import numpy as np
import pytest
from conftest import GainDesign
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, Multiplexer

from drake_sparse import (
    ClosedLoopConfig,
    DisturbanceConfig,
    build_closed_loop,
    simulate,
)
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.systems.plant_model import MODEL_ATOL, MODEL_RTOL

# x'' = -x - 0.1 x' + u + w: a mass on a damped spring (the README's).
A = np.array([[0.0, 1.0], [-1.0, -0.1]])
B = np.array([[0.0], [1.0]])
PORTS = dict(actuation_input="u", disturbance_input="w", state_output="state")
# A little noise, so the run depends on the disturbance source too.
NOISE = DisturbanceConfig(noise_amplitude=0.05, gust_amplitude=0.0)


def _mass_plant():
    """The mass as a Diagram with ports u, w and state."""
    builder = DiagramBuilder()
    mux = builder.AddSystem(Multiplexer([1, 1]))
    mass = builder.AddSystem(
        LinearSystem(A, np.hstack([B, B]), np.eye(2), np.zeros((2, 2)))
    )
    builder.Connect(mux.get_output_port(), mass.get_input_port())
    builder.ExportInput(mux.get_input_port(0), "u")
    builder.ExportInput(mux.get_input_port(1), "w")
    builder.ExportOutput(mass.get_output_port(), "state")
    plant = builder.Build()
    plant.set_name("mass")
    return plant


def _design():
    """A constant gain u = -[1, 1] x for the mass's (LTI) model."""
    model = AffineLpvModel(
        A=A, Bu=B, Bw=B.copy(), Cz=np.eye(2), Du=np.zeros((2, 1)),
        Dw=np.zeros((2, 1)), name="mass",
    )  # fmt: skip
    return GainDesign(np.array([[[-1.0, -1.0]]]), model, [0])


SETTINGS = dict(
    log_period=0.05, visualizer_period=0.1, num_positions=1,
    model_rtol=1e-7, model_atol=1e-10,
)  # fmt: skip
CAMERA = ([1.0, -2.0, 0.5], [0.0, 0.0, 0.0])


def _config():
    return ClosedLoopConfig(
        **PORTS, **SETTINGS, camera_in_world=list(CAMERA[0]),
        target_in_world=list(CAMERA[1]),
    )  # fmt: skip


def _structure(diagram):
    """The Diagram's subsystems and connections, by name (ids differ)."""
    systems = [(s.get_name(), type(s).__name__) for s in diagram.GetSystems()]
    wires = sorted(
        (src[0].get_name(), int(src[1]), dst[0].get_name(), int(dst[1]))
        for dst, src in diagram.connection_map().items()
    )
    return systems, wires


def _derivatives(loop, x):
    """The Diagram's continuous-state derivatives at plant state x."""
    diagram = loop.diagram
    context = diagram.CreateDefaultContext()
    context.SetContinuousState(x)
    return diagram.EvalTimeDerivatives(context).CopyToVector()


def _jacobian(loop):
    """d(xdot)/dx of the whole Diagram by central differences (linear
    plant, so exact up to rounding)."""
    n = loop.num_states
    h = 1e-3
    cols = [
        (_derivatives(loop, h * e) - _derivatives(loop, -h * e)) / (2 * h)
        for e in np.eye(n)
    ]
    return np.column_stack(cols)


@pytest.mark.parametrize("with_design", [False, True])
def test_config_path_builds_the_keyword_loop(with_design):
    design = _design() if with_design else None
    common = dict(scheduling=lambda x: x[:0], design=design, disturbance=NOISE)
    by_keyword = build_closed_loop(
        _mass_plant(), **common, **PORTS, **SETTINGS, camera=CAMERA
    )
    by_config = build_closed_loop(_mass_plant(), **common, config=_config())
    for loop in (by_keyword, by_config):
        assert loop.diagram.get_name() == (
            "closed_loop" if with_design else "open_loop"
        )
    assert _structure(by_config.diagram) == _structure(by_keyword.diagram)
    for key, logger in by_keyword.loggers.items():
        assert by_config.loggers[key].get_name() == logger.get_name()
    for name in ("log_period", "num_positions", "actuators"):
        assert getattr(by_config, name) == getattr(by_keyword, name), name
    assert by_config.log_period == 0.05 and by_config.num_positions == 1
    np.testing.assert_array_equal(by_config.camera, by_keyword.camera)
    # The linearisation of the Diagram: A (closed loop: A + B K).
    jac = _jacobian(by_keyword)
    np.testing.assert_allclose(_jacobian(by_config), jac, rtol=0, atol=1e-12)
    expected = A + (B @ design.K[0] if with_design else 0.0)
    np.testing.assert_allclose(jac, expected, rtol=0, atol=1e-9)
    # The same run, sample for sample.
    runs = [
        simulate(loop, duration=1.0, initial_state=[0.1, 0.0], seed=2)
        for loop in (by_keyword, by_config)
    ]
    np.testing.assert_array_equal(runs[1].t, runs[0].t)
    np.testing.assert_allclose(runs[1].q, runs[0].q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(runs[1].u, runs[0].u, rtol=0, atol=1e-12)


def test_defaults_are_the_keyword_defaults():
    config = ClosedLoopConfig()
    assert (config.log_period, config.visualizer_period) == (0.02, 1 / 32)
    assert (config.model_rtol, config.model_atol) == (MODEL_RTOL, MODEL_ATOL)
    assert config.num_positions is None and config.geometry_output is None
    config.validate()
    # Ports only: the same loop as the keywords with their defaults.
    loop = build_closed_loop(
        _mass_plant(), scheduling=lambda x: x[:0],
        config=ClosedLoopConfig(**PORTS),
    )  # fmt: skip
    assert (loop.log_period, loop.num_positions, loop.camera) == (
        0.02, 1, None,
    )  # fmt: skip
    # Shorthands fill what the config leaves None (here the ports).
    loop = build_closed_loop(
        _mass_plant(), scheduling=lambda x: x[:0], **PORTS,
        config=ClosedLoopConfig(log_period=0.1),
    )  # fmt: skip
    assert loop.log_period == 0.1
    # And a shorthand that agrees with the config is accepted.
    build_closed_loop(
        _mass_plant(), scheduling=lambda x: x[:0], config=_config(),
        log_period=0.05, actuation_input="u", camera=CAMERA,
    )  # fmt: skip


def test_yaml_round_trip_and_load():
    config = _config()
    text = yaml_dump_typed(config)
    assert yaml_load_typed(schema=ClosedLoopConfig, data=text) == config
    indices = ClosedLoopConfig(
        actuation_input=0, disturbance_input=1, state_output=0
    )
    assert (
        yaml_load_typed(
            schema=ClosedLoopConfig, data=yaml_dump_typed(indices)
        )
        == indices
    )
    loaded = yaml_load_typed(
        schema=ClosedLoopConfig,
        data="actuation_input: u\ndisturbance_input: 1\n"
        "state_output: state\nlog_period: 0.05\n"
        "camera_in_world: [1, -2, 0.5]\ntarget_in_world: [0, 0, 0]\n",
    )
    assert loaded == ClosedLoopConfig(
        actuation_input="u", disturbance_input=1, state_output="state",
        log_period=0.05, camera_in_world=[1.0, -2.0, 0.5],
        target_in_world=[0.0, 0.0, 0.0],
    )  # fmt: skip
    loop = build_closed_loop(
        _mass_plant(), scheduling=lambda x: x[:0], config=loaded
    )
    assert loop.log_period == 0.05
    assert loop.camera == ([1.0, -2.0, 0.5], [0.0, 0.0, 0.0])
    with pytest.raises(RuntimeError, match="log_perod"):
        yaml_load_typed(schema=ClosedLoopConfig, data="log_perod: 0.1")


@pytest.mark.parametrize(
    "fields, match",
    [
        (dict(log_period=-0.02),
         r"^ClosedLoopConfig\.log_period must be > 0 \[s\], got -0\.02$"),
        (dict(visualizer_period=math.nan),
         r"^ClosedLoopConfig\.visualizer_period must be > 0 \[s\]"),
        (dict(model_rtol=math.nan),
         r"^ClosedLoopConfig\.model_rtol must be finite and >= 0"),
        (dict(model_atol=-1.0),
         r"^ClosedLoopConfig\.model_atol must be finite and >= 0"),
        (dict(num_positions=-1),
         r"^ClosedLoopConfig\.num_positions must be None or an integer"),
        (dict(camera_in_world=[0.0, 1.0, 2.0]),
         r"^ClosedLoopConfig\.camera_in_world and target_in_world must "
         r"be given together$"),
        (dict(camera_in_world=[0.0, 1.0], target_in_world=[0.0, 0.0, 0.0]),
         r"^ClosedLoopConfig\.camera_in_world must be 3 finite numbers"),
    ],
)  # fmt: skip
def test_bad_values_are_one_line_errors_naming_the_field(fields, match):
    config = ClosedLoopConfig(**PORTS, **fields)
    with pytest.raises(ValueError, match=match) as err:
        config.validate()
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match=match):
        build_closed_loop(
            _mass_plant(), scheduling=lambda x: x[:0], config=config
        )


def test_bad_shorthand_and_missing_port():
    with pytest.raises(ValueError, match=r"ClosedLoopConfig\.log_period"):
        build_closed_loop(
            _mass_plant(), scheduling=lambda x: x[:0], **PORTS,
            log_period=-1.0,
        )  # fmt: skip
    with pytest.raises(
        ValueError,
        match=r"^state_output is required \(the argument or "
        r"ClosedLoopConfig\.state_output\)$",
    ):
        build_closed_loop(
            _mass_plant(), scheduling=lambda x: x[:0],
            config=ClosedLoopConfig(actuation_input="u",
                                    disturbance_input="w"),
        )  # fmt: skip


def test_config_and_conflicting_shorthand_refused():
    for kwargs, match in (
        (dict(log_period=0.02),
         r"^log_period=0\.02 disagrees with config\.log_period=0\.05; "
         r"pass one of them$"),
        (dict(actuation_input="w"),
         r"^actuation_input='w' disagrees with config\.actuation_input="
         r"'u'"),
        (dict(actuation_input=0),
         r"^actuation_input=0 disagrees with config\.actuation_input"),
        (dict(num_positions=2),
         r"^num_positions=2 disagrees with config\.num_positions=1"),
        (dict(model_atol=MODEL_ATOL),
         r"^model_atol=.* disagrees with config\.model_atol=1e-10"),
        (dict(camera=([0.0, 0.0, 1.0], [0.0, 0.0, 0.0])),
         r"^camera=.* disagrees with config\.camera_in_world, "
         r"config\.target_in_world="),
    ):  # fmt: skip
        with pytest.raises(ValueError, match=match) as err:
            build_closed_loop(
                _mass_plant(), scheduling=lambda x: x[:0], config=_config(),
                **kwargs,
            )  # fmt: skip
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="config must be a ClosedLoopConfig"):
        build_closed_loop(
            _mass_plant(), scheduling=lambda x: x[:0], config=dict(PORTS)
        )
