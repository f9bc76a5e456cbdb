"""Wires a certified sparse design into a Diagram of your own.

Designs an H-infinity sparse controller on the wing's LTI model (a few
seconds), then builds a Diagram by hand from drake_sparse's systems: the
wing plant, the gain-scheduled controller and a constant side load of your
choosing in place of the paper's disturbance. Simulates it and prints the
peak force of every actuator: the pruned ones are exactly zero.
"""

import argparse

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_sparse import GainScheduledController, design_sparse_actuators
from drake_sparse.wing.lpv import wing_lti_model, wing_scheduling
from drake_sparse.wing.plant import MakeWingPlant, WingParams


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--gamma0", type=float, default=0.15)
    parser.add_argument("--sqrt-gamma-ub", type=float, default=14.0)
    parser.add_argument("--load", type=float, default=0.5, help="[N]")
    parser.add_argument("--duration", type=float, default=20.0, help="[s]")
    args = parser.parse_args()

    params = WingParams()
    design = design_sparse_actuators(
        wing_lti_model(params),
        norm="hinf",
        gamma0=args.gamma0,
        gamma_ub=args.sqrt_gamma_ub**2,
        progress=print,
    )
    print(design.summary())

    builder = DiagramBuilder()
    wing = builder.AddSystem(MakeWingPlant(params))
    GainScheduledController.AddToBuilder(
        builder=builder,
        design=design,
        scheduling=wing_scheduling,
        state_port=wing.GetOutputPort("state"),
        control_input_port=wing.GetInputPort("u"),
    )
    load = builder.AddSystem(
        ConstantVectorSource(np.full(params.num_bars, args.load))
    )
    builder.Connect(load.get_output_port(), wing.GetInputPort("w"))
    u_log = LogVectorOutput(
        builder.GetSubsystemByName("controller").GetOutputPort("u"), builder
    )
    x_log = LogVectorOutput(wing.GetOutputPort("state"), builder)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    simulator.AdvanceTo(args.duration)
    ctx = simulator.get_context()
    u = u_log.FindLog(ctx).data()
    q = x_log.FindLog(ctx).data()[: params.num_bars]
    print(f"final joint angles [rad]: {np.round(q[:, -1], 4)}")
    for i, peak in enumerate(np.max(np.abs(u), axis=1)):
        state = "active" if i in design.actuators else "pruned"
        print(f"actuator {i + 1} ({state}): peak |u| = {peak:.4g} N")


if __name__ == "__main__":
    main()
