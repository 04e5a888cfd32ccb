"""The plain reference kernel ``st3m bench sim`` times the physics against computes the same states."""

import numpy as np

from st3m.sim import dynamics as D
from st3m.sim.ptable import SimOptions, build_ptable
from st3m.sim.refkernel import paper_constants, paper_reference_step


def test_reference_kernel_equals_the_paper_model(vehicle):
    n = 32
    rng = np.random.default_rng(1)
    x = D.hover_state(n, (0.0, 0.0, -100.0))
    x[:, 3:6] = rng.normal(size=(n, 3))
    x[:, 10:13] = rng.normal(size=(n, 3)) * 0.3
    cmd = np.column_stack([rng.uniform(0.3, 0.7, (n, 3)), rng.uniform(-0.3, 0.3, (n, 2))])
    a, b = x.copy(), x.copy()
    sfa, sfb = np.empty((n, 3)), np.empty((n, 3))
    P = build_ptable(vehicle, SimOptions.paper(), n)
    for _ in range(20):
        D.step_inplace(a, cmd, P, 0.01, 4, None, sfa)
        paper_reference_step(b, cmd, paper_constants(vehicle), 0.01, 4, sfb)
    assert np.abs(a[:, 0:3] - x[:, 0:3]).max() > 0.1  # they moved
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sfb, sfa, rtol=0, atol=1e-9)
